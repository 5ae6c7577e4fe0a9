// One single-level registration (final grid only, 2-voxel spacing) per solver, so the
// time is dominated by the linear solves at that level's size. Arg: image size n
// (n³ voxels, (n/2)³ nodes, 3 unknowns per node + intensity).
#include <benchmark/benchmark.h>

#include "registration/registration.hpp"
#include "registration/registration_test_util.hpp"

using namespace arteria;
using namespace arteria::testing;

static void run(benchmark::State& state, LinearSolver solver) {
  const int n = static_cast<int>(state.range(0));
  const ImageGeometry g = cubeGeometry(n, 40.0 / n);
  const Object f = blobPhantom(Vec3::Zero(), 14);
  const Field u = smoothField(Vec3::Zero(), 40, 0.8);
  const ImageF r = sampleObject(g, [&](const Vec3& x) { return f(x + u(x)); });
  const ImageF fl = sampleObject(g, f);
  RegistrationOptions o;
  o.grid_start = o.grid_final;
  o.solver = solver;
  o.max_iterations = 3;
  for (auto _ : state) {
    auto res = registerImages(r, fl, o);
    benchmark::DoNotOptimize(res.transform.displacement_mm.data());
    state.counters["unknowns"] = res.summary.levels.back().nodes[0] *
                                 res.summary.levels.back().nodes[1] *
                                 res.summary.levels.back().nodes[2] * 4.0;
  }
}
static void BM_Cholmod(benchmark::State& s) { run(s, LinearSolver::Cholmod); }
static void BM_Pcg(benchmark::State& s) { run(s, LinearSolver::Pcg); }
BENCHMARK(BM_Cholmod)->Arg(8)->Arg(12)->Arg(16)->Arg(20)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_Pcg)->Arg(8)->Arg(12)->Arg(16)->Arg(20)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_MAIN();
