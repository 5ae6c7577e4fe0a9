#include "fsi/tube_wall_model.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#include "core/error.hpp"
#include "core/shapes.hpp"

namespace arteria::fsi {
namespace {

constexpr double kRadius = 9.25, kLength = 120.0, kPeriod = 1.0;
constexpr int kFrames = 20, kRegions = 4;

// A pressure wave travelling along +z at 5 m/s: diastole 27, systole ~107 mmHg.
PressureTable travellingWave() {
  PressureTable t;
  for (double z = -60; z <= 60; z += 20) t.probe_mm.push_back(Vec3(1.0, -2.0, z));
  const int samples = 201;
  t.pressure_mmHg.resize(samples, t.probe_mm.size());
  for (int i = 0; i < samples; ++i) {
    const double time = kPeriod * i / (samples - 1);
    t.time_s.push_back(time);
    for (std::size_t p = 0; p < t.probe_mm.size(); ++p) {
      const double delay = (t.probe_mm[p].z() + 60.0) / 5000.0;  // s
      const double phase = 2 * std::numbers::pi * (time - delay) / kPeriod;
      t.pressure_mmHg(i, p) = 27.0 + 40.0 * (1.0 - std::cos(phase));
    }
  }
  return t;
}

struct Twin {
  std::shared_ptr<const TubeWallData> data;
  Eigen::VectorXd theta_true;
};

// Bands of the wall, |z − boundary| < half_width_mm around the boundaries between regions,
// whose true stiffness is none of the regions' (θ = theta), as in the phantom's transitions.
// `unassigned`: the estimation labels them kNoRegion; otherwise they keep their axial region.
struct TransitionBands {
  double half_width_mm = 0;
  double theta = 0;
  bool unassigned = false;
};

// Surfaces made by the model itself with θ_true, plus `noise_mm` Gaussian noise on every
// node along the radial direction.
Twin makeTwin(double noise_mm, std::uint64_t seed = 7, const TransitionBands* bands = nullptr) {
  TriangleMesh wall = makeTube(Vec3(1, -2, -60), Vec3(1, -2, 60), kRadius, 48, 40);
  const Axis axis{Vec3(1, -2, 0), Vec3::UnitZ()};
  auto regions = regionsByAxialExtent(wall.points, axis, kRegions);
  TubeWallOptions options;
  options.period_s = kPeriod;
  Eigen::VectorXd theta_true(kRegions);
  theta_true << 0.0, 0.6, 1.2, -0.4;

  // The generator's regions: the estimation's, plus the bands as region kRegions.
  auto generator_regions = regions;
  Eigen::VectorXd generator_theta = theta_true;
  if (bands) {
    generator_theta.conservativeResize(kRegions + 1);
    generator_theta[kRegions] = bands->theta;
    for (std::size_t i = 0; i < wall.points.size(); ++i)
      for (int b = 1; b < kRegions; ++b)
        if (std::abs(wall.points[i].z() - (-60.0 + 120.0 * b / kRegions)) < bands->half_width_mm) {
          generator_regions[i] = kRegions;
          if (bands->unassigned) regions[i] = kNoRegion;
        }
  }

  // A first data set with placeholder surfaces gives a model to generate the truth with.
  SurfaceSeries placeholder;
  placeholder.triangles = wall.cells;
  placeholder.points = {wall.points};
  placeholder.time_s = {0.0};
  const int generator_count = static_cast<int>(generator_theta.size());
  auto generator_data = makeTubeWallData(wall, generator_regions, generator_count,
                                         travellingWave(), placeholder, options, &axis);
  TubeWallModel generator(generator_data, generator_theta, 1.0);

  SurfaceSeries surfaces;
  surfaces.triangles = wall.cells;
  std::mt19937_64 rng(seed);
  auto gaussian = [&] {
    // Box–Muller on 53-bit uniforms: the same numbers with any standard library.
    const double u1 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53;
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * std::numbers::pi * u2);
  };
  for (int f = 0; f < kFrames; ++f) {
    const double t = kPeriod * f / kFrames;
    auto points = generator.positions(generator_theta, t);
    for (auto& p : points) p += noise_mm * gaussian() * axis.radial(p).normalized();
    surfaces.points.push_back(points);
    surfaces.time_s.push_back(t);
  }
  return {makeTubeWallData(wall, regions, kRegions, travellingWave(), surfaces, options, &axis),
          theta_true};
}

TEST(TubeWallModel, DisplacementFollowsThinWalledTubeFormula) {
  const auto twin = makeTwin(0.0);
  TubeWallModel model(twin.data, Eigen::VectorXd::Zero(kRegions), 1.0);
  // At the reference time the wall is the reference surface, whatever θ.
  const auto at_ref = model.positions(Eigen::VectorXd::Constant(kRegions, 3.0), 0.0);
  for (std::size_t i = 0; i < at_ref.size(); ++i)
    EXPECT_LT((at_ref[i] - twin.data->reference.points[i]).norm(), 1e-12);
  // Mid-tube node at t: R = R0 / (1 − (1 − ν/2) R0 δp / (E h)).
  const double t = 0.37;
  const auto x = model.positions(Eigen::VectorXd::Zero(kRegions), t);
  for (std::size_t i = 0; i < x.size(); ++i) {
    const Vec3& ref = twin.data->reference.points[i];
    if (std::abs(ref.z() - 0.0) > 1e-9) continue;
    const auto& table = twin.data->pressure;
    const auto w = table.axialWeights(0.0, Vec3(1, -2, 0), Vec3::UnitZ());
    const double dp = (table.at(t, w) - table.at(0.0, w)) * 133.322387415;
    const double c = (1 - 0.45 / 2) / 1.0;
    const double expected = kRadius / (1 - c * kRadius * dp / 1e6) - kRadius;
    const double dr = twin.data->axis.radial(x[i]).norm() - kRadius;
    EXPECT_NEAR(dr, expected, 1e-9);
    EXPECT_GT(expected, 0.3);  // a realistic pulsation: a fraction of a millimetre
  }
  // Periodic in time.
  const auto later = model.positions(Eigen::VectorXd::Zero(kRegions), t + 3 * kPeriod);
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_LT((later[i] - x[i]).norm(), 1e-9);
}

TEST(TubeWallModel, FittedReferenceWallIsTheFrameWithoutItsNoise) {
  // Noise-free: the fit gives frame 0 back exactly (the law is linear in 1/R). With 0.1 mm
  // noise per node and frame: far closer to the true frame 0 than the noisy frame is.
  const auto exact = makeTwin(0.0), noisy = makeTwin(0.1);
  const auto& truth = exact.data->surfaces.points[0];
  const auto worst = [&](const std::vector<Vec3>& x) {
    double w = 0, sum = 0;
    for (std::size_t i = 0; i < x.size(); ++i) w = std::max(w, (x[i] - truth[i]).norm()), sum += (x[i] - truth[i]).norm();
    return std::pair(w, sum / x.size());
  };
  const auto fit_exact = fittedReferenceWall(exact.data->surfaces, exact.data->pressure, exact.data->axis, 0.0);
  EXPECT_LT(worst(fit_exact.points).first, 1e-9);
  const auto fit_noisy = fittedReferenceWall(noisy.data->surfaces, noisy.data->pressure, noisy.data->axis, 0.0);
  const double frame_error = worst(noisy.data->surfaces.points[0]).second;
  const double fit_error = worst(fit_noisy.points).second;
  EXPECT_NEAR(frame_error, 0.1 * std::sqrt(2 / std::numbers::pi), 0.005);  // E|N(0, 0.1)|
  EXPECT_LT(fit_error, 0.6 * frame_error);
}

TEST(TubeWallModel, ObservesZeroDistanceAtTheTruth) {
  const auto twin = makeTwin(0.0);
  TubeWallModel model(twin.data, twin.theta_true, 1.0);
  model.advanceTo(0.25);
  ASSERT_TRUE(model.hasData(0.25));
  EXPECT_FALSE(model.hasData(0.26));
  std::vector<double> z(model.observationSize(0.25));
  model.observe(z);
  for (double d : z) EXPECT_LT(std::abs(d), 1e-9);
  // A softer wall everywhere bulges beyond the data surface: positive distances.
  Eigen::VectorXd softer = twin.theta_true.array() - 1.0;
  std::vector<double> x(model.stateSize());
  model.getState(x);
  std::copy(softer.data(), softer.data() + kRegions, x.end() - kRegions);
  model.setState(x, 0.0);
  model.advanceTo(0.25);
  model.observe(z);
  double mean = 0;
  for (double d : z) mean += d / z.size();
  EXPECT_GT(mean, 0.1);
}

TEST(TubeWallModel, RejectsBadSetups) {
  TriangleMesh wall = makeTube(Vec3(0, 0, -10), Vec3(0, 0, 10), 5, 12, 4);
  SurfaceSeries s;
  s.triangles = wall.cells;
  s.points = {wall.points};
  s.time_s = {0.0};
  std::vector<int> regions(wall.points.size(), 0);
  EXPECT_THROW(makeTubeWallData(wall, regions, 2, travellingWave(), s, {}), InvalidInput);
  s.time_s = {5.0};  // pressure data cover [0, 1] s
  EXPECT_THROW(makeTubeWallData(wall, regions, 1, travellingWave(), s, {}), InvalidInput);
  TubeWallOptions bad;
  bad.poisson = 0.7;
  s.time_s = {0.0};
  EXPECT_THROW(makeTubeWallData(wall, regions, 1, travellingWave(), s, bad), InvalidOption);
}

// The wall model with Gaussian noise added to its data: y = ε instead of 0, fixed per
// frame and node, so that the observation y − h(x) has the textbook twin-experiment form.
class NoisyData final : public assimilation::Model {
 public:
  NoisyData(std::unique_ptr<TubeWallModel> inner, std::shared_ptr<const std::vector<Eigen::VectorXd>> noise)
      : inner_(std::move(inner)), noise_(std::move(noise)) {}
  std::size_t stateSize() const override { return inner_->stateSize(); }
  std::size_t parameterCount() const override { return inner_->parameterCount(); }
  double time() const override { return inner_->time(); }
  void getState(std::span<double> x) const override { inner_->getState(x); }
  void setState(std::span<const double> x, double t) override { inner_->setState(x, t); }
  void advanceTo(double t) override { inner_->advanceTo(t); }
  std::size_t observationSize(double t) const override { return inner_->observationSize(t); }
  void observe(std::span<double> z) const override { inner_->observe(z); }
  bool hasData(double t) const override { return inner_->hasData(t); }
  void data(double t, std::span<double> y) const override {
    const auto& e = (*noise_)[static_cast<std::size_t>(std::lround(t * kFrames / kPeriod)) % kFrames];
    std::copy(e.data(), e.data() + e.size(), y.begin());
  }
  std::shared_ptr<const assimilation::ObservationWeight> weight(double t) const override {
    return inner_->weight(t);
  }

 private:
  std::unique_ptr<TubeWallModel> inner_;
  std::shared_ptr<const std::vector<Eigen::VectorXd>> noise_;
};

struct Estimate {
  Eigen::VectorXd theta;
  Eigen::MatrixXd covariance;
};

// Runs the ROUKF over `cycles` cycles of the frames, from θ_true − 1 with unit prior
// variance. `noise`: optional data noise per frame (see NoisyData).
Estimate estimate(const Twin& twin, double gamma, int cycles,
                  std::shared_ptr<const std::vector<Eigen::VectorXd>> noise = nullptr) {
  const Eigen::VectorXd theta0 = twin.theta_true.array() - 1.0;
  assimilation::ModelFactory factory =
      [data = twin.data, theta0, gamma, noise]() -> std::unique_ptr<assimilation::Model> {
    auto model = std::make_unique<TubeWallModel>(data, theta0, gamma);
    if (!noise) return model;
    return std::make_unique<NoisyData>(std::move(model), noise);
  };
  assimilation::SerialEnsemble ensemble(factory);
  assimilation::RoukfOptions options;
  options.prior_covariance = Eigen::MatrixXd::Identity(kRegions, kRegions);
  assimilation::RoukfFilter filter(factory, ensemble, options);
  std::vector<double> times;
  for (int k = 1; k <= cycles * kFrames; ++k) times.push_back(kPeriod * k / kFrames);
  filter.run(times);
  return {filter.theta(), filter.thetaCovariance()};
}

TEST(TubeWallModel, TwinExperimentNoiseFreeConvergesInOneCycle) {
  const auto twin = makeTwin(0.0);
  const auto result = estimate(twin, 10.0, 1);
  for (int k = 0; k < kRegions; ++k) EXPECT_NEAR(result.theta[k], twin.theta_true[k], 0.02) << k;
}

// Observation noise of σ = 0.1 mm on every distance: E within 5% and the 2σ band covering
// the truth. Coverage is a statistical property, so it is checked over several noise
// draws (24 region estimates, 95% expected inside 2σ).
TEST(TubeWallModel, TwinExperimentWithObservationNoiseIsCalibrated) {
  const double sigma = 0.1;  // mm
  const auto twin = makeTwin(0.0);
  // W⁻¹ = γ M_Σ = Id / σ² per node: γ = 1 / (σ² · nodal area) (uniform mesh).
  const double gamma = 1.0 / (sigma * sigma * twin.data->lumped_area_mm2.mean());
  int covered = 0, total = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    std::mt19937_64 rng(seed);
    auto noise = std::make_shared<std::vector<Eigen::VectorXd>>();
    for (int f = 0; f < kFrames; ++f) {
      Eigen::VectorXd e(twin.data->reference.points.size());
      for (auto& v : e) {
        const double u1 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53;
        const double u2 = (static_cast<double>(rng() >> 11) + 0.5) * 0x1.0p-53;
        v = sigma * std::sqrt(-2 * std::log(u1)) * std::cos(2 * std::numbers::pi * u2);
      }
      noise->push_back(e);
    }
    const auto result = estimate(twin, gamma, 1, noise);
    for (int k = 0; k < kRegions; ++k) {
      const double error = result.theta[k] - twin.theta_true[k];
      EXPECT_NEAR(std::exp2(error), 1.0, 0.05) << "seed " << seed << " region " << k;
      covered += std::abs(error) <= 2 * std::sqrt(result.covariance(k, k));
      ++total;
    }
  }
  std::printf("2-sigma coverage: %d of %d region estimates\n", covered, total);
  EXPECT_GE(covered, 21) << covered << " of " << total << " inside 2σ";
}

// Noise on the surfaces themselves (0.1 mm radial, per node): E stays within 5%. The
// distance from a point to a rough surface is a slightly biased measure of its distance to
// the mean surface (measured here: θ high by 0.002–0.01, 1–3 posterior σ), so the 2σ band
// is not asserted for this kind of noise; docs/assimilation.md reports it.
TEST(TubeWallModel, TwinExperimentWithSurfaceNoiseStaysWithinFivePercent) {
  const double sigma = 0.1;
  const auto twin = makeTwin(sigma);
  const double gamma = 1.0 / (sigma * sigma * twin.data->lumped_area_mm2.mean());
  const auto result = estimate(twin, gamma, 1);
  for (int k = 0; k < kRegions; ++k)
    EXPECT_NEAR(std::exp2(result.theta[k] - twin.theta_true[k]), 1.0, 0.05) << "region " << k;
}

// Transition bands 2 × 4 mm wide whose wall is twice as soft as region 1 (θ = −0.4, ~ the
// phantom's blends): left in their axial regions they bias those regions' estimates; put in
// no region they stay on the reference wall, weigh nothing, and the estimate is the plain
// twin's again.
TEST(TubeWallModel, NodesInNoRegionAreHeldAndNotObserved) {
  TransitionBands bands{4.0, -0.4, false};
  const auto biased = estimate(makeTwin(0.0, 7, &bands), 10.0, 1);
  bands.unassigned = true;
  const auto twin = makeTwin(0.0, 7, &bands);
  const auto& labels = twin.data->vertex_region;
  const auto held = std::count(labels.begin(), labels.end(), kNoRegion);
  ASSERT_GT(held, 0);
  TubeWallModel model(twin.data, twin.theta_true, 10.0);
  const auto x = model.positions(twin.theta_true, 0.37);
  const auto& w = model.weight(0.25);
  const auto* diagonal = dynamic_cast<const assimilation::DiagonalWeight*>(w.get());
  ASSERT_NE(diagonal, nullptr);
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] != kNoRegion) {
      EXPECT_GT(diagonal->diagonal()[i], 0) << i;
      continue;
    }
    EXPECT_EQ(x[i], twin.data->reference.points[i]) << i;
    EXPECT_EQ(diagonal->diagonal()[i], 0.0) << i;
  }
  const auto result = estimate(twin, 10.0, 1);
  double worst_biased = 0;
  for (int k = 0; k < kRegions; ++k) {
    EXPECT_NEAR(result.theta[k], twin.theta_true[k], 0.02) << k;
    worst_biased = std::max(worst_biased, std::abs(biased.theta[k] - twin.theta_true[k]));
  }
  std::printf("largest |θ − θ_true| with the bands left in their regions: %.3f\n", worst_biased);
  EXPECT_GT(worst_biased, 0.05);  // the bias this avoids
}

}  // namespace
}  // namespace arteria::fsi
