// Benchmark driver for the ROUKF (bench/assimilation.sh runs it and prints the ratios).
//
//   assimilation_bench --mode overhead [--model stencil|elements] [--n 1000000] [--p 10]
//                      [--sweeps 200] [--steps 4]
//       the filter's own cost per step (the one pass that forms x⁻, L, x⁺ and the next
//       particles, and the analysis) against one model step, one thread, CPU time;
//   assimilation_bench --mode engine --engine serial|threads|mpi [--workers 2] ...
//       wall time per filter step with one ensemble engine (run under mpirun for mpi, which
//       adds a line per rank: where its time went in each phase of a round);
//   assimilation_bench --mode ceiling [--workers 2] ...
//       the same particle propagations by 1 and by `workers` model instances at once, as
//       threads and as processes, with no filter: what the machine allows an engine;
//   assimilation_bench --mode transfer --p 10 (under mpirun -np 2)
//       the MPI traffic of one filter step: rank 1's particles to it and back.
//
// Two synthetic models on a cube of n values, diffusivity per slab region from θ, driven
// through the bottom face, observed on the plane next to it (m = side² values,
// W⁻¹ = Id / 0.01); one model step is `sweeps` passes:
//   stencil   explicit 7-point diffusion sweeps: memory-bound, a stand-in for the Krylov
//             iterations of a solver step (a 3D FSI step does hundreds);
//   elements  matrix-free passes over trilinear hexahedra with the element geometry
//             recomputed (one-point quadrature): compute-bound, closer to assembly.
// The cost per sweep is printed so that the overhead can be translated to other models.
#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#ifdef ARTERIA_HAVE_MPI
#include "assimilation/ensemble_mpi.hpp"
#endif

#include <tbb/global_control.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <barrier>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

using namespace arteria::assimilation;

namespace {

struct Settings {
  std::string mode = "overhead", engine = "serial", model = "stencil";
  long n = 1000000;
  int p = 10, sweeps = 200, steps = 4, workers = 2;
};

// What the two stand-in models share: a cube of side³ values plus θ, driven on its bottom
// face at sin(6 t), observed on the plane next to it (m = side² values, W⁻¹ = Id / 0.01),
// `sweeps` passes per model step of Δt = 1 ms, region k of the p slabs along z gets θ_k.
class CubeModel : public Model {
 public:
  CubeModel(int side, int p, int sweeps)
      : side_(side), p_(p), sweeps_(sweeps), u_(cells() + p, 0.0),
        weight_(DiagonalWeight::fromVariance(std::size_t(side) * side, 0.01)) {}
  std::size_t cells() const { return std::size_t(side_) * side_ * side_; }
  std::size_t stateSize() const override { return cells() + p_; }
  std::size_t parameterCount() const override { return p_; }
  double time() const override { return step_ * kDt; }
  void getState(std::span<double> x) const override { std::copy(u_.begin(), u_.end(), x.begin()); }
  void setState(std::span<const double> x, double t) override {
    std::copy(x.begin(), x.end(), u_.begin());
    step_ = std::lround(t / kDt);
  }
  void advanceTo(double t) override {
    for (const long target = std::lround(t / kDt); step_ < target; ++step_)
      for (int sweep = 0; sweep < sweeps_; ++sweep) this->sweep(std::sin(6.0 * (step_ + 1) * kDt));
  }
  std::size_t observationSize(double) const override { return std::size_t(side_) * side_; }
  void observe(std::span<double> z) const override {
    std::copy_n(u_.begin() + std::size_t(kObservedPlane) * side_ * side_, z.size(), z.begin());
  }
  bool hasData(double) const override { return true; }
  void data(double, std::span<double> y) const override { std::fill(y.begin(), y.end(), 0.05); }
  std::shared_ptr<const ObservationWeight> weight(double) const override { return weight_; }

 protected:
  static constexpr double kDt = 1e-3;
  static constexpr int kObservedPlane = 1;  // next to the driven face, so θ is observable
  virtual void sweep(double drive) = 0;
  // The region of plane z (of `planes`) and its coefficient in (0, scale).
  double coefficient(long z, long planes, double scale) const {
    return scale / (1.0 + std::exp2(-u_[cells() + std::size_t(z * p_ / planes)]));
  }
  int side_, p_, sweeps_;
  std::vector<double> u_;

 private:
  long step_ = 0;
  std::shared_ptr<const ObservationWeight> weight_;
};

// Memory-bound: one sweep is an explicit 7-point diffusion stencil over the cells (a stand-in
// for one Krylov iteration of a solver step: 8 flops per 8-byte value read).
class DiffusionCube final : public CubeModel {
 public:
  DiffusionCube(int side, int p, int sweeps) : CubeModel(side, p, sweeps), scratch_(cells()) {}

 private:
  void sweep(double drive) override {
    const long s = side_, plane = s * s;
    double* u = u_.data();
    for (long z = 0; z < s; ++z) {
      const double kappa = coefficient(z, s, 0.15);
      for (long y = 0; y < s; ++y)
        for (long x = 0; x < s; ++x) {
          const long i = z * plane + y * s + x;
          const double c = u[i];
          const double sum = (x > 0 ? u[i - 1] : 0.0) + (x + 1 < s ? u[i + 1] : 0.0) +
                             (y > 0 ? u[i - s] : 0.0) + (y + 1 < s ? u[i + s] : 0.0) +
                             (z > 0 ? u[i - plane] : drive) + (z + 1 < s ? u[i + plane] : 0.0);
          scratch_[i] = c + kappa * (sum - 6.0 * c);
        }
    }
    std::copy(scratch_.begin(), scratch_.end(), u_.begin());
  }
  std::vector<double> scratch_;
};

// Compute-bound: one sweep is a matrix-free pass over the (side − 1)³ trilinear hexahedra of
// a slightly distorted node grid, each element's Jacobian, inverse and shape gradients
// recomputed as an assembly does (one-point quadrature), r = K(θ) u scattered to the nodes,
// then a damped Richardson update u ← u − τ r with u = drive on the bottom face. About
// 500 flops per element against ~50 bytes of grid and state: a stand-in for a solver step
// that assembles and iterates, as a 3D FSI step does, not for a stencil.
class ElementCube final : public CubeModel {
 public:
  ElementCube(int side, int p, int sweeps, std::shared_ptr<const std::vector<double>> nodes)
      : CubeModel(side, p, sweeps), nodes_(std::move(nodes)), r_(cells()) {}

  // Node coordinates (x, y, z per node) of the unit cube, moved by up to 0.1 h.
  static std::shared_ptr<const std::vector<double>> grid(int side) {
    auto xyz = std::make_shared<std::vector<double>>(3 * std::size_t(side) * side * side);
    const double h = 1.0 / (side - 1);
    std::size_t i = 0;
    for (int z = 0; z < side; ++z)
      for (int y = 0; y < side; ++y)
        for (int x = 0; x < side; ++x) {
          const double wobble = 0.1 * h * std::sin(0.37 * x + 0.51 * y + 0.23 * z);
          (*xyz)[i++] = x * h + wobble;
          (*xyz)[i++] = y * h - wobble;
          (*xyz)[i++] = z * h + 0.5 * wobble;
        }
    return xyz;
  }

 private:
  void sweep(double drive) override {
    const long s = side_, plane = s * s;
    const double* xyz = nodes_->data();
    double* u = u_.data();
    std::fill(r_.begin(), r_.end(), 0.0);
    // dN_a/dξ at the element centre: ±1/8 per reference direction.
    static constexpr int kCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                                          {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
    for (long ez = 0; ez + 1 < s; ++ez) {
      const double kappa = coefficient(ez, s - 1, 1.0);
      for (long ey = 0; ey + 1 < s; ++ey)
        for (long ex = 0; ex + 1 < s; ++ex) {
          long node[8];
          double dN[8][3], J[3][3] = {}, ue[8];
          for (int a = 0; a < 8; ++a) {
            node[a] = (ez + kCorner[a][2]) * plane + (ey + kCorner[a][1]) * s + ex + kCorner[a][0];
            ue[a] = u[node[a]];
            for (int c = 0; c < 3; ++c) dN[a][c] = kCorner[a][c] ? 0.125 : -0.125;
            for (int d = 0; d < 3; ++d)
              for (int c = 0; c < 3; ++c) J[d][c] += xyz[3 * node[a] + d] * dN[a][c];
          }
          const double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
                             J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
                             J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
          const double inv[3][3] = {
              {(J[1][1] * J[2][2] - J[1][2] * J[2][1]) / det,
               (J[0][2] * J[2][1] - J[0][1] * J[2][2]) / det,
               (J[0][1] * J[1][2] - J[0][2] * J[1][1]) / det},
              {(J[1][2] * J[2][0] - J[1][0] * J[2][2]) / det,
               (J[0][0] * J[2][2] - J[0][2] * J[2][0]) / det,
               (J[0][2] * J[1][0] - J[0][0] * J[1][2]) / det},
              {(J[1][0] * J[2][1] - J[1][1] * J[2][0]) / det,
               (J[0][1] * J[2][0] - J[0][0] * J[2][1]) / det,
               (J[0][0] * J[1][1] - J[0][1] * J[1][0]) / det}};
          double G[8][3], gu[3] = {0, 0, 0};
          for (int a = 0; a < 8; ++a)
            for (int d = 0; d < 3; ++d) {
              G[a][d] = inv[0][d] * dN[a][0] + inv[1][d] * dN[a][1] + inv[2][d] * dN[a][2];
              gu[d] += ue[a] * G[a][d];
            }
          const double w = 8.0 * kappa * det;
          for (int a = 0; a < 8; ++a)
            r_[node[a]] += w * (G[a][0] * gu[0] + G[a][1] * gu[1] + G[a][2] * gu[2]);
        }
    }
    // The assembled diagonal is about 1.5 κ h; τ keeps the update well inside stability.
    const double tau = 0.1 * (s - 1) / 1.5;
    for (long i = 0; i < plane; ++i) u[i] = drive;
    for (long i = plane; i < plane * s; ++i) u[i] -= tau * r_[i];
  }
  std::shared_ptr<const std::vector<double>> nodes_;
  std::vector<double> r_;
};

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// CPU seconds of the whole process (all threads): robust to other users of the machine.
double cpuNow() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

// Leaves the particles where they are and observes the top face: what remains of a filter
// step is the filter's own algebra (and this copy of m values per particle).
class FrozenEnsemble final : public Ensemble {
 public:
  explicit FrozenEnsemble(std::size_t m) : m_(m) {}
  void propagate(double, double, Eigen::MatrixXd& states, Eigen::MatrixXd* z) override {
    if (z) *z = states.middleRows(states.rows() - Eigen::Index(m_) - 10, Eigen::Index(m_));
  }
  std::string engine() const override { return "frozen"; }
  int workers() const override { return 1; }

 private:
  std::size_t m_;
};

ModelFactory factory(const Settings& s) {
  const int side = static_cast<int>(std::lround(std::cbrt(double(s.n))));
  if (s.model == "elements") {
    auto nodes = ElementCube::grid(side);  // immutable, shared by the instances
    return [side, s, nodes] { return std::make_unique<ElementCube>(side, s.p, s.sweeps, nodes); };
  }
  if (s.model != "stencil") throw std::runtime_error("--model is stencil or elements");
  return [side, s] { return std::make_unique<DiffusionCube>(side, s.p, s.sweeps); };
}

// Runs `steps` filter steps and prints, per timed step, the wall and CPU time (this process,
// all threads) and the wall time of the filter's algebra; `warmed_up` is called after the
// first, untimed step.
void runFilter(const Settings& s, Ensemble& ensemble, const std::function<void()>& warmed_up = {}) {
  const ModelFactory f = factory(s);
  RoukfFilter filter(f, ensemble);
  filter.step(1e-3);  // warm-up: instances are created, pages touched
  if (warmed_up) warmed_up();
  const double t0 = now(), c0 = cpuNow(), filter0 = filter.summary().filter_seconds;
  for (int k = 2; k <= s.steps + 1; ++k) filter.step(k * 1e-3);
  const double per_step = (now() - t0) / s.steps, cpu_per_step = (cpuNow() - c0) / s.steps;
  std::printf("model=%s engine=%s workers=%d particles=%d n=%zu p=%d sweeps=%d step_seconds=%.4f "
              "step_cpu=%.4f filter_seconds_per_step=%.4f theta0=%.17g\n",
              s.model.c_str(), ensemble.engine().c_str(), ensemble.workers(), filter.sigmaPoints().count(),
              static_cast<std::size_t>(filter.state().size()), s.p, s.sweeps, per_step, cpu_per_step,
              (filter.summary().filter_seconds - filter0) / s.steps, filter.theta()[0]);
}

#ifdef ARTERIA_HAVE_MPI
// Each rank's wall and CPU seconds and page faults per phase of a propagate round, per round
// of the timed steps, one line per rank in rank order. On rank 0 "between" is the filter's
// algebra, on a worker waiting for rank 0; "status" is waiting for the slowest rank.
void printPhases(const MpiEnsemble& ensemble) {
  const MpiEnsemble::PhaseTimes& times = ensemble.phaseTimes();
  std::string line = "rank=" + std::to_string(ensemble.rank());
  for (int k = 0; k < MpiEnsemble::kPhaseCount; ++k) {
    const MpiEnsemble::PhaseTime& t = times.phase[k];
    const double laps = double(std::max(1LL, k == MpiEnsemble::kBetween ? times.rounds - 1 : times.rounds));
    char text[160];
    std::snprintf(text, sizeof text, " %s_wall=%.4f %s_cpu=%.4f %s_faults=%.0f",
                  MpiEnsemble::kPhaseNames[k], t.wall / laps, MpiEnsemble::kPhaseNames[k], t.cpu / laps,
                  MpiEnsemble::kPhaseNames[k], double(t.faults) / laps);
    line += text;
  }
  for (int rank = 0; rank < ensemble.workers(); ++rank) {
    if (rank == ensemble.rank()) std::printf("%s\n", line.c_str());
    std::fflush(stdout);
    MPI_Barrier(MPI_COMM_WORLD);
  }
}
#endif

void overhead(const Settings& s) {
  // One thread for both sides: CPU time then measures work, not TBB workers spinning, and
  // the ratio compares like with like (the model step is single-threaded too).
  tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
  const ModelFactory f = factory(s);
  auto model = f();
  model->advanceTo(1e-3);  // warm-up
  double t0 = now(), c0 = cpuNow();
  for (int k = 2; k <= s.steps + 1; ++k) model->advanceTo(k * 1e-3);
  const double model_wall = (now() - t0) / s.steps, model_cpu = (cpuNow() - c0) / s.steps;

  FrozenEnsemble frozen(model->observationSize(0));
  RoukfFilter filter(f, frozen);
  filter.step(1e-3);  // warm-up: scratch allocated and touched
  t0 = now();
  c0 = cpuNow();
  for (int k = 2; k <= s.steps + 1; ++k) filter.step(k * 1e-3);
  const double filter_wall = (now() - t0) / s.steps, filter_cpu = (cpuNow() - c0) / s.steps;
  std::printf("model=%s n=%zu p=%d particles=%d m=%zu sweeps=%d model_step_wall=%.4f model_step_cpu=%.4f "
              "sweep_cpu=%.5f filter_step_wall=%.4f filter_step_cpu=%.4f "
              "filter_cpu_in_sweeps=%.1f overhead_cpu=%.4f overhead_wall=%.4f\n",
              s.model.c_str(), model->stateSize(), s.p, filter.sigmaPoints().count(),
              model->observationSize(0),
              s.sweeps, model_wall, model_cpu, model_cpu / s.sweeps, filter_wall, filter_cpu,
              filter_cpu / (model_cpu / s.sweeps), filter_cpu / model_cpu,
              filter_wall / model_wall);
}

// The ceiling of `workers` workers on this machine: the particle propagation every engine
// runs (setState, advanceTo, getState, observe) by one model instance alone, then by
// `workers` instances at once, as threads and as processes, with no filter and no
// communication. ceiling = workers · t_alone / t_together is the speed-up a perfect engine
// could reach here (a memory-bound model shares one memory bus).
void ceiling(const Settings& s) {
  const ModelFactory f = factory(s);
  // Seconds per propagation; `ready` is called after a warm-up and returns at the start.
  auto work = [&](const std::function<void()>& ready) {
    auto model = f();
    std::vector<double> x(model->stateSize()), z(model->observationSize(0));
    model->getState(x);
    propagateParticle(*model, 0, 1e-3, x, z);  // pages touched
    ready();
    const double t0 = now();
    for (int k = 0; k < s.steps; ++k) propagateParticle(*model, 0, 1e-3, x, z);
    return (now() - t0) / s.steps;
  };
  const double alone = work([] {});

  std::barrier start(s.workers);
  std::vector<double> seconds(static_cast<std::size_t>(s.workers));
  {
    std::vector<std::thread> threads;
    for (int w = 0; w < s.workers; ++w)
      threads.emplace_back([&, w] { seconds[w] = work([&] { start.arrive_and_wait(); }); });
    for (auto& t : threads) t.join();
  }
  const double threads = *std::max_element(seconds.begin(), seconds.end());

  int ready[2], go[2], result[2];
  if (pipe(ready) || pipe(go) || pipe(result)) throw std::runtime_error("pipe failed");
  std::vector<pid_t> children;
  for (int w = 0; w < s.workers; ++w) {
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      const double t = work([&] {
        char c = 1;
        if (write(ready[1], &c, 1) != 1 || read(go[0], &c, 1) != 1) _exit(1);
      });
      _exit(write(result[1], &t, sizeof t) == sizeof t ? 0 : 1);
    }
    children.push_back(pid);
  }
  char c = 0;
  for (int w = 0; w < s.workers; ++w)
    if (read(ready[0], &c, 1) != 1) throw std::runtime_error("worker process failed");
  for (int w = 0; w < s.workers; ++w)
    if (write(go[1], &c, 1) != 1) throw std::runtime_error("worker process failed");
  double processes = 0;
  for (int w = 0; w < s.workers; ++w) {
    double t = 0;
    if (read(result[0], &t, sizeof t) != sizeof t) throw std::runtime_error("worker process failed");
    processes = std::max(processes, t);
  }
  for (pid_t pid : children) waitpid(pid, nullptr, 0);
  std::printf("model=%s n=%zu sweeps=%d workers=%d alone_seconds=%.4f threads_seconds=%.4f "
              "processes_seconds=%.4f ceiling_threads=%.3f ceiling_processes=%.3f\n",
              s.model.c_str(), f()->stateSize(), s.sweeps, s.workers, alone, threads, processes,
              s.workers * alone / threads, s.workers * alone / processes);
}

#ifdef ARTERIA_HAVE_MPI
// What the MPI engine moves per filter step for rank 1: its block of particles (n doubles
// each) to rank 1 and back, as plain MPI_Send/MPI_Recv between 2 ranks.
void transfer(const Settings& s) {
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  if (size != 2) throw std::runtime_error("--mode transfer needs 2 ranks");
  const int r = sigmaPointCount(SigmaPointType::Simplex, s.p);
  const int count = MpiEnsemble::block(r, 2, 1).second;
  const std::size_t n = factory(s)()->stateSize();
  std::vector<double> block(n * count, 1.0);
  auto round = [&] {
    for (int i = 0; i < count; ++i) {
      double* x = block.data() + n * i;
      if (rank == 0) MPI_Send(x, int(n), MPI_DOUBLE, 1, 0, MPI_COMM_WORLD);
      else MPI_Recv(x, int(n), MPI_DOUBLE, 0, 0, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    }
    for (int i = 0; i < count; ++i) {
      double* x = block.data() + n * i;
      if (rank == 1) MPI_Send(x, int(n), MPI_DOUBLE, 0, 1, MPI_COMM_WORLD);
      else MPI_Recv(x, int(n), MPI_DOUBLE, 1, 1, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    }
  };
  round();  // warm-up
  MPI_Barrier(MPI_COMM_WORLD);
  const double t0 = now();
  for (int k = 0; k < s.steps; ++k) round();
  if (rank == 0)
    std::printf("n=%zu p=%d particles_to_rank1=%d bytes_each_way=%zu round_trip_seconds=%.4f\n", n,
                s.p, count, n * count * sizeof(double), (now() - t0) / s.steps);
}
#endif

}  // namespace

int main(int argc, char** argv) {
  Settings s;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string key = argv[i], value = argv[i + 1];
    if (key == "--mode") s.mode = value;
    else if (key == "--engine") s.engine = value;
    else if (key == "--model") s.model = value;
    else if (key == "--n") s.n = std::stol(value);
    else if (key == "--p") s.p = std::stoi(value);
    else if (key == "--sweeps") s.sweeps = std::stoi(value);
    else if (key == "--steps") s.steps = std::stoi(value);
    else if (key == "--workers") s.workers = std::stoi(value);
    else {
      std::fprintf(stderr, "unknown option %s\n", key.c_str());
      return 2;
    }
  }
  try {
    if (s.mode == "overhead") {
      overhead(s);
    } else if (s.mode == "ceiling") {
      ceiling(s);
    } else if (s.engine == "mpi" || s.mode == "transfer") {
#ifdef ARTERIA_HAVE_MPI
      MPI_Init(&argc, &argv);
      if (s.mode == "transfer") {
        transfer(s);
      } else {
        MpiEnsemble ensemble(factory(s), MPI_COMM_WORLD);
        if (ensemble.isRoot()) {
          runFilter(s, ensemble, [&] { ensemble.resetPhaseTimes(); });
          ensemble.shutdown();
        } else {
          ensemble.serve();
        }
        printPhases(ensemble);
      }
      MPI_Finalize();
#else
      std::fprintf(stderr, "built without MPI\n");
      return 2;
#endif
    } else {
      auto ensemble = makeEnsemble(s.engine, factory(s), s.workers);
      runFilter(s, *ensemble);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
