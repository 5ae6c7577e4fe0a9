#include "core/shapes.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

namespace arteria {
namespace {

// Signed volume enclosed by a closed surface (positive for outward normals).
double enclosedVolume(const TriangleMesh& m) {
  double v = 0;
  for (const auto& t : m.cells)
    v += m.points[t[0]].dot(m.points[t[1]].cross(m.points[t[2]])) / 6.0;
  return v;
}

TEST(Shapes, TubeNormalsPointAwayFromAxis) {
  const Vec3 p0(10, -5, 3), p1(30, 15, 40);
  const auto m = makeTube(p0, p1, 4.0, 24, 6);
  EXPECT_EQ(validateMesh(m), "");
  EXPECT_EQ(m.points.size(), 24u * 7);
  const Vec3 axis = (p1 - p0).normalized();
  for (const auto& t : m.cells) {
    const Vec3 c = (m.points[t[0]] + m.points[t[1]] + m.points[t[2]]) / 3.0;
    const Vec3 n = (m.points[t[1]] - m.points[t[0]]).cross(m.points[t[2]] - m.points[t[0]]);
    const Vec3 radial = (c - p0) - (c - p0).dot(axis) * axis;
    EXPECT_GT(n.dot(radial), 0);
  }
  for (const auto& p : m.points) {
    const Vec3 d = p - p0;
    EXPECT_NEAR((d - d.dot(axis) * axis).norm(), 4.0, 1e-12);
  }
}

TEST(Shapes, ClosedShapesEncloseTheirVolumeOutward) {
  const int n = 256;
  const auto tube = makeTube(Vec3(0, 0, 0), Vec3(0, 0, 10), 2.0, n, 3, true);
  // Inscribed polygon area: (n/2) r² sin(2π/n).
  const double polygon = 0.5 * n * 4.0 * std::sin(2 * std::numbers::pi / n);
  EXPECT_NEAR(enclosedVolume(tube), polygon * 10.0, 1e-9);
  const auto sphere = makeSphere(Vec3(1, 2, 3), 5.0, 64, 128);
  EXPECT_EQ(validateMesh(sphere), "");
  EXPECT_NEAR(enclosedVolume(sphere), 4.0 / 3.0 * std::numbers::pi * 125.0, 0.01 * 523.6);
  EXPECT_GT(enclosedVolume(sphere), 0);
}

}  // namespace
}  // namespace arteria
