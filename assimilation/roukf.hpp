// The reduced-order unscented Kalman filter with simplex sigma points (Moireau & Chapelle
// 2011; METHOD.md §5) for estimating the parameters θ ∈ R^p of a model whose state
// x = (X, θ) has n entries. The covariance is kept as P = L U⁻¹ Lᵀ with L n × p and U p × p;
// the filter's own algebra is O(n p²) per step and never forms an n × n (or m × m) matrix.
//
// One step n → n+1 (step(t)):
//   sampling     C = chol(U⁻¹), x(i) = x⁺ + L C I(i)
//   propagation  x(i) ← model from tₙ to t (the ensemble engine, in parallel)
//                x⁻ = Σ α x(i), L = Σ α x(i) I(i)ᵀ
//   correction   only if the model has data at t:
//                z(i) = h(x(i)), z̄ = Σ α z(i), HL = Σ α z(i) I(i)ᵀ,
//                U = Id + HLᵀ W⁻¹ HL, x⁺ = x⁻ + L U⁻¹ HLᵀ W⁻¹ (y − z̄)
//                otherwise U = Id, x⁺ = x⁻.
// Start: x⁺ = the model's initial state, L0 = [0; Id_p], U0 = (P0θ)⁻¹.
#pragma once

#include "assimilation/ensemble.hpp"
#include "assimilation/model.hpp"
#include "assimilation/sigma_points.hpp"
#include "core/progress.hpp"

#include <Eigen/Dense>

#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace arteria::assimilation {

struct RoukfOptions {
  // Simplex (p + 1 particles) is the ROUKF's own; canonical and star are kept for
  // comparison. All give the exact Kalman filter on linear models.
  SigmaPointType sigma_points = SigmaPointType::Simplex;
  // Prior covariance P0θ of θ (p × p, symmetric positive definite). Empty: Id_p.
  Eigen::MatrixXd prior_covariance;
  // θ at the start. Empty: the θ in the model's initial state.
  Eigen::VectorXd initial_theta;
  // Correct only θ at an analysis and keep X at the forecast mean x⁻ (for models whose
  // state must stay a solution of their own equations). L and U are updated as usual.
  bool correct_parameters_only = false;

  // False, with a one-line reason, if the options do not fit a model with p parameters.
  bool isValid(int p, std::string* why) const;
};

// θ after step k (after the correction, if the step had data).
struct RoukfRecord {
  double time = 0;                   // s
  Eigen::VectorXd theta;             // p
  Eigen::MatrixXd theta_covariance;  // L_θ U⁻¹ L_θᵀ, p × p
  bool analysed = false;             // whether data were assimilated at this time
};

struct RoukfSummary {
  int steps = 0;
  int analyses = 0;
  double model_seconds = 0;   // wall time inside the ensemble (particle propagation)
  double filter_seconds = 0;  // wall time of the filter's own algebra
  std::string engine;
  int workers = 0;
  std::string briefReport() const;
};

class RoukfFilter {
 public:
  // Makes the filter's own model instance (initial state, data, weights) with `factory`.
  // The ensemble must run instances of the same model. Throws InvalidInput for a prior
  // that is not symmetric positive definite, InvalidOption for other bad options.
  RoukfFilter(const ModelFactory& factory, Ensemble& ensemble, RoukfOptions options = {});

  // One sampling–propagation–(correction) cycle from time() to `time` (s, > time()).
  void step(double time);
  // step() through `times` (strictly increasing, s). The callback may cancel (Cancelled).
  void run(std::span<const double> times, const ProgressCallback& progress = {});

  double time() const { return time_; }
  int parameterCount() const { return p_; }
  // x⁺ (n): the estimated model state, θ last.
  const Eigen::VectorXd& state() const { return x_; }
  Eigen::VectorXd theta() const { return x_.tail(p_); }
  // L_θ U⁻¹ L_θᵀ: the covariance of θ.
  Eigen::MatrixXd thetaCovariance() const;
  const Eigen::MatrixXd& reducedBasis() const { return L_; }         // L, n × p
  const Eigen::MatrixXd& reducedCovariance() const { return Uinv_; }  // U⁻¹, p × p
  const std::vector<RoukfRecord>& history() const { return history_; }
  const RoukfSummary& summary() const { return summary_; }
  const SigmaPoints& sigmaPoints() const { return sigma_; }

  // The whole estimation (x⁺, L, U⁻¹, time, step counts, history) to HDF5, written
  // atomically. Particles are resampled from these at every step, so a filter that reads
  // this file continues bit-identically to one that never stopped.
  void writeCheckpoint(const std::filesystem::path& file) const;
  // Throws IoError for an unreadable file, InvalidInput if it was written for another
  // model size, parameter count or sigma-point type.
  void readCheckpoint(const std::filesystem::path& file);

 private:
  // particles_ = x⁺ + L S from the stored (x⁺, L, U⁻¹).
  void sample();
  // U⁻¹ from the observations of the particles; returns c with x⁺ = x⁻ + L c.
  Eigen::VectorXd analyse(const Eigen::MatrixXd& observations, double time);
  // x⁻, L, x⁺ = x⁻ + L c (c empty: no data) and the next particles, in one pass.
  void update(const Eigen::VectorXd& c);
  void record(bool analysed);

  std::unique_ptr<Model> model_;
  Ensemble& ensemble_;
  RoukfOptions options_;
  SigmaPoints sigma_;
  int n_ = 0;
  int p_ = 0;
  double time_ = 0;
  Eigen::VectorXd x_;     // x⁺
  Eigen::MatrixXd L_;     // n × p
  Eigen::MatrixXd Uinv_;  // p × p
  std::vector<RoukfRecord> history_;
  RoukfSummary summary_;
  // Kept between steps: (p + 1) · n doubles are worth not re-faulting every step. After a
  // step the particles are already resampled from (x⁺, L, U⁻¹) for the next one (sampled_);
  // a restart resamples them with the same arithmetic, so it stays bit-identical.
  Eigen::MatrixXd particles_, observations_;
  bool sampled_ = false;
};

}  // namespace arteria::assimilation
