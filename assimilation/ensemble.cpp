#include "assimilation/ensemble.hpp"

#include "core/error.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

namespace arteria::assimilation {

void propagateParticle(Model& model, double t0, double t1, std::span<double> x,
                       std::span<double> z) {
  model.setState(x, t0);
  model.advanceTo(t1);
  model.getState(x);
  if (!z.empty()) model.observe(z);
}

void ensureInstances(const ModelFactory& factory, std::vector<std::unique_ptr<Model>>& models,
                     std::size_t count, std::size_t n) {
  while (models.size() < count) {
    auto m = factory();
    if (!m) throw InvalidInput("model factory", "returned no model");
    if (m->stateSize() != n)
      throw InvalidInput("model factory", "instance has " + std::to_string(m->stateSize()) +
                                              " state entries, the ensemble " +
                                              std::to_string(n));
    models.push_back(std::move(m));
  }
}

namespace {

std::span<double> column(Eigen::MatrixXd& m, Eigen::Index j) {
  return {m.data() + j * m.rows(), static_cast<std::size_t>(m.rows())};
}

void checkShapes(const Eigen::MatrixXd& states, const Eigen::MatrixXd* observations) {
  if (observations && observations->cols() != states.cols())
    throw InvalidInput("ensemble", "observation matrix has " +
                                       std::to_string(observations->cols()) + " columns for " +
                                       std::to_string(states.cols()) + " particles");
}

}  // namespace

SerialEnsemble::SerialEnsemble(ModelFactory factory) : factory_(std::move(factory)) {}

void SerialEnsemble::propagate(double t0, double t1, Eigen::MatrixXd& states,
                               Eigen::MatrixXd* observations) {
  checkShapes(states, observations);
  ensureInstances(factory_, models_, static_cast<std::size_t>(states.cols()),
                  static_cast<std::size_t>(states.rows()));
  for (Eigen::Index i = 0; i < states.cols(); ++i)
    propagateParticle(*models_[i], t0, t1, column(states, i),
                      observations ? column(*observations, i) : std::span<double>{});
}

ThreadEnsemble::ThreadEnsemble(ModelFactory factory, int threads)
    : factory_(std::move(factory)),
      threads_(threads > 0 ? threads : tbb::this_task_arena::max_concurrency()) {}

void ThreadEnsemble::propagate(double t0, double t1, Eigen::MatrixXd& states,
                               Eigen::MatrixXd* observations) {
  checkShapes(states, observations);
  // Instances are made here, serially: factories need not be thread-safe.
  ensureInstances(factory_, models_, static_cast<std::size_t>(states.cols()),
                  static_cast<std::size_t>(states.rows()));
  tbb::task_arena arena(threads_);
  arena.execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<Eigen::Index>(0, states.cols(), 1),
        [&](const tbb::blocked_range<Eigen::Index>& range) {
          for (Eigen::Index i = range.begin(); i != range.end(); ++i)
            propagateParticle(*models_[i], t0, t1, column(states, i),
                              observations ? column(*observations, i) : std::span<double>{});
        },
        tbb::simple_partitioner());
  });
}

std::unique_ptr<Ensemble> makeEnsemble(const std::string& engine, ModelFactory factory,
                                       int workers) {
  if (engine == "serial") return std::make_unique<SerialEnsemble>(std::move(factory));
  if (engine == "threads") return std::make_unique<ThreadEnsemble>(std::move(factory), workers);
  throw InvalidOption("engine", "'" + engine + "' is not serial or threads (mpi needs "
                                               "MpiEnsemble with a communicator)");
}

}  // namespace arteria::assimilation
