#include "phantom/phantom.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <sstream>

#include "core/error.hpp"

namespace arteria::phantom {
namespace {

using nlohmann::json;

TEST(PhantomConfig, EditDistanceAndNearestKey) {
  EXPECT_EQ(editDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(editDistance("", "abc"), 3u);
  EXPECT_EQ(nearestKey("image.snrr", {"image.size", "image.snr", "tube.wall_mm"}), "image.snr");
}

TEST(PhantomConfig, UnknownKeysNameTheNearestValidKey) {
  PhantomOptions o;
  try {
    applyJson(json::parse(R"({"image": {"snrr": 10}})"), o);
    FAIL();
  } catch (const InvalidOption& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'image.snr'"), std::string::npos) << e.what();
  }
  try {
    applyJson(json::parse(R"({"tub": {"wall_mm": 1}})"), o);
    FAIL();
  } catch (const InvalidOption& e) {
    EXPECT_NE(std::string(e.what()).find("'tube'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(applyJson(json::parse(R"({"image": {"frames": "many"}})"), o), InvalidOption);
  EXPECT_THROW(applyJson(json::parse(R"({"image": {"size": [1, 2]}})"), o), InvalidOption);
}

TEST(PhantomConfig, JsonRoundTrip) {
  PhantomOptions o = presetOptions("seed");
  o.model.regions.region_E_MPa = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  o.image.rotation_deg = Vec3(1, 2, 3);
  PhantomOptions back;
  applyJson(toJson(o), back);
  EXPECT_EQ(toJson(back), toJson(o));
  EXPECT_EQ(back.image.size[2], 13);
  EXPECT_EQ(validate(presetOptions("small")), "");
  EXPECT_EQ(validate(presetOptions("seed")), "");
  EXPECT_THROW(presetOptions("big"), InvalidOption);
}

TEST(PhantomConfig, InconsistentGeometryIsReported) {
  PhantomOptions o;
  applyJson(json::parse(R"({"tube": {"wall_mm": 12}})"), o);
  EXPECT_NE(validate(o).find("tube.wall_mm"), std::string::npos);
  o = {};
  applyJson(json::parse(R"({"regions": {"E_MPa": -1}})"), o);
  EXPECT_NE(validate(o).find("regions.E_MPa"), std::string::npos);
}

TEST(TruthSurfaces, RingsLieOnTheModelRadiusWithOutwardNormals) {
  TubeModelOptions mo;
  mo.tube.curvature_radius_mm = 200;
  const TubeModel m(mo);
  TruthSurfaceOptions so;
  so.axial_spacing_mm = 2;
  so.nodes_around = 24;
  const SurfaceSeries s = truthSurfaces(m, so, {0.0, 0.3});
  ASSERT_EQ(s.frameCount(), 2u);
  const auto rings = truthRingPositions_mm(m, so);
  ASSERT_EQ(rings.size(), 49u);
  ASSERT_EQ(s.points[0].size(), 49u * 24u);
  EXPECT_EQ(s.triangles.size(), 48u * 24u * 2u);
  EXPECT_EQ(validateMesh(s.frame(1)), "");
  for (std::size_t f = 0; f < 2; ++f)
    for (std::size_t i = 0; i < rings.size(); ++i)
      for (int j = 0; j < 24; ++j) {
        const Vec3& p = s.points[f][i * 24 + j];
        EXPECT_NEAR((p - m.centreline(rings[i])).norm(), m.innerRadius_mm(rings[i], s.time_s[f]), 1e-9);
      }
  for (const auto& t : s.triangles) {
    const auto& pts = s.points[0];
    const Vec3 n = (pts[t[1]] - pts[t[0]]).cross(pts[t[2]] - pts[t[0]]);
    const Vec3 centroid = (pts[t[0]] + pts[t[1]] + pts[t[2]]) / 3;
    const double sc = m.tubeCoordinates(centroid).s_mm;
    EXPECT_GT(n.dot(centroid - m.centreline(sc)), 0.0);
  }
}

TEST(Probes, SeedProbesAreTwentyMillimetresApart) {
  const PhantomOptions o = presetOptions("seed");
  const TubeModel m(o.model);
  const auto s = probePositions_mm(m, o.probes);
  ASSERT_EQ(s.size(), 13u);
  EXPECT_DOUBLE_EQ(s.front(), 0.0);
  EXPECT_DOUBLE_EQ(s.back(), 240.0);
  const std::string csv = pressureCsv(m, o.probes, {0.0, 0.01, 0.02});
  std::istringstream in(csv);
  std::string header, line;
  std::getline(in, header);
  EXPECT_EQ(header.substr(0, 40), "time_s,p_mmHg@s=0.000mm,p_mmHg@s=20.000m");
  int rows = 0;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, 31);  // 0 .. 0.03 s at 1 kHz
  const PhantomOptions small;
  EXPECT_EQ(probePositions_mm(TubeModel(small.model), small.probes).back(), 96.0);
}

}  // namespace
}  // namespace arteria::phantom
