// On a model that is linear in (X, θ) the ROUKF is the Kalman filter exactly, whatever the
// sigma points (their first two moments are exact): the oracle here is a textbook
// covariance-form Kalman filter on the augmented state, with dense n × n matrices.
#include "assimilation/roukf.hpp"

#include "assimilation/test_support.hpp"
#include "core/error.hpp"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <filesystem>

namespace arteria::assimilation {
namespace {

struct LinearSystem {
  Eigen::MatrixXd A, B;        // X' = A X + B θ
  Eigen::MatrixXd H, G;        // z = H X + G θ
  Eigen::VectorXd X0, theta0;  // start of the filter
  double dt = 0.1;
  std::vector<Eigen::VectorXd> data;  // per step k (k Δt); empty: no data
  std::shared_ptr<const ObservationWeight> weight;
  int q() const { return static_cast<int>(A.rows()); }
  int p() const { return static_cast<int>(B.cols()); }
  int m() const { return static_cast<int>(H.rows()); }
};

class LinearModel final : public Model {
 public:
  explicit LinearModel(std::shared_ptr<const LinearSystem> s)
      : s_(std::move(s)), x_(s_->q() + s_->p()) {
    x_ << s_->X0, s_->theta0;
  }
  std::size_t stateSize() const override { return x_.size(); }
  std::size_t parameterCount() const override { return s_->p(); }
  double time() const override { return k_ * s_->dt; }
  void getState(std::span<double> x) const override { std::copy_n(x_.data(), x_.size(), x.data()); }
  void setState(std::span<const double> x, double t) override {
    std::copy(x.begin(), x.end(), x_.data());
    k_ = std::lround(t / s_->dt);
  }
  void advanceTo(double t) override {
    for (; k_ < std::lround(t / s_->dt); ++k_)
      x_.head(s_->q()) = (s_->A * x_.head(s_->q()) + s_->B * x_.tail(s_->p())).eval();
  }
  std::size_t observationSize(double) const override { return s_->m(); }
  void observe(std::span<double> z) const override {
    Eigen::Map<Eigen::VectorXd>(z.data(), s_->m()) =
        s_->H * x_.head(s_->q()) + s_->G * x_.tail(s_->p());
  }
  bool hasData(double t) const override {
    const auto k = static_cast<std::size_t>(std::lround(t / s_->dt));
    return k < s_->data.size() && s_->data[k].size() > 0;
  }
  void data(double t, std::span<double> y) const override {
    const auto& d = s_->data[static_cast<std::size_t>(std::lround(t / s_->dt))];
    std::copy_n(d.data(), d.size(), y.data());
  }
  std::shared_ptr<const ObservationWeight> weight(double) const override { return s_->weight; }

 private:
  std::shared_ptr<const LinearSystem> s_;
  Eigen::VectorXd x_;
  long k_ = 0;
};

// A damped oscillator chain driven by θ, observed at a few entries; data from θ_true with a
// deterministic perturbation; data missing at every third step.
std::shared_ptr<LinearSystem> makeSystem(int q, int p, int m, int steps, bool sparse_weight) {
  auto s = std::make_shared<LinearSystem>();
  s->A = Eigen::MatrixXd::Zero(q, q);
  for (int i = 0; i < q; ++i) {
    s->A(i, i) = 0.9;
    if (i + 1 < q) s->A(i, i + 1) = 0.2;
    if (i > 0) s->A(i, i - 1) = -0.15;
  }
  s->B = Eigen::MatrixXd::Zero(q, p);
  for (int i = 0; i < q; ++i) s->B(i, i % p) = 0.3 + 0.05 * i;
  s->H = Eigen::MatrixXd::Zero(m, q);
  for (int i = 0; i < m; ++i) s->H(i, (2 * i) % q) = 1.0;
  s->G = Eigen::MatrixXd::Zero(m, p);
  s->G(0, 0) = 0.1;
  s->X0 = Eigen::VectorXd::LinSpaced(q, 0.0, 0.5);
  s->theta0 = Eigen::VectorXd::Zero(p);
  Eigen::VectorXd truth_theta = Eigen::VectorXd::LinSpaced(p, 1.0, -0.5);
  Eigen::VectorXd X = s->X0;
  s->data.resize(steps + 1);
  for (int k = 1; k <= steps; ++k) {
    X = (s->A * X + s->B * truth_theta).eval();
    if (k % 3 == 0) continue;
    Eigen::VectorXd noise(m);
    for (int i = 0; i < m; ++i) noise[i] = 0.01 * std::sin(1.7 * k + 3.1 * i);
    s->data[k] = s->H * X + s->G * truth_theta + noise;
  }
  if (sparse_weight) {
    std::vector<Eigen::Triplet<double>> t;
    for (int i = 0; i < m; ++i) {
      t.emplace_back(i, i, 40.0);
      if (i + 1 < m) {
        t.emplace_back(i, i + 1, -10.0);
        t.emplace_back(i + 1, i, -10.0);
      }
    }
    Eigen::SparseMatrix<double, Eigen::RowMajor> Winv(m, m);
    Winv.setFromTriplets(t.begin(), t.end());
    s->weight = std::make_shared<SparseWeight>(Winv);
  } else {
    s->weight = DiagonalWeight::fromVariance(m, 0.02);
  }
  return s;
}

Eigen::MatrixXd denseWeight(const ObservationWeight& w) {
  const int m = static_cast<int>(w.size());
  Eigen::MatrixXd Winv(m, m);
  Eigen::VectorXd e = Eigen::VectorXd::Zero(m);
  for (int i = 0; i < m; ++i) {
    e.setZero();
    e[i] = 1;
    w.apply(e.data(), Winv.col(i).data());
  }
  return Winv;
}

struct KalmanResult {
  Eigen::VectorXd s;
  Eigen::MatrixXd P;
};

KalmanResult kalman(const LinearSystem& sys, const Eigen::MatrixXd& prior, int steps,
                    bool parameters_only) {
  const int q = sys.q(), p = sys.p(), n = q + p;
  Eigen::MatrixXd F = Eigen::MatrixXd::Identity(n, n);
  F.topLeftCorner(q, q) = sys.A;
  F.topRightCorner(q, p) = sys.B;
  Eigen::MatrixXd Hf(sys.m(), n);
  Hf << sys.H, sys.G;
  const Eigen::MatrixXd W = denseWeight(*sys.weight).inverse();
  KalmanResult r{Eigen::VectorXd(n), Eigen::MatrixXd::Zero(n, n)};
  r.s << sys.X0, sys.theta0;
  r.P.bottomRightCorner(p, p) = prior;
  for (int k = 1; k <= steps; ++k) {
    r.s = (F * r.s).eval();
    r.P = (F * r.P * F.transpose()).eval();
    if (sys.data[k].size() == 0) continue;
    const Eigen::MatrixXd S = Hf * r.P * Hf.transpose() + W;
    const Eigen::MatrixXd K = r.P * Hf.transpose() * S.inverse();
    Eigen::VectorXd ds = K * (sys.data[k] - Hf * r.s);
    if (parameters_only) ds.head(q).setZero();
    r.s += ds;
    r.P = ((Eigen::MatrixXd::Identity(n, n) - K * Hf) * r.P).eval();
  }
  return r;
}

class LinearKalman : public ::testing::TestWithParam<std::tuple<SigmaPointType, bool>> {};

TEST_P(LinearKalman, RoukfEqualsTheKalmanFilter) {
  const auto [type, sparse] = GetParam();
  const int steps = 40;
  auto sys = makeSystem(7, 3, 4, steps, sparse);
  Eigen::MatrixXd prior(3, 3);
  prior << 2.0, 0.3, 0.1, 0.3, 1.0, -0.2, 0.1, -0.2, 0.5;
  const ModelFactory factory = [sys] { return std::make_unique<LinearModel>(sys); };
  SerialEnsemble ensemble(factory);
  RoukfOptions options;
  options.sigma_points = type;
  options.prior_covariance = prior;
  RoukfFilter filter(factory, ensemble, options);
  for (int k = 1; k <= steps; ++k) filter.step(k * sys->dt);
  const KalmanResult kf = kalman(*sys, prior, steps, false);

  EXPECT_EQ(filter.summary().steps, steps);
  EXPECT_EQ(filter.summary().analyses, steps - steps / 3);
  EXPECT_LT((filter.state() - kf.s).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((filter.thetaCovariance() - kf.P.bottomRightCorner(3, 3)).cwiseAbs().maxCoeff(), 1e-9);
  const Eigen::MatrixXd P = filter.reducedBasis() * filter.reducedCovariance() *
                            filter.reducedBasis().transpose();
  EXPECT_LT((P - kf.P).cwiseAbs().maxCoeff(), 1e-9);
  // ... and the estimate did move away from the prior toward the data.
  EXPECT_GT((filter.theta() - sys->theta0).norm(), 0.5);
}

INSTANTIATE_TEST_SUITE_P(
    AllSigmaPoints, LinearKalman,
    ::testing::Combine(::testing::Values(SigmaPointType::Simplex, SigmaPointType::Canonical,
                                         SigmaPointType::Star),
                       ::testing::Bool()));

TEST(Roukf, ParameterOnlyCorrectionLeavesTheStateAtTheForecast) {
  const int steps = 20;
  auto sys = makeSystem(6, 2, 3, steps, false);
  const ModelFactory factory = [sys] { return std::make_unique<LinearModel>(sys); };
  SerialEnsemble ensemble(factory);
  RoukfOptions options;
  options.correct_parameters_only = true;
  RoukfFilter filter(factory, ensemble, options);
  // Before each analysis, the forecast of X is A X + B θ from the previous estimate.
  for (int k = 1; k <= steps; ++k) {
    const Eigen::VectorXd before = filter.state();
    filter.step(k * sys->dt);
    const Eigen::VectorXd forecast = sys->A * before.head(6) + sys->B * before.tail(2);
    EXPECT_LT((filter.state().head(6) - forecast).cwiseAbs().maxCoeff(), 1e-12) << k;
  }
  const KalmanResult kf = kalman(*sys, Eigen::MatrixXd::Identity(2, 2), steps, true);
  EXPECT_LT((filter.state() - kf.s).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Roukf, HistoryRecordsEveryStepAndCovarianceShrinks) {
  auto sys = makeSystem(5, 2, 3, 30, false);
  const ModelFactory factory = [sys] { return std::make_unique<LinearModel>(sys); };
  SerialEnsemble ensemble(factory);
  RoukfFilter filter(factory, ensemble);
  std::vector<double> times;
  for (int k = 1; k <= 30; ++k) times.push_back(k * sys->dt);
  int calls = 0;
  filter.run(times, [&](double, std::string_view) { return ++calls > 0; });
  EXPECT_EQ(calls, 30);
  ASSERT_EQ(filter.history().size(), 30u);
  EXPECT_FALSE(filter.history()[2].analysed);  // k = 3 has no data
  EXPECT_TRUE(filter.history()[3].analysed);
  EXPECT_LT(filter.thetaCovariance().trace(), 0.5 * 2.0);
  EXPECT_THROW(filter.run(times, {}), InvalidInput);  // not after the current time
}

TEST(Roukf, CancelStopsTheRun) {
  auto sys = makeSystem(5, 2, 3, 10, false);
  const ModelFactory factory = [sys] { return std::make_unique<LinearModel>(sys); };
  SerialEnsemble ensemble(factory);
  RoukfFilter filter(factory, ensemble);
  const std::vector<double> times = {0.1, 0.2, 0.3};
  EXPECT_THROW(filter.run(times, [](double f, std::string_view) { return f < 0.5; }), Cancelled);
  EXPECT_EQ(filter.summary().steps, 2);
}

TEST(Roukf, RejectsABadPrior) {
  auto sys = makeSystem(5, 2, 3, 10, false);
  const ModelFactory factory = [sys] { return std::make_unique<LinearModel>(sys); };
  SerialEnsemble ensemble(factory);
  RoukfOptions o;
  o.prior_covariance = Eigen::Matrix2d{{1.0, 2.0}, {2.0, 1.0}};  // indefinite
  EXPECT_THROW(RoukfFilter(factory, ensemble, o), InvalidInput);
  o.prior_covariance = Eigen::Matrix2d{{1.0, 0.5}, {0.0, 1.0}};  // not symmetric
  EXPECT_THROW(RoukfFilter(factory, ensemble, o), InvalidInput);
  o.prior_covariance = Eigen::Matrix3d::Identity();  // wrong size
  EXPECT_THROW(RoukfFilter(factory, ensemble, o), InvalidOption);
  RoukfOptions t;
  t.initial_theta = Eigen::Vector3d(1, 2, 3);
  std::string why;
  EXPECT_FALSE(t.isValid(2, &why));
  EXPECT_NE(why.find("initial"), std::string::npos);
  EXPECT_THROW(DiagonalWeight(Eigen::Vector2d(1.0, -1e-9)), InvalidInput);
  EXPECT_THROW(DiagonalWeight(Eigen::Vector2d(0.0, 0.0)), InvalidInput);
  EXPECT_THROW(DiagonalWeight(Eigen::Vector2d(1.0, std::nan(""))), InvalidInput);
  EXPECT_NO_THROW(DiagonalWeight(Eigen::Vector2d(1.0, 0.0)));  // the second is ignored
}


// A state long enough (20 000 entries, many blocks of the filter's row-parallel pass) for the
// filter algebra to run on several threads: a damped ring, each entry driven by one θ_k,
// observed at every 50th entry.
class RingModel final : public Model {
 public:
  static constexpr int kLength = 20000, kParameters = 4;
  RingModel() : x_(Eigen::VectorXd::Zero(kLength + kParameters)) {}
  std::size_t stateSize() const override { return x_.size(); }
  std::size_t parameterCount() const override { return kParameters; }
  double time() const override { return k_ * 0.1; }
  void getState(std::span<double> x) const override { std::copy_n(x_.data(), x_.size(), x.data()); }
  void setState(std::span<const double> x, double t) override {
    std::copy(x.begin(), x.end(), x_.data());
    k_ = std::lround(t / 0.1);
  }
  void advanceTo(double t) override {
    for (; k_ < std::lround(t / 0.1); ++k_) {
      Eigen::VectorXd next(kLength);
      for (int i = 0; i < kLength; ++i)
        next[i] = 0.8 * x_[i] + 0.1 * x_[(i + 1) % kLength] +
                  0.1 * std::sin(x_[kLength + i % kParameters] + 0.01 * i);
      x_.head(kLength) = next;
    }
  }
  std::size_t observationSize(double) const override { return kLength / 50; }
  void observe(std::span<double> z) const override {
    for (std::size_t j = 0; j < z.size(); ++j) z[j] = x_[static_cast<Eigen::Index>(50 * j)];
  }
  bool hasData(double t) const override { return std::lround(t / 0.1) % 4 != 0; }
  void data(double, std::span<double> y) const override { std::fill(y.begin(), y.end(), 0.07); }
  std::shared_ptr<const ObservationWeight> weight(double) const override {
    return DiagonalWeight::fromVariance(kLength / 50, 0.01);
  }

 private:
  Eigen::VectorXd x_;
  long k_ = 0;
};

// The filter's algebra is row-parallel in fixed blocks: the same estimate at 1, 2 and 3
// threads, and a run restarted from a checkpoint (which resamples the particles instead of
// taking them from the previous step's fused pass) ends on the same bits.
TEST(Roukf, LongStateIsBitIdenticalAtAnyThreadCountAndAfterARestart) {
  const ModelFactory factory = [] { return std::make_unique<RingModel>(); };
  const int steps = 12, stop = 5;
  auto run = [&](int threads, int from, int to, const std::filesystem::path& in,
                 const std::filesystem::path& out) {
    tbb::task_arena arena(threads);
    Eigen::MatrixXd result;
    arena.execute([&] {
      SerialEnsemble ensemble(factory);
      RoukfFilter filter(factory, ensemble);
      if (!in.empty()) filter.readCheckpoint(in);
      for (int k = from; k <= to; ++k) filter.step(k * 0.1);
      if (!out.empty()) filter.writeCheckpoint(out);
      const Eigen::Index n = filter.state().size(), p = RingModel::kParameters;
      result = Eigen::MatrixXd::Zero(n + p, 1 + p);  // [x⁺, L] over [U⁻¹, 0]
      result.topRows(n) << filter.state(), filter.reducedBasis();
      result.bottomLeftCorner(p, p) = filter.reducedCovariance();
    });
    return result;
  };
  const Eigen::MatrixXd one = run(1, 1, steps, {}, {});
  EXPECT_GT((one.col(0).tail(RingModel::kParameters)).cwiseAbs().maxCoeff(), 1e-3);
  for (int threads : {2, 3})
    EXPECT_TRUE(test_support::sameBits(one, run(threads, 1, steps, {}, {}))) << threads;
  const auto file = std::filesystem::temp_directory_path() / "arteria_roukf_ring_restart.h5";
  run(2, 1, stop, {}, file);
  EXPECT_TRUE(test_support::sameBits(one, run(2, stop + 1, steps, file, {})));
  std::filesystem::remove(file);
}

}  // namespace
}  // namespace arteria::assimilation
