#include "distance/surface_distance.hpp"

#include <gtest/gtest.h>

#include <numeric>

#include "distance/distance_volume.hpp"
#include "distance/test_surfaces.hpp"

namespace arteria {
namespace {

using namespace test_surfaces;

TEST(LumpedVertexAreas, ThirdOfEachTriangleSumsToArea) {
  TriangleMesh tri;
  tri.points = {Vec3(0, 0, 0), Vec3(3, 0, 0), Vec3(0, 4, 0), Vec3(9, 9, 9)};
  tri.cells = {{0, 1, 2}};
  const std::vector<double> a = lumpedVertexAreas(tri);
  EXPECT_DOUBLE_EQ(a[0], 2.0);
  EXPECT_DOUBLE_EQ(a[1], 2.0);
  EXPECT_DOUBLE_EQ(a[2], 2.0);
  EXPECT_EQ(a[3], 0.0);
  // Open tube: lateral area 2 pi R L up to the polygon's perimeter deficit.
  const int segments = 200;
  const std::vector<double> t = lumpedVertexAreas(tube(5, 30, segments, 15));
  const double polygon_perimeter = 2 * segments * 5 * std::sin(std::numbers::pi / segments);
  EXPECT_NEAR(std::accumulate(t.begin(), t.end(), 0.0), polygon_perimeter * 30, 1e-9);
}

TEST(SurfaceDistances, ConcentricTubesAndVolumeFastPath) {
  // Model wall A inside the segmented surface B by 0.5 mm: distances -0.5 (inside, against
  // B's outward normals), uniformly weighted.
  const TriangleMesh b = tube(5.5, 40, 256, 40);
  TriangleMesh a = tube(5.0, 40, 64, 20);
  for (auto& p : a.points) p.z() = 5 + 0.75 * p.z();  // keep A's nodes away from B's rims
  SignedDistanceField target(b);
  const SurfaceDistances r = surfaceDistances(a, target);
  EXPECT_EQ(r.sign, SignRule::Pseudonormal);
  ASSERT_EQ(r.distance.size(), a.points.size());
  const double tol = sagitta(5.5, 256) + 1e-12;
  for (double d : r.distance) EXPECT_NEAR(d, -0.5, tol);
  EXPECT_NEAR(r.rms_mm, 0.5, tol);
  EXPECT_NEAR(r.mean_mm, -0.5, tol);
  EXPECT_NEAR(r.max_abs_mm, 0.5, tol);
  EXPECT_EQ(r.area, lumpedVertexAreas(a));

  // Fast path: trilinear sampling of a 0.25 mm distance volume of B.
  ImageGeometry g;
  g.size = {61, 61, 121};
  g.spacing = Vec3(0.25, 0.25, 0.35);
  g.origin = Vec3(-7.5, -7.5, 0);
  const ImageF volume = signedDistanceVolume(target, g);
  const std::vector<double> sampled = sampleDistanceVolume(volume, a.points);
  for (std::size_t i = 0; i < sampled.size(); ++i) EXPECT_NEAR(sampled[i], r.distance[i], 0.01);
  const std::vector<Vec3> outside{Vec3(100, 0, 0)};
  EXPECT_TRUE(std::isnan(sampleDistanceVolume(volume, outside)[0]));
}

}  // namespace
}  // namespace arteria
