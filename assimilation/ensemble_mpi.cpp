#include "assimilation/ensemble_mpi.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <chrono>
#include <string>
#include <thread>

namespace arteria::assimilation {

namespace {

enum Command : int { kPropagate = 1, kStop = 2 };
enum Tag : int { kMessageTag = 7, kInputTag = 8, kStateTag = 9, kObservationTag = 10 };

// Lets pending transfers move (OpenMPI progresses large messages only inside MPI calls);
// true when all are complete. MPI_REQUEST_NULL entries count as complete.
bool testAll(std::vector<MPI_Request>& requests) {
  int done = 1;
  if (!requests.empty())
    MPI_Testall(static_cast<int>(requests.size()), requests.data(), &done, MPI_STATUSES_IGNORE);
  return done != 0;
}

// Waits for every request, testing every 50 µs instead of spinning: a waiting worker (e.g.
// during rank 0's filter algebra, or for rank 0's extra particle) leaves its core to
// rank 0's threads, which matters when ranks and cores are as many.
void waitAll(std::vector<MPI_Request>& requests) {
  while (!testAll(requests)) std::this_thread::sleep_for(std::chrono::microseconds(50));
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

void MpiEnsemble::broadcastHeader(double (&header)[6]) {
  std::vector<MPI_Request> request(1);
  MPI_Ibcast(header, 6, MPI_DOUBLE, 0, comm_, request.data());
  waitAll(request);
}

void MpiEnsemble::shutdown() {
  if (rank_ != 0 || stopped_) return;
  double header[6] = {kStop, 0, 0, 0, 0, 0};
  broadcastHeader(header);
  stopped_ = true;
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
  double header[6] = {kPropagate, t0, t1, double(states.rows()), double(states.cols()),
                      double(m)};
  broadcastHeader(header);
  round(t0, t1, static_cast<int>(states.rows()), static_cast<int>(states.cols()), m, &states,
        observations);
}

void MpiEnsemble::serve() {
  if (rank_ == 0) throw InvalidInput("MPI ensemble", "serve() is for ranks other than 0");
  for (;;) {
    double header[6];
    broadcastHeader(header);
    if (static_cast<int>(header[0]) == kStop) return;
    round(header[1], header[2], static_cast<int>(header[3]), static_cast<int>(header[4]),
          static_cast<int>(header[5]), nullptr, nullptr);
  }
}

// Particles travel one message each, so that transfers overlap the model runs: a worker
// starts on its first particle as soon as that one has arrived and sends each result as
// soon as it is done; rank 0 lets the transfers progress between its own particles. Every
// message is exchanged even after a model failure (with whatever the buffer holds), so
// that the round always ends and the statuses can be compared.
void MpiEnsemble::round(double t0, double t1, int n, int r, int m, Eigen::MatrixXd* states,
                        Eigen::MatrixXd* observations) {
  std::vector<int> counts(size_), firsts(size_);
  for (int k = 0; k < size_; ++k) std::tie(firsts[k], counts[k]) = block(r, size_, k);
  const int mine = counts[rank_];
  const bool root = rank_ == 0;
  const auto N = static_cast<std::size_t>(n), M = static_cast<std::size_t>(m);

  Eigen::MatrixXd local_x, local_z;
  double* x = nullptr;
  double* z = nullptr;
  if (root) {
    x = states->data();  // rank 0's block is the first columns, used in place
    z = m > 0 ? observations->data() : nullptr;
  } else {
    local_x.resize(n, mine);
    local_z.resize(m, mine);
    x = local_x.data();
    z = local_z.data();
  }

  std::vector<MPI_Request> inputs, results;
  bool results_posted = false;
  auto postResults = [&] {  // rank 0, once the inputs have left: receive into the same columns
    for (int k = 1; k < size_; ++k)
      for (int i = firsts[k]; i < firsts[k] + counts[k]; ++i) {
        results.emplace_back();
        MPI_Irecv(x + i * N, n, MPI_DOUBLE, k, kStateTag, comm_, &results.back());
        if (m > 0) {
          results.emplace_back();
          MPI_Irecv(z + i * M, m, MPI_DOUBLE, k, kObservationTag, comm_, &results.back());
        }
      }
    results_posted = true;
  };
  auto progress = [&] {
    if (!root) return;
    if (!results_posted && testAll(inputs)) postResults();
    if (results_posted) testAll(results);
  };
  if (root) {
    inputs.resize(static_cast<std::size_t>(r - mine));
    for (int i = mine; i < r; ++i) {
      const int owner = static_cast<int>(std::upper_bound(firsts.begin(), firsts.end(), i) -
                                         firsts.begin()) - 1;
      MPI_Isend(x + i * N, n, MPI_DOUBLE, owner, kInputTag, comm_, &inputs[i - mine]);
    }
  } else {
    inputs.resize(static_cast<std::size_t>(mine));
    for (int i = 0; i < mine; ++i)
      MPI_Irecv(x + i * N, n, MPI_DOUBLE, 0, kInputTag, comm_, &inputs[i]);
  }
  results.reserve(2 * static_cast<std::size_t>(root ? r - mine : mine));

  int status = 0;
  std::string message;
  try {
    ensureInstances(factory_, models_, static_cast<std::size_t>(mine), N);
  } catch (const std::exception& e) {
    status = 1;
    message = e.what();
  }
  for (int i = 0; i < mine; ++i) {
    if (!root) {
      std::vector<MPI_Request> input{inputs[i]};
      waitAll(input);
      inputs[i] = input[0];
    }
    if (status == 0) {
      try {
        propagateParticle(*models_[i], t0, t1, {x + i * N, N},
                          m > 0 ? std::span<double>(z + i * M, M) : std::span<double>{});
        ++local_runs_;
      } catch (const std::exception& e) {
        status = 1;
        message = e.what();
      }
    }
    if (!root) {
      results.emplace_back();
      MPI_Isend(x + i * N, n, MPI_DOUBLE, 0, kStateTag, comm_, &results.back());
      if (m > 0) {
        results.emplace_back();
        MPI_Isend(z + i * M, m, MPI_DOUBLE, 0, kObservationTag, comm_, &results.back());
      }
    }
    progress();
  }
  waitAll(inputs);
  if (root && !results_posted) postResults();
  waitAll(results);

  std::vector<int> statuses(size_);
  MPI_Allgather(&status, 1, MPI_INT, statuses.data(), 1, MPI_INT, comm_);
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

}

}  // namespace arteria::assimilation
