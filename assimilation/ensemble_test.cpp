#include "assimilation/ensemble.hpp"

#include "assimilation/clamped_bar.hpp"
#include "assimilation/roukf.hpp"
#include "core/error.hpp"

#include "assimilation/test_support.hpp"

#include <gtest/gtest.h>

#include <cstring>

namespace arteria::assimilation {
namespace {

using test_support::sameBits;

struct Estimate {
  Eigen::VectorXd state;
  Eigen::MatrixXd L, Uinv, thetas;
};

Estimate estimate(Ensemble& ensemble, const ModelFactory& factory, SigmaPointType type, int steps) {
  RoukfOptions o;
  o.sigma_points = type;
  RoukfFilter filter(factory, ensemble, o);
  Estimate r;
  r.thetas.resize(2, steps);
  for (int k = 1; k <= steps; ++k) {
    filter.step(k * 0.01);
    r.thetas.col(k - 1) = filter.theta();
  }
  r.state = filter.state();
  r.L = filter.reducedBasis();
  r.Uinv = filter.reducedCovariance();
  return r;
}

TEST(Ensemble, ThreadsAreBitIdenticalToSerial) {
  const int steps = 150;
  const ModelFactory factory = clampedBarTwinExperiment(ClampedBarParameter::Stiffness, steps);
  for (auto type : {SigmaPointType::Simplex, SigmaPointType::Star}) {
    SerialEnsemble serial(factory);
    const Estimate a = estimate(serial, factory, type, steps);
    for (int threads : {2, 3}) {
      ThreadEnsemble parallel(factory, threads);
      EXPECT_EQ(parallel.workers(), threads);
      const Estimate b = estimate(parallel, factory, type, steps);
      EXPECT_TRUE(sameBits(a.thetas, b.thetas)) << toString(type) << " threads=" << threads;
      EXPECT_TRUE(sameBits(a.state, b.state));
      EXPECT_TRUE(sameBits(a.L, b.L));
      EXPECT_TRUE(sameBits(a.Uinv, b.Uinv));
    }
    EXPECT_GT(a.thetas.cwiseAbs().maxCoeff(), 1e-3);  // the estimate moved
  }
}

TEST(Ensemble, EachColumnRunsOnItsOwnInstance) {
  const ModelFactory factory = clampedBarTwinExperiment(ClampedBarParameter::Stiffness, 5);
  int made = 0;
  const ModelFactory counting = [&] {
    ++made;
    return factory();
  };
  ThreadEnsemble ensemble(counting, 2);
  auto bar = factory();
  Eigen::MatrixXd states(bar->stateSize(), 4);
  for (int i = 0; i < 4; ++i) {
    bar->getState({states.col(i).data(), bar->stateSize()});
    states(states.rows() - 1, i) = 0.5 * i;  // a different stiffness per particle
  }
  Eigen::MatrixXd z(5, 4);
  ensemble.propagate(0.0, 0.05, states, &z);
  ensemble.propagate(0.05, 0.1, states, &z);
  EXPECT_EQ(made, 4);
  // Each column equals the same particle run alone.
  for (int i = 0; i < 4; ++i) {
    auto alone = factory();
    Eigen::VectorXd x(alone->stateSize());
    alone->getState({x.data(), alone->stateSize()});
    x[x.size() - 1] = 0.5 * i;
    alone->setState({x.data(), alone->stateSize()}, 0.0);
    alone->advanceTo(0.1);
    alone->getState({x.data(), alone->stateSize()});
    EXPECT_TRUE(sameBits(x, states.col(i))) << i;
  }
  Eigen::MatrixXd wrong(5, 3);
  EXPECT_THROW(ensemble.propagate(0.1, 0.2, states, &wrong), InvalidInput);
}

TEST(Ensemble, ModelErrorsReachTheCaller) {
  ClampedBarOptions o;
  const ModelFactory factory = [o] { return std::make_unique<ClampedBar>(o); };
  ThreadEnsemble ensemble(factory, 2);
  Eigen::MatrixXd states = Eigen::MatrixXd::Zero(22, 2);
  EXPECT_THROW(ensemble.propagate(0.0, 0.015, states, nullptr), InvalidInput);  // off the grid
  EXPECT_THROW(makeEnsemble("gpu", factory, 1), InvalidOption);
  EXPECT_EQ(makeEnsemble("serial", factory, 1)->engine(), "serial");
}

}  // namespace
}  // namespace arteria::assimilation
