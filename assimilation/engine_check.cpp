// Runs the same two estimations (Verdandi's ClampedBar, force factors with simplex points
// and stiffness exponents with star points) with one ensemble engine and writes every
// number of the result as hexadecimal doubles, so that two engines can be compared bit for
// bit with a plain file comparison (see mpi_identity_test.cmake).
//   assimilation_engine_check --engine serial|threads|mpi --out FILE [--fail-on-rank R]
// Under mpirun with --engine mpi, rank 0 runs the filter and writes FILE. --fail-on-rank
// makes every particle on rank R throw, to check that the error reaches rank 0 and that
// nothing hangs.
#include "assimilation/clamped_bar.hpp"
#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#ifdef ARTERIA_HAVE_MPI
#include "assimilation/ensemble_mpi.hpp"
#endif

#include "core/error.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

using namespace arteria::assimilation;

namespace {

void print(std::FILE* f, const char* name, const Eigen::MatrixXd& m) {
  std::fprintf(f, "%s %ld %ld\n", name, static_cast<long>(m.rows()), static_cast<long>(m.cols()));
  for (Eigen::Index i = 0; i < m.size(); ++i) std::fprintf(f, "%a\n", m.data()[i]);
}

// Forwards to a model and fails in advanceTo: an error raised on a worker rank.
class FailingModel final : public Model {
 public:
  explicit FailingModel(std::unique_ptr<Model> inner) : inner_(std::move(inner)) {}
  std::size_t stateSize() const override { return inner_->stateSize(); }
  std::size_t parameterCount() const override { return inner_->parameterCount(); }
  double time() const override { return inner_->time(); }
  void getState(std::span<double> x) const override { inner_->getState(x); }
  void setState(std::span<const double> x, double t) override { inner_->setState(x, t); }
  void advanceTo(double) override {
    throw arteria::InvalidInput("failing model", "synthetic failure");
  }
  std::size_t observationSize(double t) const override { return inner_->observationSize(t); }
  void observe(std::span<double> z) const override { inner_->observe(z); }
  bool hasData(double t) const override { return inner_->hasData(t); }
  std::shared_ptr<const ObservationWeight> weight(double t) const override {
    return inner_->weight(t);
  }

 private:
  std::unique_ptr<Model> inner_;
};

struct Case {
  ClampedBarParameter parameter;
  SigmaPointType points;
};
constexpr int kSteps = 200;
const Case kCases[] = {{ClampedBarParameter::Force, SigmaPointType::Simplex},
                       {ClampedBarParameter::Stiffness, SigmaPointType::Star}};

void runCase(const Case& c, Ensemble& ensemble, const ModelFactory& factory, std::FILE* out) {
  RoukfOptions options;
  options.sigma_points = c.points;
  RoukfFilter filter(factory, ensemble, options);
  for (int k = 1; k <= kSteps; ++k) filter.step(k * 0.01);
  Eigen::MatrixXd thetas(filter.parameterCount(), static_cast<Eigen::Index>(filter.history().size()));
  for (std::size_t k = 0; k < filter.history().size(); ++k)
    thetas.col(static_cast<Eigen::Index>(k)) = filter.history()[k].theta;
  print(out, "theta_history", thetas);
  print(out, "state", filter.state());
  print(out, "L", filter.reducedBasis());
  print(out, "Uinv", filter.reducedCovariance());
}

}  // namespace

int main(int argc, char** argv) {
  std::string engine = "serial", path;
  int fail_rank = -1;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--engine")) engine = argv[i + 1];
    else if (!std::strcmp(argv[i], "--out")) path = argv[i + 1];
    else if (!std::strcmp(argv[i], "--fail-on-rank")) fail_rank = std::atoi(argv[i + 1]);
  }
  if (path.empty()) {
    std::fprintf(stderr, "usage: %s --engine serial|threads|mpi --out FILE\n", argv[0]);
    return 2;
  }
  try {
    if (engine == "mpi") {
#ifdef ARTERIA_HAVE_MPI
      MPI_Init(&argc, &argv);
      int status = 0;
      {
        int rank = 0;
        MPI_Comm_rank(MPI_COMM_WORLD, &rank);
        std::FILE* out = rank == 0 ? std::fopen(path.c_str(), "w") : nullptr;
        for (const Case& c : kCases) {
          const ModelFactory bar = clampedBarTwinExperiment(c.parameter, kSteps);
          const ModelFactory factory =
              rank != fail_rank ? bar : ModelFactory([bar]() -> std::unique_ptr<Model> {
                return std::make_unique<FailingModel>(bar());
              });
          MpiEnsemble ensemble(factory, MPI_COMM_WORLD);
          if (ensemble.isRoot()) {
            try {
              runCase(c, ensemble, factory, out);
            } catch (const std::exception& e) {
              std::fprintf(stderr, "%s\n", e.what());
              status = 1;
            }
            ensemble.shutdown();
          } else {
            ensemble.serve();
          }
          std::fprintf(stderr, "rank %d ran %lld particle steps\n", rank, ensemble.localRuns());
        }
        if (out) std::fclose(out);
      }
      MPI_Finalize();
      return status;
#else
      (void)fail_rank;
      std::fprintf(stderr, "built without MPI\n");
      return 2;
#endif
    }
    std::FILE* out = std::fopen(path.c_str(), "w");
    if (!out) {
      std::fprintf(stderr, "%s: cannot write\n", path.c_str());
      return 1;
    }
    for (const Case& c : kCases) {
      const ModelFactory factory = clampedBarTwinExperiment(c.parameter, kSteps);
      auto ensemble = makeEnsemble(engine, factory, 2);
      runCase(c, *ensemble, factory, out);
    }
    std::fclose(out);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
