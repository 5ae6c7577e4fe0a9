// Benchmark driver for the ROUKF (bench/assimilation.sh runs it and prints the ratios).
//
//   assimilation_bench --mode overhead [--n 1000000] [--p 10] [--sweeps 200] [--steps 4]
//       the filter's own cost per step (sampling, mean, L, correction) against one model
//       step of a synthetic model with n state entries;
//   assimilation_bench --mode engine --engine serial|threads|mpi [--workers 2] ...
//       wall time per filter step with one ensemble engine (run under mpirun for mpi).
//
// The synthetic model is an explicit 3D diffusion on a cube of n cells whose diffusivity
// per slab region is 0.15 / (1 + 2^−θ_k), driven through its bottom face; one model step
// is `sweeps` 7-point stencil sweeps (a stand-in for the Krylov iterations of a real
// solver step: the 3D FSI step does hundreds), observed on the plane next to the driven face (m = side² values,
// W⁻¹ = Id / 0.01). Its cost per sweep is printed so that the overhead can be translated
// to any other model.
#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#ifdef ARTERIA_HAVE_MPI
#include "assimilation/ensemble_mpi.hpp"
#endif

#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>

using namespace arteria::assimilation;

namespace {

struct Settings {
  std::string mode = "overhead", engine = "serial";
  long n = 1000000;
  int p = 10, sweeps = 200, steps = 4, workers = 2;
};

class DiffusionCube final : public Model {
 public:
  DiffusionCube(int side, int p, int sweeps)
      : side_(side), p_(p), sweeps_(sweeps), u_(cells() + p), scratch_(cells()),
        weight_(DiagonalWeight::fromVariance(std::size_t(side) * side, 0.01)) {
    std::fill(u_.begin(), u_.end(), 0.0);
  }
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
    for (const long target = std::lround(t / kDt); step_ < target; ++step_) step();
  }
  std::size_t observationSize(double) const override { return std::size_t(side_) * side_; }
  void observe(std::span<double> z) const override {
    std::copy_n(u_.begin() + std::size_t(kObservedPlane) * side_ * side_, z.size(), z.begin());
  }
  bool hasData(double) const override { return true; }
  void data(double, std::span<double> y) const override { std::fill(y.begin(), y.end(), 0.05); }
  std::shared_ptr<const ObservationWeight> weight(double) const override { return weight_; }

 private:
  static constexpr double kDt = 1e-3;
  static constexpr int kObservedPlane = 1;  // next to the driven face, so θ is observable
  void step() {
    const long s = side_, plane = s * s;
    double* u = u_.data();
    const double* theta = u_.data() + cells();
    const double drive = std::sin(6.0 * (step_ + 1) * kDt);
    for (int sweep = 0; sweep < sweeps_; ++sweep) {
      for (long z = 0; z < s; ++z) {
        const double kappa = 0.15 / (1.0 + std::exp2(-theta[z * p_ / s]));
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
  }
  int side_, p_, sweeps_;
  std::vector<double> u_, scratch_;
  long step_ = 0;
  std::shared_ptr<const ObservationWeight> weight_;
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
  return [side, s] { return std::make_unique<DiffusionCube>(side, s.p, s.sweeps); };
}

// Runs `steps` filter steps and prints the wall time per step.
void runFilter(const Settings& s, Ensemble& ensemble) {
  const ModelFactory f = factory(s);
  RoukfFilter filter(f, ensemble);
  filter.step(1e-3);  // warm-up: instances are created, pages touched
  const double t0 = now();
  for (int k = 2; k <= s.steps + 1; ++k) filter.step(k * 1e-3);
  const double per_step = (now() - t0) / s.steps;
  std::printf("engine=%s workers=%d particles=%d n=%zu p=%d sweeps=%d step_seconds=%.4f "
              "filter_seconds_per_step=%.4f theta0=%.17g\n",
              ensemble.engine().c_str(), ensemble.workers(), filter.sigmaPoints().count(),
              static_cast<std::size_t>(filter.state().size()), s.p, s.sweeps, per_step,
              filter.summary().filter_seconds / (s.steps + 1), filter.theta()[0]);
}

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
  std::printf("n=%zu p=%d particles=%d m=%zu sweeps=%d model_step_wall=%.4f model_step_cpu=%.4f "
              "sweep_cpu=%.5f filter_step_wall=%.4f filter_step_cpu=%.4f "
              "filter_cpu_in_sweeps=%.1f overhead_cpu=%.4f overhead_wall=%.4f\n",
              model->stateSize(), s.p, filter.sigmaPoints().count(), model->observationSize(0),
              s.sweeps, model_wall, model_cpu, model_cpu / s.sweeps, filter_wall, filter_cpu,
              filter_cpu / (model_cpu / s.sweeps), filter_cpu / model_cpu,
              filter_wall / model_wall);
}

}  // namespace

int main(int argc, char** argv) {
  Settings s;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string key = argv[i], value = argv[i + 1];
    if (key == "--mode") s.mode = value;
    else if (key == "--engine") s.engine = value;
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
    } else if (s.engine == "mpi") {
#ifdef ARTERIA_HAVE_MPI
      MPI_Init(&argc, &argv);
      {
        MpiEnsemble ensemble(factory(s), MPI_COMM_WORLD);
        if (ensemble.isRoot()) {
          runFilter(s, ensemble);
          ensemble.shutdown();
        } else {
          ensemble.serve();
        }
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
