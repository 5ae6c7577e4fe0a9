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
  o.smooth_modes = false;
  auto smoothed = s.noisy;
  const auto summary = truncateTemporalRank(s.noisy, o);
  EXPECT_EQ(summary.rank, 2);
  EXPECT_LT(summary.max_change_mm, 1e-10);
  EXPECT_TRUE(summary.mode_dof.empty());
  // Smoothed, a noise-free mode is what cross-validation leaves nearly alone.
  o.smooth_modes = true;
  const auto with = truncateTemporalRank(smoothed, o);
  ASSERT_EQ(with.mode_dof.size(), 2u);
  EXPECT_LT(with.max_change_mm, 1e-3);
  EXPECT_GT(with.mode_dof[0], 15.0);
}

// A pulse sampled at n frames over one cycle: a sharp systolic rise and a slow decay
// (mm), as a cine series sees a wall.
double pulse(double phase) {
  const double x = phase - std::floor(phase);
  return x < 0.15 ? 0.8 * std::sin(0.5 * std::numbers::pi * x / 0.15) : 0.8 * std::exp(-(x - 0.15) / 0.25);
}

TEST(WhittakerGcv, KeepsLinesAndTheMeanAndIsUnitFree) {
  std::vector<double> t;
  Eigen::VectorXd y(30);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> gauss(0.0, 0.1);
  for (int i = 0; i < 30; ++i) t.push_back(0.01 * i + 0.004 * std::sin(i)), y[i] = 2 - 3 * t.back();
  double dof = 0;
  EXPECT_LT((whittakerGcv(y, t, &dof) - y).cwiseAbs().maxCoeff(), 1e-9);  // in the penalty's null space
  for (int i = 0; i < 30; ++i) y[i] += gauss(rng);
  const Eigen::VectorXd z = whittakerGcv(y, t, &dof);
  EXPECT_NEAR(z.mean(), y.mean(), 1e-12);  // the penalty's null space holds the constants
  EXPECT_GT(dof, 1.99);
  EXPECT_LT(dof, 30.0);
  std::vector<double> ms;
  for (double x : t) ms.push_back(1000 * x);
  EXPECT_LT((whittakerGcv(y, ms) - z).cwiseAbs().maxCoeff(), 1e-8);  // seconds or milliseconds alike
  EXPECT_THROW(whittakerGcv(y.head(3), {}), InvalidInput);
  std::vector<double> back = t;
  std::swap(back[3], back[4]);
  EXPECT_THROW(whittakerGcv(y, back), InvalidInput);
}

// Cross-validation's weight against the one that is best in hindsight (the truth known):
// its error is within 1.5× of the best weight's on a densely sampled noisy pulse, and below
// the noise's own; the smoother's error is measured by the independent scan below, which
// solves (I + μ DᵀD) z = y directly.
TEST(WhittakerGcv, PicksNearlyTheBestWeightForADenseNoisyPulse) {
  constexpr int n = 80;
  Eigen::VectorXd truth(n), y(n);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> gauss(0.0, 0.03);
  for (int i = 0; i < n; ++i) truth[i] = pulse(static_cast<double>(i) / n), y[i] = truth[i] + gauss(rng);
  const double gcv_error = (whittakerGcv(y, {}) - truth).norm();
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(n - 2, n);
  for (int i = 0; i + 2 < n; ++i) d(i, i) = 1, d(i, i + 1) = -2, d(i, i + 2) = 1;
  double best = INFINITY;
  for (int step = -30; step <= 60; ++step) {
    const Eigen::MatrixXd a = Eigen::MatrixXd::Identity(n, n) + std::pow(10.0, 0.1 * step) * d.transpose() * d;
    best = std::min(best, (a.ldlt().solve(y) - truth).norm());
  }
  EXPECT_LT(gcv_error, 1.5 * best) << gcv_error << " vs " << best;
  EXPECT_LT(gcv_error, 0.6 * (y - truth).norm());
}

// What the smoothing is for: a pulsating ring at 80 frames a cycle whose every frame also
// carries a whole-surface radial error (as a frame's registration and refinement leave),
// which lands in the motion's own mode; the amplitude (max − min of the mean radius) is
// inflated by that noise, and less so with the mode smoothed.
TEST(TemporalRank, SmoothingTheModeTakesTheNoiseOutOfTheAmplitude) {
  constexpr int frames = 80, nodes = 400;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<std::vector<Vec3>> series;
  std::vector<double> truth_radius;
  for (int f = 0; f < frames; ++f) {
    const double r = 9.0 + pulse(static_cast<double>(f) / frames), common = 0.02 * gauss(rng);
    truth_radius.push_back(r);
    std::vector<Vec3> ring;
    for (int k = 0; k < nodes; ++k) {
      const double a = 2 * std::numbers::pi * k / 40, z = 0.5 * (k / 40);
      const double rk = r + common + 0.03 * gauss(rng);
      ring.emplace_back(rk * std::cos(a), rk * std::sin(a), z);
    }
    series.push_back(ring);
  }
  auto amplitude = [&](const std::vector<std::vector<Vec3>>& s) {
    std::vector<double> mean;
    for (const auto& ring : s) {
      double sum = 0;
      for (const Vec3& p : ring) sum += std::hypot(p[0], p[1]);
      mean.push_back(sum / nodes);
    }
    return *std::max_element(mean.begin(), mean.end()) - *std::min_element(mean.begin(), mean.end());
  };
  const double truth = *std::max_element(truth_radius.begin(), truth_radius.end()) -
                       *std::min_element(truth_radius.begin(), truth_radius.end());
  std::vector<double> time;
  for (int f = 0; f < frames; ++f) time.push_back(0.01 * f);
  auto plain = series, smoothed = series;
  TemporalRankOptions off;
  off.rank = 1;
  off.smooth_modes = false;
  truncateTemporalRank(plain, off);
  TemporalRankOptions on = off;
  on.smooth_modes = true;
  const auto summary = truncateTemporalRank(smoothed, on, time);
  ASSERT_EQ(summary.mode_dof.size(), 1u);
  EXPECT_LT(summary.mode_dof[0], 0.5 * frames);
  const double plain_error = std::abs(amplitude(plain) / truth - 1);
  const double smoothed_error = std::abs(amplitude(smoothed) / truth - 1);
  EXPECT_GT(plain_error, 0.03);
  EXPECT_LT(smoothed_error, 0.5 * plain_error) << plain_error << " -> " << smoothed_error;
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
