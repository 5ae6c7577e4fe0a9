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
Trajectory estimate(ClampedBarParameter parameter, Eigen::Vector2d truth, Eigen::Vector2d start,
                    int steps) {
  ClampedBarOptions o;
  o.estimated = parameter;
  (parameter == ClampedBarParameter::Force ? o.theta_force : o.theta_stiffness) = truth;
  auto data = std::make_shared<std::vector<Eigen::VectorXd>>(simulateClampedBarData(o, steps));
  o.data = data;
  (parameter == ClampedBarParameter::Force ? o.theta_force : o.theta_stiffness) = start;
  ModelFactory factory = [o] { return std::make_unique<ClampedBar>(o); };
  SerialEnsemble ensemble(factory);
  RoukfFilter filter(factory, ensemble);
  Trajectory t;
  for (int k = 1; k <= steps; ++k) {
    filter.step(k * o.time_step);
    t.time.push_back(filter.time());
    t.theta.emplace_back(filter.theta()[0], filter.theta()[1]);
  }
  return t;
}

double maxDifference(const Trajectory& a, const Trajectory& b) {
  double worst = 0;
  for (std::size_t k = 0; k < a.time.size(); ++k) {
    EXPECT_NEAR(a.time[k], b.time[k], 1e-9);
    worst = std::max(worst, (a.theta[k] - b.theta[k]).cwiseAbs().maxCoeff());
  }
  return worst;
}

TEST(ClampedBarVerdandi, ForceFactorsMatchVerdandi) {
  const Trajectory ref = readReference("clamped_bar_roukf_theta_force.csv");
  ASSERT_EQ(ref.time.size(), 999u);
  const Trajectory ours = estimate(ClampedBarParameter::Force, {1.5, 1.7}, {1, 1}, 999);
  const double diff = maxDifference(ours, ref);
  std::printf("force: max |Δθ| = %.3g, final θ = (%.6f, %.6f)\n", diff, ours.theta.back()[0],
              ours.theta.back()[1]);
  EXPECT_LT(diff, 1e-3);
}

TEST(ClampedBarVerdandi, StiffnessExponentsMatchVerdandi) {
  const Trajectory ref = readReference("clamped_bar_roukf_theta_stiffness.csv");
  ASSERT_EQ(ref.time.size(), 999u);
  const Trajectory ours = estimate(ClampedBarParameter::Stiffness, {1, 1}, {0, 0}, 999);
  const double diff = maxDifference(ours, ref);
  std::printf("stiffness: max |Δθ| = %.3g, final θ = (%.6f, %.6f)\n", diff, ours.theta.back()[0],
              ours.theta.back()[1]);
  EXPECT_LT(diff, 1e-3);
}

}  // namespace
}  // namespace arteria::assimilation
