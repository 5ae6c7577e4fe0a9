// The cross-check against Verdandi: its ROUKF on its ClampedBar example produced θ(t) in
// testdata/clamped_bar_roukf_theta_{force,stiffness}.csv (METHOD.md §5 gives the set-up).
// Verdandi solved the Newmark systems with GMRES(5) to 1e-6, we solve them directly, so the
// trajectories agree to about 1e-3, not to round-off.
#include "assimilation/clamped_bar.hpp"
#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

namespace arteria::assimilation {
namespace {

struct Trajectory {
  std::vector<double> time;
  std::vector<Eigen::Vector2d> theta;
};

Trajectory readReference(const std::string& name) {
  std::ifstream in(std::string(ARTERIA_ASSIMILATION_TESTDATA) + "/" + name);
  EXPECT_TRUE(in) << name;
  std::string line;
  std::getline(in, line);  // header t,theta_1,theta_2
  Trajectory t;
  while (std::getline(in, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    double time, a, b;
    if (s >> time >> a >> b) {
      t.time.push_back(time);
      t.theta.emplace_back(a, b);
    }
  }
  return t;
}

// Runs Verdandi's set-up: truth run, then the ROUKF from the start value with U0 = Id.
Trajectory estimate(ClampedBarParameter parameter, int steps, ClampedBarSolver solver) {
  const ModelFactory factory = clampedBarTwinExperiment(parameter, steps, solver);
  SerialEnsemble ensemble(factory);
  RoukfFilter filter(factory, ensemble);
  Trajectory t;
  for (int k = 1; k <= steps; ++k) {
    filter.step(k * 0.01);
    t.time.push_back(filter.time());
    t.theta.emplace_back(filter.theta()[0], filter.theta()[1]);
  }
  return t;
}

// max over the trajectory of |Δθ_k|, per region.
Eigen::Vector2d maxDifference(const Trajectory& a, const Trajectory& b) {
  Eigen::Vector2d worst = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < a.time.size(); ++k) {
    EXPECT_NEAR(a.time[k], b.time[k], 1e-9);
    worst = worst.cwiseMax((a.theta[k] - b.theta[k]).cwiseAbs());
  }
  return worst;
}

// Truth θ_f = (1.5, 1.7) from start (1, 1); truth θ_s = (1, 1) from start (0, 0).
struct Case {
  const char* file;
  ClampedBarParameter parameter;
};
const Case kForce{"clamped_bar_roukf_theta_force.csv", ClampedBarParameter::Force};
const Case kStiffness{"clamped_bar_roukf_theta_stiffness.csv", ClampedBarParameter::Stiffness};

Eigen::Vector2d compare(const Case& c, ClampedBarSolver solver) {
  const Trajectory ref = readReference(c.file);
  EXPECT_EQ(ref.time.size(), 999u);
  const Trajectory ours = estimate(c.parameter, 999, solver);
  const Eigen::Vector2d diff = maxDifference(ours, ref);
  std::printf("%s, %s solve: max |Δθ| = (%.3g, %.3g), final θ = (%.6f, %.6f), Verdandi (%g, %g)\n",
              c.file, solver == ClampedBarSolver::Direct ? "direct" : "GMRES(5) 1e-6", diff[0],
              diff[1], ours.theta.back()[0], ours.theta.back()[1], ref.theta.back()[0],
              ref.theta.back()[1]);
  return diff;
}

// Verdandi's own solver settings, both for the truth run and the filter: the trajectories
// then agree to the 6 significant digits of the reference files, which shows the set-up
// (data times, state layout, load time, pseudo-elimination, region rule) is Verdandi's.
TEST(ClampedBarVerdandi, ForceFactorsMatchWithVerdandisSolver) {
  EXPECT_LT(compare(kForce, ClampedBarSolver::Gmres).maxCoeff(), 2e-5);
}

TEST(ClampedBarVerdandi, StiffnessExponentsMatchWithVerdandisSolver) {
  EXPECT_LT(compare(kStiffness, ClampedBarSolver::Gmres).maxCoeff(), 2e-5);
}

// With a direct solve the force case stays within 1e-3 of Verdandi. The stiffness case does
// not: region 2 (elements 6–9) is not observed and its exponent amplifies the 1e-6 solver
// residual Verdandi left in every step (measured: 4.7e-3 on θ_2 near t = 4 s). The well
// observed region 1 stays within 1e-3; θ_2 is bounded at the measured value.
TEST(ClampedBarVerdandi, ForceFactorsMatchWithADirectSolve) {
  EXPECT_LT(compare(kForce, ClampedBarSolver::Direct).maxCoeff(), 1e-3);
}

TEST(ClampedBarVerdandi, StiffnessExponentsWithADirectSolve) {
  const Eigen::Vector2d diff = compare(kStiffness, ClampedBarSolver::Direct);
  EXPECT_LT(diff[0], 1e-3);
  EXPECT_LT(diff[1], 5e-3);
}

}  // namespace
}  // namespace arteria::assimilation
