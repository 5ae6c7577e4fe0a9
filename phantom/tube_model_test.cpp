#include "phantom/tube_model.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <numbers>

#include "core/error.hpp"

namespace arteria::phantom {
namespace {

TEST(TubeModel, DefaultRegionsStrapTheOutlet) {
  const TubeModel m{TubeModelOptions{}};
  ASSERT_EQ(m.regions().size(), 5u);
  for (int k = 0; k < 4; ++k) EXPECT_DOUBLE_EQ(m.regions()[k].E_MPa, 1.0);
  EXPECT_DOUBLE_EQ(m.regions()[4].E_MPa, 2.5);
  EXPECT_TRUE(m.regions()[4].strapped);
  EXPECT_DOUBLE_EQ(m.regions()[2].core_start_mm, 96.0 * 2 / 5 + 2.0);
}

TEST(TubeModel, ModulusIsRecoveredExactlyFromRadiusAndPressure) {
  TubeModelOptions o;
  o.tube.curvature_radius_mm = 300;
  o.tube.reference_pressure_mmHg = 20;
  const TubeModel m(o);
  for (double s = 0; s <= 96; s += 0.7)
    for (double t = 0; t < 0.8; t += 0.037) {
      const double p = m.pressure_mmHg(s, t);
      if (std::abs(p - 20) < 1) continue;  // R == R_ref: E undetermined
      const double e = m.modulusFromRadius_MPa(s, m.innerRadius_mm(s, t), p);
      EXPECT_NEAR(e / m.youngModulus_MPa(s), 1.0, 1e-9) << "s=" << s << " t=" << t;
    }
}

TEST(TubeModel, EveryIncrementFollowsTheThinWallLaw) {
  const TubeModel m{TubeModelOptions{}};
  const double s = 30, nu = 0.45, h = 1.0;
  for (double t = 0.1; t < 0.8; t += 0.05) {
    const double dt = 1e-5;
    const double r1 = m.innerRadius_mm(s, t), r2 = m.innerRadius_mm(s, t + dt);
    const double dp = (m.pressure_mmHg(s, t + dt) - m.pressure_mmHg(s, t)) * kMPaPerMmHg;
    if (std::abs(dp) < 1e-9) continue;
    const double r = 0.5 * (r1 + r2);
    // dR/R = (1 - nu/2) R dp / (E h) with the current radius.
    EXPECT_NEAR(((r2 - r1) / r) / ((1 - nu / 2) * r * dp / (1.0 * h)), 1.0, 1e-6);
  }
}

TEST(TubeModel, WaveformMatchesTheSeedAndTravels) {
  const TubeModel m{TubeModelOptions{}};
  const auto& w = m.options().waveform;
  EXPECT_NEAR(m.pressure_mmHg(0, w.onset_s), 29.0, 1e-9);
  EXPECT_NEAR(m.pressure_mmHg(0, w.onset_s + 0.3), 110.0, 1e-9);
  const double delay = 96.0 / 7000.0;
  EXPECT_NEAR(m.pressure_mmHg(96, w.onset_s + delay), 26.0, 1e-9);
  EXPECT_NEAR(m.pressure_mmHg(96, w.onset_s + 0.3 + delay), 105.0, 1e-9);
  EXPECT_NEAR(m.pressure_mmHg(40, 0.123), m.pressure_mmHg(40, 0.123 + 0.8), 1e-9);
  EXPECT_NEAR(m.pressure_mmHg(0, 0.19), 47.0, 3.0);  // seed: 44-50 mmHg at 0.19 s
  EXPECT_NEAR(m.flowPhase(0, w.onset_s + 0.15), 1.0, 1e-12);
}

TEST(TubeModel, TubeCoordinatesInvertTheCrossSectionFrame) {
  for (double rc : {0.0, 250.0}) {
    TubeModelOptions o;
    o.tube.curvature_radius_mm = rc;
    const TubeModel m(o);
    for (double s : {-10.0, 0.0, 13.0, 48.0, 95.0, 110.0})
      for (double theta = 0; theta < 6.28; theta += 0.9) {
        const double r = 7.3;
        const Vec3 e1 = m.crossSectionAxis1(s), e2 = m.crossSectionAxis2(s);
        EXPECT_NEAR(e1.cross(e2).dot(m.tangent(s)), 1.0, 1e-12);
        const Vec3 p = m.centreline(s) + r * (std::cos(theta) * e1 + std::sin(theta) * e2);
        const TubeCoordinates c = m.tubeCoordinates(p);
        EXPECT_NEAR(c.s_mm, s, 1e-9) << rc;
        EXPECT_NEAR(c.r_mm, r, 1e-9) << rc;
      }
    // Arc length: the centreline has unit speed.
    EXPECT_NEAR((m.centreline(50.001) - m.centreline(50)).norm(), 0.001, 1e-9);
  }
}

TEST(TubeModel, StiffnessBlendsSmoothlyBetweenRegions) {
  const TubeModel m{TubeModelOptions{}};
  const double b = m.regions()[4].start_mm;
  double previous = m.youngModulus_MPa(b - 2);
  EXPECT_DOUBLE_EQ(previous, 1.0);
  for (double s = b - 2; s <= b + 2; s += 0.1) {
    const double e = m.youngModulus_MPa(s);
    EXPECT_GE(e, previous - 1e-12);
    EXPECT_LT(e - previous, 0.1);  // no jump
    previous = e;
  }
  EXPECT_DOUBLE_EQ(m.youngModulus_MPa(b + 2), 2.5);
  EXPECT_NEAR(m.youngModulus_MPa(b), std::sqrt(2.5), 1e-12);  // log-blend midpoint
}

TEST(TubeModel, CollarNarrowsTheReferenceLumen) {
  const TubeModel m{TubeModelOptions{}};
  EXPECT_NEAR(m.referenceRadius_mm(48), 9.25 * 0.85, 1e-12);
  EXPECT_DOUBLE_EQ(m.referenceRadius_mm(38), 9.25);
  EXPECT_TRUE(m.underCollar(48));
  EXPECT_FALSE(m.underCollar(30));
}

TEST(TubeModel, InconsistentGeometryIsRejected) {
  TubeModelOptions o;
  o.tube.wall_mm = 10;
  EXPECT_NE(validate(o).find("tube.wall_mm"), std::string::npos);
  EXPECT_THROW(TubeModel{o}, InvalidOption);
  o = {};
  o.regions.region_E_MPa = {1, 1, -1, 1, 1};
  EXPECT_NE(validate(o).find("regions.region_E_MPa"), std::string::npos);
  o = {};
  o.regions.E_MPa = 0.01;  // would burst
  EXPECT_NE(validate(o).find("regions.E_MPa"), std::string::npos);
  o = {};
  o.waveform.time_to_peak_s = 2;
  EXPECT_NE(validate(o).find("waveform.time_to_peak_s"), std::string::npos);
  EXPECT_EQ(validate(TubeModelOptions{}), "");
}

}  // namespace
}  // namespace arteria::phantom
