#include "segmentation/surface_check.hpp"

#include <gtest/gtest.h>

namespace arteria::segmentation {
namespace {

// A square of two triangles, counter-clockwise seen from +z.
TriangleMesh square() {
  TriangleMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0)};
  m.cells = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

TEST(SurfaceCheck, AcceptsAnOpenOrientedSurface) { EXPECT_EQ(checkManifoldSurface(square()), ""); }

TEST(SurfaceCheck, RefusesInconsistentOrientation) {
  TriangleMesh m = square();
  m.cells[1] = {0, 3, 2};
  EXPECT_NE(checkManifoldSurface(m).find("orientation"), std::string::npos);
}

TEST(SurfaceCheck, RefusesAnEdgeSharedByThreeTriangles) {
  TriangleMesh m = square();
  m.points.push_back(Vec3(0.5, 0.5, 1));
  m.cells.push_back({2, 0, 4});  // a third triangle on the shared edge 0-2
  EXPECT_NE(checkManifoldSurface(m).find("edge 2-0"), std::string::npos);
  m.cells.back() = {4, 2, 0};  // same edge, other direction: still three triangles
  m.cells.push_back({0, 2, 4});
  EXPECT_NE(checkManifoldSurface(m), "");
}

TEST(SurfaceCheck, RefusesTwoSheetsTouchingAtANode) {
  TriangleMesh m = square();
  m.points.insert(m.points.end(), {Vec3(2, 1, 0), Vec3(2, 2, 0)});
  m.cells.push_back({2, 4, 5});  // a second sheet hanging at node 2 only
  EXPECT_NE(checkManifoldSurface(m).find("node 2"), std::string::npos);
}

TEST(SurfaceCheck, RefusesRepeatsBadIndicesAndEmptyMeshes) {
  TriangleMesh m = square();
  m.cells.push_back({2, 0, 1});
  EXPECT_NE(checkManifoldSurface(m).find("repeated"), std::string::npos);
  m = square();
  m.cells[0][2] = 9;
  EXPECT_NE(checkManifoldSurface(m), "");
  EXPECT_NE(checkManifoldSurface(TriangleMesh{}), "");
}

}  // namespace
}  // namespace arteria::segmentation
