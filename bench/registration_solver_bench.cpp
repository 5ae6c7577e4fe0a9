// One single-level registration (final grid only, 2-voxel spacing) per solver, so the
// time is dominated by the linear solves at that level's size. Arg: image size n
// (n³ voxels, (n/2)³ nodes, 3 unknowns per node + intensity).
#include <benchmark/benchmark.h>

#include <tbb/global_control.h>

#include "registration/node_multigrid.hpp"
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

// The solver kernels on one thread (a shared machine's load moves wall times a lot; these
// are the numbers to compare between versions): Arg n = n³ nodes, 4 unknowns per node, the
// regulariser ΔᵀΔ and symmetric data blocks of the registration's pattern.
namespace {
using namespace arteria::registration_detail;
NodeMultigrid makeHierarchy(int n) {
  const std::array<int, 3> s{n, n, n};
  static SparseRowMajor regulariser;  // must outlive the hierarchy
  regulariser = mirroredLaplacianSquared(s, {1.0, 1.0, 1.0});
  NodeMultigrid mg(s, 4, regulariser);
  for (int l = 0; l < mg.levels(); ++l) {
    auto& op = mg.op(l);
    op.blocks.assign(op.nodeCount() * kStoredOffsets * 16, 0.01f);
    for (std::size_t v = 0; v < op.nodeCount(); ++v)
      for (int c = 0; c < 4; ++c) op.blocks[v * kStoredOffsets * 16 + c * 5] = 1.0f;
  }
  mg.setRegularisation(200.0, 1e-6, {1, 1, 1, 1});
  mg.finalise();
  return mg;
}
}  // namespace

static void BM_OperatorApply(benchmark::State& state) {
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  NodeMultigrid mg = makeHierarchy(static_cast<int>(state.range(0)));
  std::vector<double> x(mg.op(0).size(), 1.0), y;
  for (auto _ : state) {
    mg.op(0).apply(x, y);
    benchmark::DoNotOptimize(y.data());
  }
}
static void BM_MultigridCycle(benchmark::State& state) {
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  NodeMultigrid mg = makeHierarchy(static_cast<int>(state.range(0)));
  std::vector<double> r(mg.op(0).size(), 1.0), z;
  for (auto _ : state) {
    mg.vcycle(r, z);
    benchmark::DoNotOptimize(z.data());
  }
}
BENCHMARK(BM_OperatorApply)->Arg(33)->Arg(65)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MultigridCycle)->Arg(33)->Arg(65)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Cholmod)->Arg(8)->Arg(12)->Arg(16)->Arg(20)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_Pcg)->Arg(8)->Arg(12)->Arg(16)->Arg(20)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_MAIN();
