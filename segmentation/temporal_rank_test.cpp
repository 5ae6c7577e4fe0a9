#include "segmentation/temporal_rank.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "core/error.hpp"

namespace arteria::segmentation {
namespace {

// A ring of nodes pulsating radially with amplitude(node) · wave(t), plus, optionally, a
// second mode (a travelling component) and independent Gaussian noise on every coordinate.
struct Series {
  std::vector<std::vector<Vec3>> truth, noisy;
};

Series pulsatingRing(int frames, double noise_mm, double second_mode_mm, std::uint64_t seed = 3) {
  constexpr int kNodes = 800;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Series s;
  for (int f = 0; f < frames; ++f) {
    const double phase = 2 * std::numbers::pi * f / frames;
    std::vector<Vec3> truth, noisy;
    for (int n = 0; n < kNodes; ++n) {
      const double a = 2 * std::numbers::pi * n / 40, z = 0.5 * n / 40;
      const double r = 9.0 + 0.4 * (1 - std::cos(phase)) * (1 + 0.3 * std::sin(z)) +
                       second_mode_mm * std::sin(phase) * std::cos(a);
      const Vec3 p(r * std::cos(a), r * std::sin(a), z);
      truth.push_back(p);
      noisy.push_back(p + noise_mm * Vec3(gauss(rng), gauss(rng), gauss(rng)));
    }
    s.truth.push_back(truth);
    s.noisy.push_back(noisy);
  }
  return s;
}

double meanError(const std::vector<std::vector<Vec3>>& a, const std::vector<std::vector<Vec3>>& b) {
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t f = 0; f < a.size(); ++f)
    for (std::size_t n = 0; n < a[f].size(); ++n, ++count) sum += (a[f][n] - b[f][n]).norm();
  return sum / static_cast<double>(count);
}

TEST(TemporalRank, AutoKeepsTheMotionAndRemovesMostOfTheNoise) {
  auto s = pulsatingRing(16, 0.05, 0.0);
  const double before = meanError(s.noisy, s.truth);
  const auto summary = truncateTemporalRank(s.noisy);
  EXPECT_TRUE(summary.applied);
  EXPECT_EQ(summary.rank, 1);
  ASSERT_EQ(summary.singular_values_mm.size(), 16u);
  EXPECT_LT(summary.singular_values_mm.back(), 1e-9);  // centring removes one
  const double after = meanError(s.noisy, s.truth);
  // Rank 1 of 15 noise dimensions keeps ~1/15 of the noise energy: the error falls to
  // about sqrt(1/15) ≈ 0.26 of it, plus the mean's own noise (1/16).
  EXPECT_LT(after, 0.4 * before) << before << " -> " << after;
  EXPECT_NEAR(summary.mean_change_mm, before, 0.2 * before);
}

TEST(TemporalRank, AutoFindsASecondModeThatStandsOut) {
  auto s = pulsatingRing(20, 0.05, 0.2);
  const double before = meanError(s.noisy, s.truth);
  const auto summary = truncateTemporalRank(s.noisy);
  EXPECT_EQ(summary.rank, 2);
  // 2 modes and the mean keep ~3/20 of the noise energy: ≈ 0.39 of the error.
  EXPECT_LT(meanError(s.noisy, s.truth), 0.45 * before);
}

TEST(TemporalRank, NoiseFreeLowRankSeriesIsUnchanged) {
  auto s = pulsatingRing(16, 0.0, 0.2);
  TemporalRankOptions o;
  o.rank = 2;
  const auto summary = truncateTemporalRank(s.noisy, o);
  EXPECT_EQ(summary.rank, 2);
  EXPECT_LT(summary.max_change_mm, 1e-10);
}

TEST(TemporalRank, OffFewFramesAndBadOptions) {
  auto s = pulsatingRing(16, 0.05, 0.0);
  const auto copy = s.noisy;
  TemporalRankOptions off;
  off.rank = 0;
  EXPECT_FALSE(truncateTemporalRank(s.noisy, off).applied);
  EXPECT_EQ(s.noisy, copy);
  auto few = pulsatingRing(5, 0.05, 0.0);
  const auto few_copy = few.noisy;
  EXPECT_FALSE(truncateTemporalRank(few.noisy).applied);  // auto needs 6 frames
  EXPECT_EQ(few.noisy, few_copy);
  TemporalRankOptions too_many;
  too_many.rank = 16;
  EXPECT_THROW(truncateTemporalRank(s.noisy, too_many), InvalidOption);
  TemporalRankOptions bad;
  bad.rank = -2;
  EXPECT_THROW(truncateTemporalRank(s.noisy, bad), InvalidOption);
  s.noisy[3].pop_back();
  EXPECT_THROW(truncateTemporalRank(s.noisy), InvalidInput);
}

}  // namespace
}  // namespace arteria::segmentation
