// Ensemble executors: run the p + 1 (or 2p, 2p + 1) particles of one filter step. All
// engines give bit-identical results, because each particle always runs on its own model
// instance, alone, in the same code path; only where it runs changes. The filter algebra
// stays on the caller's side (rank 0 for MPI).
#pragma once

#include "assimilation/model.hpp"

#include <Eigen/Dense>

#include <memory>
#include <string>
#include <vector>

namespace arteria::assimilation {

class Ensemble {
 public:
  virtual ~Ensemble() = default;
  // Propagates every column of `states` (n × r, column i = particle i at time t0, s) to
  // t1 on particle i's own model instance and writes the result back in place. If
  // `observations` is given, it must be sized m × r by the caller; column i receives
  // h(propagated particle i). Instances are created on first use, one per column.
  virtual void propagate(double t0, double t1, Eigen::MatrixXd& states,
                         Eigen::MatrixXd* observations) = 0;
  virtual std::string engine() const = 0;  // "serial", "threads", "mpi"
  virtual int workers() const = 0;
};

// Runs particles one after the other on the calling thread.
class SerialEnsemble final : public Ensemble {
 public:
  explicit SerialEnsemble(ModelFactory factory);
  void propagate(double t0, double t1, Eigen::MatrixXd& states,
                 Eigen::MatrixXd* observations) override;
  std::string engine() const override { return "serial"; }
  int workers() const override { return 1; }

 private:
  ModelFactory factory_;
  std::vector<std::unique_ptr<Model>> models_;
};

// Runs particles concurrently on a TBB arena of `threads` threads (0: TBB's default). The
// model instances must be independent (no shared mutable state); a model may use TBB
// inside, which nests in the same arena.
class ThreadEnsemble final : public Ensemble {
 public:
  ThreadEnsemble(ModelFactory factory, int threads);
  void propagate(double t0, double t1, Eigen::MatrixXd& states,
                 Eigen::MatrixXd* observations) override;
  std::string engine() const override { return "threads"; }
  int workers() const override { return threads_; }

 private:
  ModelFactory factory_;
  int threads_;
  std::vector<std::unique_ptr<Model>> models_;
};

// The one particle step every engine runs: setState(x, t0), advanceTo(t1), getState(x),
// observe(z) if z is not empty. Exposed so that the MPI engine (and tests) share it.
void propagateParticle(Model& model, double t0, double t1, std::span<double> x,
                       std::span<double> z);

// Creates instances [models.size(), count) with `factory` and checks their sizes against n.
void ensureInstances(const ModelFactory& factory, std::vector<std::unique_ptr<Model>>& models,
                     std::size_t count, std::size_t n);

// "serial" or "threads" (MPI needs a communicator: see ensemble_mpi.hpp).
std::unique_ptr<Ensemble> makeEnsemble(const std::string& engine, ModelFactory factory,
                                       int workers);

}  // namespace arteria::assimilation
