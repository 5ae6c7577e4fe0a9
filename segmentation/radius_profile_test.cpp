#include "segmentation/radius_profile.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace arteria::segmentation {
namespace {

TEST(RadiusProfile, FollowsARadiusThatVariesAlongTheAxisAndInTime) {
  const Cylinder axis{Vec3(0, 0, -20), Vec3(0, 0, 20), 1.0};
  const TriangleMesh mesh = makeCylinderMesh({axis.start_mm, axis.end_mm, 8.0}, {1.0, false});
  SurfaceSeries s;
  s.triangles = mesh.cells;
  for (int f = 0; f < 4; ++f) {
    std::vector<Vec3> points = mesh.points;
    // r(t, f) = 8 + 0.1 f + 0.01 t: radial scaling about the axis.
    for (Vec3& p : points) {
      const double t = p.z() + 20;
      const double r = 8 + 0.1 * f + 0.01 * t;
      p.head<2>() *= r / 8;
    }
    s.points.push_back(points);
    s.time_s.push_back(0.1 * f);
  }
  const RadiusProfile profile = measureRadiusProfile(s, axis, {}, 10.0);
  ASSERT_EQ(profile.bin_centre_mm.size(), 4u);
  for (int f = 0; f < 4; ++f) {
    EXPECT_NEAR(profile.mean_radius_mm[f], 8 + 0.1 * f + 0.01 * 20, 1e-9);
    for (int b = 0; b < 4; ++b)
      EXPECT_NEAR(profile.bin_radius_mm[f][b], 8 + 0.1 * f + 0.01 * profile.bin_centre_mm[b], 0.01);
  }
  for (double a : profile.bin_amplitude_mm) EXPECT_NEAR(a, 0.3, 1e-9);
  // A node subset: only the first ring (t = 0).
  std::vector<int> first_ring;
  for (int n = 0; n < static_cast<int>(mesh.points.size()); ++n)
    if (mesh.point_data.at("ring").values[n] == 0) first_ring.push_back(n);
  EXPECT_NEAR(measureRadiusProfile(s, axis, first_ring).mean_radius_mm[2], 8.2, 1e-9);
}

}  // namespace
}  // namespace arteria::segmentation
