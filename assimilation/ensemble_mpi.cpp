#include "assimilation/ensemble_mpi.hpp"

#include "core/error.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <string>
#include <thread>

namespace arteria::assimilation {

namespace {

enum Command : int { kPropagate = 1, kStop = 2, kResetTimes = 3 };
constexpr int kHeaderSize = 6;  // command, t0, t1, n, r, m
constexpr int kMessageTag = 7;
constexpr int kStateTag = 8;

// Counts of whole particles: a contiguous type of one column, so that counts stay small
// integers however long a state is (10⁷ entries × 300 particles would overflow int).
struct ColumnType {
  MPI_Datatype type = MPI_DATATYPE_NULL;
  explicit ColumnType(int length) {
    MPI_Type_contiguous(length, MPI_DOUBLE, &type);
    MPI_Type_commit(&type);
  }
  ~ColumnType() { MPI_Type_free(&type); }
};

// Completes `request` without polling the CPU at full speed, as MPI's blocking calls do
// (OpenMPI's even with mpi_yield_when_idle): a waiting rank would take a core from the
// ranks still working whenever ranks share cores (rank 0's TBB algebra under
// --bind-to none, a multithreaded model, other users). Sleeps 20 µs doubling to 0.5 ms
// between tests: at most ~0.5 ms late per wait, against rounds of 0.1 s and more.
void waitSleeping(MPI_Request& request) {
  auto pause = std::chrono::microseconds(20);
  for (;;) {
    int done = 0;
    MPI_Test(&request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(pause);
    pause = std::min(2 * pause, std::chrono::microseconds(500));
  }
}

// The header of a round (or a command) from rank 0 to every rank, waited for sleeping.
void broadcastHeader(double (&header)[kHeaderSize], MPI_Comm comm) {
  MPI_Request request;
  MPI_Ibcast(header, kHeaderSize, MPI_DOUBLE, 0, comm, &request);
  waitSleeping(request);
}

// Wall and CPU seconds (all threads) and minor page faults since the process started.
MpiEnsemble::PhaseTime clocks() {
  rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) { return double(t.tv_sec) + 1e-6 * double(t.tv_usec); };
  return {std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(),
          seconds(usage.ru_utime) + seconds(usage.ru_stime), usage.ru_minflt};
}

}  // namespace

std::pair<int, int> MpiEnsemble::block(int r, int ranks, int rank) {
  const int base = r / ranks, extra = r % ranks;
  const int first = rank * base + std::min(rank, extra);
  return {first, base + (rank < extra ? 1 : 0)};
}

MpiEnsemble::MpiEnsemble(ModelFactory factory, MPI_Comm comm) : factory_(std::move(factory)) {
  MPI_Comm_dup(comm, &comm_);
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
}

MpiEnsemble::~MpiEnsemble() {
  if (rank_ == 0) shutdown();
  MPI_Comm_free(&comm_);
}

void MpiEnsemble::lap(Phase phase) {
  const PhaseTime now = clocks();
  PhaseTime& t = times_.phase[phase];
  t.wall += now.wall - clock_.wall;
  t.cpu += now.cpu - clock_.cpu;
  t.faults += now.faults - clock_.faults;
  clock_ = now;
}

void MpiEnsemble::shutdown() {
  if (rank_ != 0 || stopped_) return;
  double header[kHeaderSize] = {kStop, 0, 0, 0, 0, 0};
  broadcastHeader(header, comm_);
  stopped_ = true;
}

void MpiEnsemble::resetPhaseTimes() {
  if (rank_ != 0) throw InvalidInput("MPI ensemble", "resetPhaseTimes() is for rank 0");
  if (stopped_) throw InvalidInput("MPI ensemble", "resetPhaseTimes() after shutdown()");
  double header[kHeaderSize] = {kResetTimes, 0, 0, 0, 0, 0};
  broadcastHeader(header, comm_);
  times_ = {};
}

void MpiEnsemble::propagate(double t0, double t1, Eigen::MatrixXd& states,
                            Eigen::MatrixXd* observations) {
  if (rank_ != 0) throw InvalidInput("MPI ensemble", "propagate() is for rank 0; call serve()");
  if (stopped_) throw InvalidInput("MPI ensemble", "propagate() after shutdown()");
  const int m = observations ? static_cast<int>(observations->rows()) : 0;
  if (observations && observations->cols() != states.cols())
    throw InvalidInput("ensemble", "observation matrix has " +
                                       std::to_string(observations->cols()) + " columns for " +
                                       std::to_string(states.cols()) + " particles");
  double header[kHeaderSize] = {kPropagate, t0, t1, double(states.rows()), double(states.cols()),
                                double(m)};
  broadcastHeader(header, comm_);
  round(t0, t1, static_cast<int>(states.rows()), static_cast<int>(states.cols()), m, &states,
        observations);
}

void MpiEnsemble::serve() {
  if (rank_ == 0) throw InvalidInput("MPI ensemble", "serve() is for ranks other than 0");
  for (;;) {
    double header[kHeaderSize];
    broadcastHeader(header, comm_);
    switch (static_cast<int>(header[0])) {
      case kStop:
        return;
      case kResetTimes:
        times_ = {};
        break;
      default:
        round(header[1], header[2], static_cast<int>(header[3]), static_cast<int>(header[4]),
              static_cast<int>(header[5]), nullptr, nullptr);
    }
  }
}

void MpiEnsemble::round(double t0, double t1, int n, int r, int m, Eigen::MatrixXd* states,
                        Eigen::MatrixXd* observations) {
  // kBetween is the gap since the previous round, so the first round after construction
  // or a reset has none (rounds − 1 gaps in all).
  if (times_.rounds++ > 0) lap(kBetween);
  else clock_ = clocks();

  std::vector<int> counts(size_), firsts(size_);
  for (int k = 0; k < size_; ++k) std::tie(firsts[k], counts[k]) = block(r, size_, k);
  const int mine = counts[rank_];
  const bool root = rank_ == 0;

  ColumnType state_type(n);
  double* x = nullptr;
  double* z = nullptr;
  // Rank 0 posts the workers' blocks and goes on with its own particles (the larger block
  // when r does not divide evenly) while the workers receive: the transfer leaves rank 0's
  // critical path (a shared-memory transport has the receiver copy; with rank 0 waiting,
  // 40 MB cost it ~9 ms per round). The sends are completed after rank 0's particles.
  std::vector<MPI_Request> sends;
  if (root) {
    x = states->data();  // rank 0's block is the first columns, used in place
    z = m > 0 ? observations->data() : nullptr;
    for (int k = 1; k < size_; ++k) {
      if (counts[k] == 0) continue;
      sends.emplace_back();
      MPI_Isend(x + static_cast<std::size_t>(firsts[k]) * n, counts[k], state_type.type, k,
                kStateTag, comm_, &sends.back());
    }
  } else {
    local_x_.resize(n, mine);  // no reallocation while the shape stays
    local_z_.resize(m, mine);
    x = local_x_.data();
    z = local_z_.data();
    if (mine > 0) {
      MPI_Request request;
      MPI_Irecv(x, mine, state_type.type, 0, kStateTag, comm_, &request);
      waitSleeping(request);
    }
  }
  lap(kScatter);

  int status = 0;
  std::string message;
  try {
    ensureInstances(factory_, models_, static_cast<std::size_t>(mine), static_cast<std::size_t>(n));
    for (int i = 0; i < mine; ++i)
      propagateParticle(*models_[i], t0, t1,
                        {x + static_cast<std::size_t>(i) * n, static_cast<std::size_t>(n)},
                        m > 0 ? std::span<double>(z + static_cast<std::size_t>(i) * m,
                                                  static_cast<std::size_t>(m))
                              : std::span<double>{});
    local_runs_ += mine;
  } catch (const std::exception& e) {
    status = 1;
    message = e.what();
  }
  for (MPI_Request& request : sends) waitSleeping(request);  // long done: a worker is busy
  lap(kParticles);

  std::vector<int> statuses(size_);
  MPI_Request request;
  MPI_Iallgather(&status, 1, MPI_INT, statuses.data(), 1, MPI_INT, comm_, &request);
  waitSleeping(request);  // the ranks done first wait here for the slowest
  lap(kStatus);
  bool failed = false;
  for (int s : statuses) failed = failed || s != 0;
  if (failed) {
    if (!root) {
      if (status != 0)
        MPI_Send(message.data(), static_cast<int>(message.size()), MPI_CHAR, 0, kMessageTag,
                 comm_);
      return;
    }
    std::string report;
    for (int k = 0; k < size_; ++k) {
      if (statuses[k] == 0) continue;
      std::string text = message;
      if (k != 0) {
        MPI_Status st;
        MPI_Probe(k, kMessageTag, comm_, &st);
        int length = 0;
        MPI_Get_count(&st, MPI_CHAR, &length);
        text.assign(static_cast<std::size_t>(length), '\0');
        MPI_Recv(text.data(), length, MPI_CHAR, k, kMessageTag, comm_, MPI_STATUS_IGNORE);
      }
      report += (report.empty() ? "" : "; ") + ("rank " + std::to_string(k) + ": " + text);
    }
    throw Error("MPI ensemble: particle propagation failed: " + report);
  }

  // Every rank is here now, so the blocking transfers no longer wait for anyone.
  if (root)
    MPI_Gatherv(MPI_IN_PLACE, mine, state_type.type, x, counts.data(), firsts.data(),
                state_type.type, 0, comm_);
  else
    MPI_Gatherv(x, mine, state_type.type, nullptr, nullptr, nullptr, state_type.type, 0, comm_);
  if (m > 0) {
    ColumnType observation_type(m);
    if (root)
      MPI_Gatherv(MPI_IN_PLACE, mine, observation_type.type, z, counts.data(), firsts.data(),
                  observation_type.type, 0, comm_);
    else
      MPI_Gatherv(z, mine, observation_type.type, nullptr, nullptr, nullptr,
                  observation_type.type, 0, comm_);
  }
  lap(kGather);
}

}  // namespace arteria::assimilation
