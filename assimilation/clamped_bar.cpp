#include "assimilation/clamped_bar.hpp"

#include "core/error.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace arteria::assimilation {

namespace {

std::vector<int> regionIndex(int elements, int regions) {
  std::vector<int> index(static_cast<std::size_t>(elements) + 1);
  for (int i = 0; i <= elements; ++i) index[i] = i % regions;
  std::sort(index.begin(), index.end());
  index.pop_back();  // Verdandi builds Nx + 1 entries and uses the first Nx
  return index;
}

// Node 0 clamped: diagonal 1, off-diagonals 0, as Verdandi does on every assembled matrix.
void pseudoEliminate(Eigen::MatrixXd& A) {
  A.row(0).setZero();
  A.col(0).setZero();
  A(0, 0) = 1;
}

}  // namespace

ClampedBar::ClampedBar(ClampedBarOptions options) : options_(std::move(options)) {
  const auto& o = options_;
  if (o.elements < 2) throw InvalidOption("clamped bar elements", "need at least 2");
  if (!(o.time_step > 0) || !(o.final_time > 0) || !(o.length > 0))
    throw InvalidOption("clamped bar", "time step, final time and length must be > 0");
  if (o.theta_force.size() < 1 || o.theta_stiffness.size() < 1)
    throw InvalidOption("clamped bar", "need at least one region per parameter");
  for (int node : o.observed_nodes)
    if (node < 1 || node > o.elements)
      throw InvalidOption("clamped bar observed node", fmt::format("{} is not in 1..{}", node,
                                                                   o.elements));
  force_region_ = regionIndex(o.elements, static_cast<int>(o.theta_force.size()));
  stiffness_region_ = regionIndex(o.elements, static_cast<int>(o.theta_stiffness.size()));
  Y_ = Eigen::VectorXd::Zero(o.elements + 1);
  V_ = Eigen::VectorXd::Zero(o.elements + 1);
  theta_ = o.estimated == ClampedBarParameter::Force ? o.theta_force : o.theta_stiffness;
  weight_ = DiagonalWeight::fromVariance(o.observed_nodes.size(), o.observation_variance);
  assemble();
}

std::size_t ClampedBar::stateSize() const {
  return 2 * static_cast<std::size_t>(options_.elements) + parameterCount();
}

std::size_t ClampedBar::parameterCount() const { return static_cast<std::size_t>(theta_.size()); }

void ClampedBar::assemble() {
  const auto& o = options_;
  const int N = o.elements;
  const double dx = o.length / N, dt = o.time_step;
  const Eigen::VectorXd& tf =
      o.estimated == ClampedBarParameter::Force ? theta_ : o.theta_force;
  const Eigen::VectorXd& ts =
      o.estimated == ClampedBarParameter::Stiffness ? theta_ : o.theta_stiffness;
  Eigen::Matrix2d Me, Ke;
  Me << 1, 0.5, 0.5, 1;
  Me *= o.mass_density * dx / 3;
  Ke << 1, -1, -1, 1;
  Ke *= o.young_modulus / dx;
  const Eigen::Matrix2d Ce = o.mass_damping * Me + o.stiffness_damping * Ke;

  mass_ = Eigen::MatrixXd::Zero(N + 1, N + 1);
  Eigen::MatrixXd force_mass = mass_;
  newmark0_ = mass_;
  newmark1_ = mass_;
  for (int e = 0; e < N; ++e) {
    const double stiffness = std::pow(2.0, ts[stiffness_region_[e]]);
    const Eigen::Matrix2d common = 2.0 / (dt * dt) * Me + Ce / dt;
    mass_.block<2, 2>(e, e) += Me;
    force_mass.block<2, 2>(e, e) += tf[force_region_[e]] * Me;
    newmark0_.block<2, 2>(e, e) += common - 0.5 * stiffness * Ke;
    newmark1_.block<2, 2>(e, e) += common + 0.5 * stiffness * Ke;
  }
  pseudoEliminate(mass_);
  pseudoEliminate(force_mass);
  pseudoEliminate(newmark1_);
  load_ = force_mass * Eigen::VectorXd::Ones(N + 1);
  load_[0] = 0;
  solver_.compute(newmark1_);
  if (solver_.info() != Eigen::Success)
    throw InvalidInput("clamped bar", "Newmark matrix is not positive definite (θ too small?)");
}

void ClampedBar::step() {
  const auto& o = options_;
  const double dt = o.time_step;
  const double t_next = double(step_ + 1) * dt;
  const double amplitude = std::sin(std::numbers::pi * (t_next + 0.5 * dt) / o.final_time);
  Eigen::VectorXd rhs = amplitude * load_ + (2.0 / dt) * (mass_ * V_) + newmark0_ * Y_;
  rhs[0] = 0;
  const Eigen::VectorXd Y1 =
      o.solver == ClampedBarSolver::Direct ? Eigen::VectorXd(solver_.solve(rhs)) : gmres(rhs);
  V_ = (2.0 / dt) * (Y1 - Y_) - V_;
  Y_ = Y1;
  ++step_;
}

// Restarted GMRES(m) with modified Gram–Schmidt and Givens rotations (Saad & Schultz 1986).
Eigen::VectorXd ClampedBar::gmres(const Eigen::VectorXd& b) const {
  const Eigen::MatrixXd& A = newmark1_;
  const int n = static_cast<int>(b.size()), m = options_.gmres_restart;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  const double bnorm = b.norm() > 0 ? b.norm() : 1.0;
  const double tol = options_.gmres_tolerance;
  Eigen::VectorXd r = b;
  double beta = r.norm();
  for (int iteration = 0; iteration < 1000 && beta > tol * bnorm;) {
    Eigen::MatrixXd V = Eigen::MatrixXd::Zero(n, m + 1), H = Eigen::MatrixXd::Zero(m + 1, m);
    Eigen::VectorXd cs = Eigen::VectorXd::Zero(m), sn = cs, g = Eigen::VectorXd::Zero(m + 1);
    V.col(0) = r / beta;
    g[0] = beta;
    int k = 0;
    for (; k < m && iteration < 1000; ++k, ++iteration) {
      Eigen::VectorXd w = A * V.col(k);
      for (int j = 0; j <= k; ++j) {
        H(j, k) = w.dot(V.col(j));
        w -= H(j, k) * V.col(j);
      }
      H(k + 1, k) = w.norm();
      if (H(k + 1, k) > 0) V.col(k + 1) = w / H(k + 1, k);
      for (int j = 0; j < k; ++j) {
        const double t = cs[j] * H(j, k) + sn[j] * H(j + 1, k);
        H(j + 1, k) = -sn[j] * H(j, k) + cs[j] * H(j + 1, k);
        H(j, k) = t;
      }
      const double d = std::hypot(H(k, k), H(k + 1, k));
      cs[k] = H(k, k) / d;
      sn[k] = H(k + 1, k) / d;
      H(k, k) = d;
      H(k + 1, k) = 0;
      g[k + 1] = -sn[k] * g[k];
      g[k] = cs[k] * g[k];
      if (std::abs(g[k + 1]) <= tol * bnorm) {
        ++k;
        break;
      }
    }
    const Eigen::VectorXd y =
        H.topLeftCorner(k, k).triangularView<Eigen::Upper>().solve(g.head(k));
    x += V.leftCols(k) * y;
    r = b - A * x;
    beta = r.norm();
  }
  return x;
}

long long ClampedBar::stepIndex(double time) const {
  const double k = std::round(time / options_.time_step);
  if (std::abs(time - k * options_.time_step) > 1e-6 * options_.time_step || k < 0)
    throw InvalidInput("clamped bar", fmt::format("t = {} s is not on the time grid of step {} s",
                                                  time, options_.time_step));
  return static_cast<long long>(k);
}

void ClampedBar::getState(std::span<double> x) const {
  const int N = options_.elements;
  for (int i = 0; i < N; ++i) {
    x[i] = Y_[i + 1];
    x[N + i] = V_[i + 1];
  }
  for (Eigen::Index k = 0; k < theta_.size(); ++k) x[2 * N + k] = theta_[k];
}

void ClampedBar::setState(std::span<const double> x, double time) {
  if (x.size() != stateSize())
    throw InvalidInput("clamped bar", fmt::format("state of {} entries, expected {}", x.size(),
                                                  stateSize()));
  const int N = options_.elements;
  step_ = stepIndex(time);
  Y_[0] = V_[0] = 0;
  for (int i = 0; i < N; ++i) {
    Y_[i + 1] = x[i];
    V_[i + 1] = x[N + i];
  }
  bool changed = false;
  for (Eigen::Index k = 0; k < theta_.size(); ++k) {
    changed = changed || theta_[k] != x[2 * N + k];
    theta_[k] = x[2 * N + k];
  }
  if (changed) assemble();
}

void ClampedBar::advanceTo(double time) {
  const long long target = stepIndex(time);
  while (step_ < target) step();
}

std::size_t ClampedBar::observationSize(double) const { return options_.observed_nodes.size(); }

void ClampedBar::observe(std::span<double> z) const {
  for (std::size_t i = 0; i < options_.observed_nodes.size(); ++i)
    z[i] = Y_[options_.observed_nodes[i]];
}

bool ClampedBar::hasData(double time) const {
  if (!options_.data) return false;
  const long long k = stepIndex(time);
  return k < static_cast<long long>(options_.data->size()) && (*options_.data)[k].size() > 0;
}

void ClampedBar::data(double time, std::span<double> y) const {
  const Eigen::VectorXd& d = options_.data->at(static_cast<std::size_t>(stepIndex(time)));
  if (static_cast<std::size_t>(d.size()) != y.size())
    throw InvalidInput("clamped bar data", "wrong number of observed displacements");
  std::copy(d.data(), d.data() + d.size(), y.begin());
}

std::shared_ptr<const ObservationWeight> ClampedBar::weight(double) const { return weight_; }

std::vector<Eigen::VectorXd> simulateClampedBarData(const ClampedBarOptions& truth, int steps) {
  ClampedBar bar(truth);
  std::vector<Eigen::VectorXd> data(static_cast<std::size_t>(steps) + 1);
  for (int k = 1; k <= steps; ++k) {
    bar.step();
    data[k].resize(static_cast<Eigen::Index>(truth.observed_nodes.size()));
    bar.observe({data[k].data(), static_cast<std::size_t>(data[k].size())});
  }
  return data;
}

ModelFactory clampedBarTwinExperiment(ClampedBarParameter estimated, int steps,
                                      ClampedBarSolver solver) {
  ClampedBarOptions o;
  o.estimated = estimated;
  o.solver = solver;
  o.data = std::make_shared<std::vector<Eigen::VectorXd>>(simulateClampedBarData(o, steps));
  if (estimated == ClampedBarParameter::Force)
    o.theta_force = Eigen::Vector2d(1, 1);
  else
    o.theta_stiffness = Eigen::Vector2d(0, 0);
  return [o] { return std::make_unique<ClampedBar>(o); };
}

}  // namespace arteria::assimilation
