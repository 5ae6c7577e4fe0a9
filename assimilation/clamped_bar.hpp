// Verdandi's ClampedBar example as a Model, for the cross-check of the filter against
// Verdandi's ROUKF (METHOD.md §5): a 1D P1 bar (length 1, E = ρ = 1), node 0 clamped by
// pseudo-elimination, mid-point Newmark, Rayleigh damping, a sinusoidal load, and two
// (or K) parameter regions for a force factor θ_f or a stiffness exponent θ_s
// (E_e = E · 2^θ_s). Dimensionless, as in Verdandi.
#pragma once

#include "assimilation/model.hpp"

#include <Eigen/Dense>

#include <memory>
#include <vector>

namespace arteria::assimilation {

enum class ClampedBarParameter { Force, Stiffness };

// How the Newmark system is solved each step. Direct is the reference; Gmres mimics
// Verdandi's unpreconditioned restarted GMRES (zero initial guess, stop at
// ‖r‖ ≤ tolerance ‖b‖), to show how much of a difference to Verdandi its solver explains.
enum class ClampedBarSolver { Direct, Gmres };

struct ClampedBarOptions {
  int elements = 10;               // Nx; nodes 0..Nx, node 0 clamped
  double length = 1.0;
  double young_modulus = 1.0;      // E
  double mass_density = 1.0;       // ρ
  double mass_damping = 1e-3;      // Rayleigh C = a M + b K, K at the base E (Verdandi)
  double stiffness_damping = 1e-3;
  double time_step = 0.01;         // Δt
  double final_time = 10.0;        // T, enters the load sin(π (t + Δt/2) / T)
  // Which θ is in the state (and estimated); the other one stays fixed.
  ClampedBarParameter estimated = ClampedBarParameter::Force;
  // Per-region values; their sizes set the region counts. Region of element e:
  // index(e) with index = sort(i mod K, i = 0..Nx), Verdandi's rule.
  Eigen::VectorXd theta_force = Eigen::Vector2d(1.5, 1.7);
  Eigen::VectorXd theta_stiffness = Eigen::Vector2d(1.0, 1.0);
  std::vector<int> observed_nodes = {1, 2, 3, 4, 5};  // displacements observed
  double observation_variance = 0.01;                 // W = variance · Id
  // data[k] = observed displacements at t = k Δt; an empty entry means no data then.
  std::shared_ptr<const std::vector<Eigen::VectorXd>> data;
  ClampedBarSolver solver = ClampedBarSolver::Direct;
  int gmres_restart = 5;
  double gmres_tolerance = 1e-6;
};

class ClampedBar final : public Model {
 public:
  // Starts at rest (Y = V = 0) at t = 0. Throws InvalidOption for bad options.
  explicit ClampedBar(ClampedBarOptions options);

  // State: [Y(nodes 1..Nx), V(nodes 1..Nx), θ_estimated(K)].
  std::size_t stateSize() const override;
  std::size_t parameterCount() const override;
  double time() const override { return step_ * options_.time_step; }
  void getState(std::span<double> x) const override;
  void setState(std::span<const double> x, double time) override;
  // `time` must lie on the grid k Δt (to 1e-6 Δt).
  void advanceTo(double time) override;
  std::size_t observationSize(double time) const override;
  void observe(std::span<double> z) const override;
  bool hasData(double time) const override;
  void data(double time, std::span<double> y) const override;
  std::shared_ptr<const ObservationWeight> weight(double time) const override;

  // One Newmark step from t_k to t_{k+1}.
  void step();
  const Eigen::VectorXd& displacement() const { return Y_; }  // all nodes, 0..Nx

 private:
  long long stepIndex(double time) const;
  void assemble();
  Eigen::VectorXd gmres(const Eigen::VectorXd& b) const;

  ClampedBarOptions options_;
  std::vector<int> force_region_, stiffness_region_;  // per element
  long long step_ = 0;
  Eigen::VectorXd Y_, V_;  // nodes 0..Nx
  Eigen::VectorXd theta_;  // the estimated θ, as assembled
  Eigen::MatrixXd mass_, newmark0_, newmark1_;
  Eigen::LLT<Eigen::MatrixXd> solver_;
  Eigen::VectorXd load_;  // M_θf · 1 with node 0 eliminated
  std::shared_ptr<const ObservationWeight> weight_;
};

// Runs the bar with `truth` (its θ values) for `steps` steps and returns the observed
// displacements: result[k] at t = k Δt, result[0] empty (no analysis at the start).
std::vector<Eigen::VectorXd> simulateClampedBarData(const ClampedBarOptions& truth, int steps);

// Verdandi's twin experiment: data from a truth run with the default θ (force (1.5, 1.7),
// stiffness (1, 1)) for `steps` steps, and a factory of bars that start from the estimated θ
// at (1, 1) (force) or (0, 0) (stiffness), with `solver` for both runs.
ModelFactory clampedBarTwinExperiment(ClampedBarParameter estimated, int steps,
                                      ClampedBarSolver solver = ClampedBarSolver::Direct);

}  // namespace arteria::assimilation
