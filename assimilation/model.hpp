// The interface between the ROUKF and a model (the wall model, the 3D FSI solver, test
// models). One Model instance is one particle: the ensemble executor owns one instance per
// sigma point, made by a ModelFactory, so particles can run concurrently on threads or on
// other MPI ranks. A model therefore keeps no global state; anything it needs (meshes,
// data, a communicator of its own) is captured by the factory.
//
// State convention: a full state vector x = (X, θ) of length n = stateSize(), the
// p = parameterCount() parameters θ last. X is everything needed to restart the model
// (for a time-stepping solver: displacements, velocities, previous time levels, lumped
// Windkessel pressures...), so that two instances given the same x and time evolve
// bit-identically. The filter never looks inside X; it only forms weighted sums of states.
#pragma once

#include <Eigen/Sparse>

#include <cstddef>
#include <functional>
#include <memory>
#include <span>

namespace arteria::assimilation {

// The observation-error weight W⁻¹ as an operator on observation space, so that large
// observation vectors (signed distances at every interface node, weighted by γ M_Σ) never
// need a dense m × m matrix.
class ObservationWeight {
 public:
  virtual ~ObservationWeight() = default;
  virtual std::size_t size() const = 0;
  // out = W⁻¹ r; both of length size(), not aliased. Must be deterministic (fixed order).
  virtual void apply(const double* r, double* out) const = 0;
};

// W⁻¹ = diag(w), e.g. γ times the lumped interface areas (mm²) for signed distances.
class DiagonalWeight final : public ObservationWeight {
 public:
  // Entries must be finite and ≥ 0, not all 0. A zero ignores that observation (W⁻¹ is only
  // ever applied, never inverted), e.g. a wall node that belongs to no region.
  explicit DiagonalWeight(Eigen::VectorXd diagonal);
  // W = variance · Id, i.e. W⁻¹ = Id / variance.
  static std::shared_ptr<DiagonalWeight> fromVariance(std::size_t m, double variance);
  std::size_t size() const override { return static_cast<std::size_t>(diagonal_.size()); }
  void apply(const double* r, double* out) const override;
  const Eigen::VectorXd& diagonal() const { return diagonal_; }

 private:
  Eigen::VectorXd diagonal_;
};

// A general sparse symmetric W⁻¹ (e.g. the consistent interface mass matrix times γ).
class SparseWeight final : public ObservationWeight {
 public:
  // Throws InvalidInput unless square.
  explicit SparseWeight(Eigen::SparseMatrix<double, Eigen::RowMajor> matrix);
  std::size_t size() const override { return static_cast<std::size_t>(matrix_.rows()); }
  void apply(const double* r, double* out) const override;

 private:
  Eigen::SparseMatrix<double, Eigen::RowMajor> matrix_;
};

class Model {
 public:
  virtual ~Model() = default;

  // --- dynamics (called on every instance, possibly on worker threads or ranks) ---
  virtual std::size_t stateSize() const = 0;       // n, θ included
  virtual std::size_t parameterCount() const = 0;  // p
  virtual double time() const = 0;                 // s
  // Copies the full restartable state into x (length n).
  virtual void getState(std::span<double> x) const = 0;
  // Replaces the whole state and the time (s). Must accept any θ (e.g. re-assemble).
  virtual void setState(std::span<const double> x, double time) = 0;
  // Advances from time() to `time` (s, > time()) in as many internal steps as it needs.
  virtual void advanceTo(double time) = 0;
  // h(x) of the current state at the current time: m = observationSize(time()) values,
  // laid out like data(). For signed distances: the distance of each model node (mm).
  virtual std::size_t observationSize(double time) const = 0;
  virtual void observe(std::span<double> z) const = 0;

  // --- data (only called on the filter's own instance, on the filter's rank) ---
  // Whether data exist at `time` (s); the filter corrects only then.
  virtual bool hasData(double time) const = 0;
  // The data y at `time` (length observationSize(time)). Default: zeros, which is what a
  // signed-distance observation compares against.
  virtual void data(double time, std::span<double> y) const;
  // W⁻¹ at `time`; its size() must equal observationSize(time).
  virtual std::shared_ptr<const ObservationWeight> weight(double time) const = 0;
};

// Makes one fresh instance in its initial state (time, X and the model's own θ0). Called
// from one thread at a time; the instances it returns must not share mutable state.
using ModelFactory = std::function<std::unique_ptr<Model>()>;

}  // namespace arteria::assimilation
