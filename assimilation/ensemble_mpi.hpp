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
//
// Waiting ranks sleep instead of polling (a worker while rank 0 does the filter algebra,
// any rank whose particles are done while another's are not), so that they leave their
// cores to the ranks that work.
#pragma once

#include "assimilation/ensemble.hpp"

#include <mpi.h>

#include <array>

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

  // Where this rank's time went, summed over the propagate rounds since construction or
  // resetPhaseTimes(): wall and CPU seconds (every thread of the process) and minor page
  // faults per phase. kBetween is the gap from the end of one round to the start of the
  // next (rounds − 1 gaps): on rank 0 the filter's algebra, on a worker waiting for rank 0.
  // kStatus is the exchange of the ranks' success, i.e. waiting for the slowest rank.
  enum Phase { kBetween, kScatter, kParticles, kStatus, kGather, kPhaseCount };
  static constexpr std::array<const char*, kPhaseCount> kPhaseNames = {
      "between", "scatter", "particles", "status", "gather"};
  struct PhaseTime {
    double wall = 0, cpu = 0;
    long faults = 0;
  };
  struct PhaseTimes {
    long long rounds = 0;
    std::array<PhaseTime, kPhaseCount> phase;
  };
  const PhaseTimes& phaseTimes() const { return times_; }
  // Rank 0: every rank restarts its phase times at the next round (e.g. after a warm-up).
  void resetPhaseTimes();

 private:
  // One propagate round seen from this rank; the header has been broadcast.
  void round(double t0, double t1, int n, int r, int m, Eigen::MatrixXd* states,
             Eigen::MatrixXd* observations);
  // Adds the time since the previous call to `phase` (of the current round).
  void lap(Phase phase);

  ModelFactory factory_;
  MPI_Comm comm_ = MPI_COMM_NULL;
  int rank_ = 0;
  int size_ = 1;
  bool stopped_ = false;
  long long local_runs_ = 0;
  std::vector<std::unique_ptr<Model>> models_;
  // A worker's particles and observations, kept from round to round: a fresh 10⁷-entry
  // buffer per round costs a page fault per 4 KiB page in the receive (first touch).
  Eigen::MatrixXd local_x_, local_z_;
  PhaseTimes times_;
  PhaseTime clock_;  // the clocks at the previous lap (totals since the process started)
};

}  // namespace arteria::assimilation
