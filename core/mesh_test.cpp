#include "core/mesh.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace arteria {
namespace {

TriangleMesh triangle() {
  TriangleMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  m.cells = {{0, 1, 2}};
  return m;
}

TEST(ValidateMesh, AcceptsAUsableMesh) {
  TriangleMesh m = triangle();
  m.point_data["p"] = DataArray{2, {1, 2, 3, 4, 5, 6}, false};
  m.cell_data["tag"] = DataArray{1, {3}, true};
  EXPECT_EQ(validateMesh(m), "");
  EXPECT_EQ(validateMesh(TetMesh{}), "");
}

TEST(ValidateMesh, NamesTheFirstProblem) {
  TriangleMesh m = triangle();
  m.cells[0][2] = 3;
  EXPECT_EQ(validateMesh(m), "cell 0 refers to point 3 of 3");
  m.cells[0][2] = -1;
  EXPECT_NE(validateMesh(m).find("refers to point -1"), std::string::npos);
  m = triangle();
  m.cells[0] = {0, 2, 2};
  EXPECT_EQ(validateMesh(m), "cell 0 repeats point 2");
  m = triangle();
  m.points[1].y() = std::nan("");
  EXPECT_EQ(validateMesh(m), "point 1 has a non-finite coordinate");
  m = triangle();
  m.point_data["p"] = DataArray{1, {1, 2}, false};
  EXPECT_NE(validateMesh(m).find("data array 'p'"), std::string::npos);
  m = triangle();
  m.cell_data["c"] = DataArray{0, {}, false};
  EXPECT_NE(validateMesh(m).find("data array 'c'"), std::string::npos);
  TetMesh t;
  t.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  t.cells = {{0, 1, 2, 4}};
  EXPECT_EQ(validateMesh(t), "cell 0 refers to point 4 of 4");
}

TEST(SurfaceSeries, FrameCombinesTopologyAndPoints) {
  SurfaceSeries s;
  s.triangles = {{0, 1, 2}};
  s.points = {triangle().points, {Vec3(0, 0, 1), Vec3(1, 0, 1), Vec3(0, 1, 1)}};
  s.time_s = {0, 0.1};
  EXPECT_EQ(s.frameCount(), 2u);
  const TriangleMesh f = s.frame(1);
  EXPECT_EQ(f.cells, s.triangles);
  EXPECT_EQ(f.points[2], Vec3(0, 1, 1));
  EXPECT_THROW(s.frame(2), std::out_of_range);
  EXPECT_EQ(DataArray{}.tupleCount(), 0u);
  EXPECT_EQ((DataArray{0, {1.0}, false}.tupleCount()), 0u);
}

}  // namespace
}  // namespace arteria
