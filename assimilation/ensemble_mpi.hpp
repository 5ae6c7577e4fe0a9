// The MPI ensemble engine: particles spread over the ranks of a communicator in contiguous
// blocks (rank 0 takes the first), states sent with MPI, the filter algebra on rank 0.
// Built when ARTERIA_WITH_MPI is on and MPI is found (ARTERIA_HAVE_MPI is then defined).
//
// Usage, on every rank after MPI_Init:
//   MpiEnsemble ensemble(factory, MPI_COMM_WORLD);
//   if (ensemble.isRoot()) { RoukfFilter filter(factory, ensemble, options); ...;
//                            ensemble.shutdown(); }
//   else ensemble.serve();
// A model that is itself distributed gets its own communicator through the factory (e.g.
// one made with MPI_Comm_split by the caller); this engine only needs each particle's
// state gathered on the rank that owns the particle.
#pragma once

#include "assimilation/ensemble.hpp"

#include <mpi.h>

namespace arteria::assimilation {

class MpiEnsemble final : public Ensemble {
 public:
  // Collective over `comm` (which is duplicated, so the engine's messages never mix with
  // the caller's).
  MpiEnsemble(ModelFactory factory, MPI_Comm comm);
  // On rank 0, stops the workers if shutdown() was not called.
  ~MpiEnsemble() override;
  MpiEnsemble(const MpiEnsemble&) = delete;
  MpiEnsemble& operator=(const MpiEnsemble&) = delete;

  bool isRoot() const { return rank_ == 0; }
  int rank() const { return rank_; }

  // Rank 0 only. A model exception on any rank is rethrown here as arteria::Error naming
  // the rank; the workers keep serving.
  void propagate(double t0, double t1, Eigen::MatrixXd& states,
                 Eigen::MatrixXd* observations) override;
  std::string engine() const override { return "mpi"; }
  int workers() const override { return size_; }

  // Ranks other than 0: answers propagate requests until rank 0 calls shutdown().
  void serve();
  // Rank 0: releases the workers from serve(). Idempotent.
  void shutdown();

  // How many particle propagations this rank has run (to see the work was spread).
  long long localRuns() const { return local_runs_; }

  // Particles [first, first + count) of r that `rank` owns out of `ranks`.
  static std::pair<int, int> block(int r, int ranks, int rank);

 private:
  // One propagate round seen from this rank; the header has been broadcast.
  void round(double t0, double t1, int n, int r, int m, Eigen::MatrixXd* states,
             Eigen::MatrixXd* observations);

  ModelFactory factory_;
  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0;
  int size_ = 1;
  bool stopped_ = false;
  long long local_runs_ = 0;
  std::vector<std::unique_ptr<Model>> models_;
};

}  // namespace arteria::assimilation
