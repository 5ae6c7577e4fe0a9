#include "meshing/vessel_surface.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/error.hpp"
#include "meshing/test_shapes.hpp"

namespace arteria {
namespace {

using testing::makeVessel;

std::string errorOf(const TriangleMesh& m, const SurfacePreparationOptions& o = {}) {
  try {
    prepareVesselSurface(m, o, "tube.vtp");
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "";
}

TEST(Centreline, StraightAndBentTubes) {
  const auto straight = prepareVesselSurface(makeVessel(4, 30, 64, 60), {});
  EXPECT_NEAR(straight.centreline.length(), 30.0, 0.05);
  EXPECT_NEAR(straight.centreline.radiusAt(15), 4.0, 0.02);
  EXPECT_NEAR(straight.centreline.arcLengthOf(Vec3(3, 0, 12)), 12.0, 0.05);
  EXPECT_NEAR(std::abs(straight.centreline.tangentAt(10).z()), 1.0, 1e-4);
  // A quarter turn of radius 30: arc length 30 π / 2 along the axis.
  const auto bent = prepareVesselSurface(makeVessel(4, 30 * M_PI / 2, 64, 120, 30), {});
  EXPECT_NEAR(bent.centreline.length(), 30 * M_PI / 2, 0.01 * 30 * M_PI / 2);
  EXPECT_NEAR((bent.centreline.pointAt(bent.centreline.length()) - Vec3(30, 0, 30)).norm(), 0.0, 0.2);
}

TEST(PrepareVesselSurface, RemeshesOrientsOutwardAndKeepsPlanarEnds) {
  TriangleMesh inward = makeVessel(5, 20, 64, 40);
  for (auto& c : inward.cells) std::swap(c[1], c[2]);
  SurfacePreparationOptions o;
  o.edge_length_mm = 1.0;
  const auto p = prepareVesselSurface(inward, o);
  const auto normals = vertexNormals(p.surface);
  double outward = 0, edge = 0;
  for (std::size_t v = 0; v < normals.size(); ++v) {
    const Vec3 radial = Vec3(p.surface.points[v].x(), p.surface.points[v].y(), 0).normalized();
    outward += normals[v].dot(radial) / normals.size();
  }
  for (const auto& c : p.surface.cells) edge += (p.surface.points[c[0]] - p.surface.points[c[1]]).norm();
  edge /= p.surface.cells.size();
  EXPECT_GT(outward, 0.98);
  EXPECT_NEAR(edge, 1.0, 0.2);
  ASSERT_EQ(boundaryLoops(p.surface).size(), 2u);
  for (int v : p.inlet_loop) EXPECT_EQ(p.surface.points[v].z(), 0.0);
  for (int v : p.outlet_loop) EXPECT_NEAR(p.surface.points[v].z(), 20.0, 1e-12);
  EXPECT_NEAR(p.inlet.normal.z(), -1.0, 1e-9);
  EXPECT_NEAR(p.outlet.normal.z(), 1.0, 1e-9);
}

TEST(PrepareVesselSurface, ClipsByPlanesNormalToTheCentreline) {
  SurfacePreparationOptions o;
  o.clip_inlet_mm = 5.3;
  o.clip_outlet_mm = 24.1;
  const auto p = prepareVesselSurface(makeVessel(4, 30, 48, 30), o);
  for (int v : p.inlet_loop) EXPECT_NEAR(p.surface.points[v].z(), 5.3, 1e-6);
  for (int v : p.outlet_loop) EXPECT_NEAR(p.surface.points[v].z(), 24.1, 1e-6);
  for (const auto& q : p.surface.points) {
    EXPECT_GE(q.z(), 5.3 - 1e-6);
    EXPECT_LE(q.z(), 24.1 + 1e-6);
  }
  EXPECT_NEAR(p.inlet_arc_length_mm, 5.3, 0.05);
  EXPECT_NEAR(p.outlet_arc_length_mm, 24.1, 0.05);
}

TEST(PrepareVesselSurface, ClosedSurfaceNeedsAndAcceptsClips) {
  TriangleMesh closed = makeVessel(4, 30, 48, 30);
  for (double z : {0.0, 30.0}) {  // fans over both ends
    const int centre = static_cast<int>(closed.points.size());
    closed.points.emplace_back(0, 0, z);
    const int ring = z == 0 ? 0 : 30 * 48;
    for (int i = 0; i < 48; ++i) {
      const int a = ring + i, b = ring + (i + 1) % 48;
      if (z == 0) closed.cells.push_back({centre, b, a});
      else closed.cells.push_back({centre, a, b});
    }
  }
  EXPECT_NE(errorOf(closed).find("closed at its inlet"), std::string::npos) << errorOf(closed);
  SurfacePreparationOptions o;
  o.clip_inlet_mm = 6;
  o.clip_outlet_mm = 26;
  const auto p = prepareVesselSurface(closed, o);
  EXPECT_EQ(boundaryLoops(p.surface).size(), 2u);
  // Arc lengths count from the flat inlet cap at z = 0.
  for (int v : p.inlet_loop) EXPECT_NEAR(p.surface.points[v].z(), 6.0, 0.05);
  for (int v : p.outlet_loop) EXPECT_NEAR(p.surface.points[v].z(), 26.0, 0.05);
}

TEST(PrepareVesselSurface, RejectsHolesWithTheirLocation) {
  TriangleMesh m = makeVessel(4, 30, 48, 30);
  // Drop the two triangles of one quad half-way along: a hole around z = 15.25.
  const int quad = 2 * (15 * 48 + 10);
  m.cells.erase(m.cells.begin() + quad, m.cells.begin() + quad + 2);
  const std::string e = errorOf(m);
  EXPECT_NE(e.find("tube.vtp: hole in the surface"), std::string::npos) << e;
  EXPECT_NE(e.find("15.500"), std::string::npos) << e;
}

TEST(PrepareVesselSurface, RejectsSelfIntersectionsAndNonManifoldEdges) {
  TriangleMesh crossed = makeVessel(4, 30, 48, 30);
  crossed.points[15 * 48 + 5] = Vec3(-6, 0, 15);  // pushed through the opposite wall
  EXPECT_NE(errorOf(crossed).find("intersects itself"), std::string::npos) << errorOf(crossed);

  TriangleMesh fin = makeVessel(4, 30, 48, 30);
  fin.points.emplace_back(10, 0, 15);
  fin.cells.push_back({15 * 48, 16 * 48, static_cast<int>(fin.points.size()) - 1});
  const std::string e = errorOf(fin);
  EXPECT_NE(e.find("non-manifold edge shared by 3 triangles at (4.000, 0.000, 15.500)"), std::string::npos) << e;

  TriangleMesh two = makeVessel(4, 30, 48, 30);
  TriangleMesh other = makeVessel(2, 5, 12, 5);
  for (auto c : other.cells) {
    for (int& v : c) v += static_cast<int>(two.points.size());
    two.cells.push_back(c);
  }
  for (auto q : other.points) two.points.push_back(q + Vec3(20, 0, 0));
  EXPECT_NE(errorOf(two).find("more than one connected piece"), std::string::npos) << errorOf(two);
}

TEST(PrepareVesselSurface, RejectsNonPlanarOpenEnds) {
  TriangleMesh m = makeVessel(4, 30, 48, 30);
  for (int i = 0; i < 48; ++i) m.points[i].z() += 0.5 * std::cos(4 * M_PI * i / 48);  // a saddle
  EXPECT_NE(errorOf(m).find("is not planar"), std::string::npos) << errorOf(m);
  SurfacePreparationOptions o;
  o.clip_inlet_mm = 2;
  EXPECT_NO_THROW(prepareVesselSurface(m, o));
}

TEST(ExtrusionLimit, ConcaveSideOfABend) {
  // Outward extrusion converges on the inner side of a bend: radius bend - tube radius.
  const auto limit = extrusionLimit(makeVessel(4, 10 * M_PI / 2, 96, 200, 10));
  EXPECT_NEAR(limit.radius_mm, 6.0, 0.3);
  EXPECT_TRUE(std::isinf(extrusionLimit(makeVessel(4, 20, 64, 20)).radius_mm));
}

TEST(SurfacePreparationOptions, Validates) {
  SurfacePreparationOptions o;
  o.clip_inlet_mm = 10;
  o.clip_outlet_mm = 5;
  EXPECT_THROW(o.validate(), InvalidOption);
  o = {};
  o.edge_length_mm = 0;
  EXPECT_THROW(o.validate(), InvalidOption);
}

}  // namespace
}  // namespace arteria
