#include "segmentation/cylinder_template.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <set>

#include "core/error.hpp"
#include "segmentation/surface_check.hpp"
#include "segmentation/test_grid.hpp"

namespace arteria::segmentation {
namespace {

TEST(Cylinder, ParsesSevenNumbersAndRejectsOthers) {
  const Cylinder c = Cylinder::parse("1,2,3,4,5,6,9.25");
  EXPECT_EQ(c.start_mm, Vec3(1, 2, 3));
  EXPECT_EQ(c.end_mm, Vec3(4, 5, 6));
  EXPECT_DOUBLE_EQ(c.radius_mm, 9.25);
  EXPECT_THROW(Cylinder::parse("1,2,3,4,5,6"), InvalidOption);
  EXPECT_THROW(Cylinder::parse("1,2,3,4,5,6,x"), InvalidOption);
  EXPECT_THROW(Cylinder::parse("1,2,3,1,2,3,4"), InvalidOption);
  EXPECT_THROW(Cylinder::parse("0,0,0,0,0,1,-1"), InvalidOption);
}

TEST(Cylinder, OutsideTheImageIsRefused) {
  const ImageGeometry g = testing::centredGrid({40, 40, 20}, Vec3(1.5, 1.5, 3.0));  // ±29.25, ±28.5 mm
  EXPECT_NO_THROW(requireCylinderInside({Vec3(0, 0, -25), Vec3(0, 0, 25), 9}, g, "c"));
  EXPECT_THROW(requireCylinderInside({Vec3(0, 0, -25), Vec3(0, 0, 45), 9}, g, "c"), InvalidInput);
  EXPECT_THROW(requireCylinderInside({Vec3(25, 0, -25), Vec3(25, 0, 25), 9}, g, "c"), InvalidInput);
}

TEST(CylinderMesh, NodesOnTheRadiusNormalsOutwardManifold) {
  const Cylinder c{Vec3(1, -2, -20), Vec3(3, 1, 25), 9.25};
  const TriangleMesh mesh = makeCylinderMesh(c, {1.5, false});
  EXPECT_EQ(checkManifoldSurface(mesh), "");
  for (const Vec3& p : mesh.points) EXPECT_NEAR(c.radial_mm(p), 9.25, 1e-9);
  for (const auto& t : mesh.cells) {
    const Vec3 a = mesh.points[t[0]], b = mesh.points[t[1]], d = mesh.points[t[2]];
    const Vec3 normal = (b - a).cross(d - a);
    const Vec3 centre = (a + b + d) / 3;
    const Vec3 on_axis = c.start_mm + c.axial_mm(centre) * c.axis();
    EXPECT_GT(normal.dot(centre - on_axis), 0);
  }
  // Edge lengths close to the target.
  const auto& t = mesh.cells[0];
  EXPECT_NEAR((mesh.points[t[0]] - mesh.points[t[1]]).norm(), 1.5, 0.1);
  EXPECT_NEAR((mesh.points[t[0]] - mesh.points[t[2]]).norm(), 1.5, 0.1);
}

TEST(CylinderMesh, CappedMeshEnclosesThePrismVolume) {
  const Cylinder c{Vec3(0, 0, 0), Vec3(0, 0, 30), 5};
  const TriangleMesh mesh = makeCylinderMesh(c, {1.0, true});
  EXPECT_EQ(checkManifoldSurface(mesh), "");
  // Closed: every edge is shared by two triangles, so V - E + F = 2.
  std::set<std::pair<int, int>> edges;
  for (const auto& tri : mesh.cells)
    for (int a = 0; a < 3; ++a) edges.insert(std::minmax(tri[a], tri[(a + 1) % 3]));
  EXPECT_EQ(static_cast<long>(mesh.points.size()) - static_cast<long>(edges.size()) +
                static_cast<long>(mesh.cells.size()),
            2);
  // Divergence theorem against the inscribed polygonal prism: n/2 R^2 sin(2 pi / n) L.
  double volume = 0;
  for (const auto& tri : mesh.cells)
    volume += mesh.points[tri[0]].dot(mesh.points[tri[1]].cross(mesh.points[tri[2]])) / 6;
  const double n = std::lround(2 * std::numbers::pi * 5 / 1.0);
  EXPECT_NEAR(volume, n / 2 * 25 * std::sin(2 * std::numbers::pi / n) * 30, 1e-9);
}

// Partial volume: the lumen-only image integrates to the lumen's volume in the field.
TEST(CylinderImage, PartialVolumeIntegratesToTheAnalyticArea) {
  const ImageGeometry g = testing::centredGrid({40, 40, 10}, Vec3(1.5, 1.5, 3.0));
  const Cylinder c{Vec3(0.3, -0.4, -10), Vec3(0.3, -0.4, 10), 9.25};
  const double field_length = 10 * 3.0;
  const ImageF lumen = makeCylinderImage(g, c, {1, 0, 0}, {1.0, 4.0, 8});
  const ImageF wall = makeCylinderImage(g, c, {0, 1, 0}, {1.0, 4.0, 8});
  double sum_lumen = 0, sum_wall = 0;
  for (float v : lumen.data) sum_lumen += v;
  for (float v : wall.data) sum_wall += v;
  const double voxel = 1.5 * 1.5 * 3.0;
  const double pi = std::numbers::pi;
  EXPECT_NEAR(sum_lumen * voxel / field_length, pi * 9.25 * 9.25, 0.002 * pi * 9.25 * 9.25);
  EXPECT_NEAR(sum_wall * voxel / field_length, pi * (10.25 * 10.25 - 9.25 * 9.25),
              0.01 * pi * (10.25 * 10.25 - 9.25 * 9.25));
}

TEST(CylinderImage, ObliqueAxisKeepsTheCrossSectionArea) {
  ImageGeometry g = testing::centredGrid({48, 48, 48}, Vec3(1.0, 1.0, 1.0));
  const Vec3 axis = Vec3(1, 1, 2).normalized();
  const Cylinder c{-10 * axis, 10 * axis, 5.0};
  const ImageF lumen = makeCylinderImage(g, c, {1, 0, 0}, {1.0, 4.0, 4});
  // Sum over the slab 0 <= t <= 20 (voxel centres), against pi R^2 * 20 with a slab-edge error.
  double sum = 0;
  for (int k = 0; k < 48; ++k)
    for (int j = 0; j < 48; ++j)
      for (int i = 0; i < 48; ++i) {
        const double t = c.axial_mm(g.indexToPhysical(Vec3(i, j, k)));
        if (t >= 0 && t < 20) sum += lumen.at(i, j, k);
      }
  EXPECT_NEAR(sum, std::numbers::pi * 25 * 20, 0.03 * std::numbers::pi * 25 * 20);
}

TEST(TissueIntensities, RecoveredFromAFinerNoisyRendering) {
  const ImageGeometry g = testing::centredGrid({48, 48, 12}, Vec3(1.5, 1.5, 3.0));
  const Cylinder c{Vec3(0.4, 0.2, -15), Vec3(0.4, 0.2, 15), 9.25};
  ImageF image = makeCylinderImage(g, c, {1.0, 0.1, 0.8}, {1.0, 4.0, 12});
  // Deterministic zero-mean perturbation, ±0.02.
  for (std::size_t v = 0; v < image.data.size(); ++v)
    image.data[v] += 0.02f * static_cast<float>(std::sin(0.7 * v) * std::cos(1.3 * v));
  const TissueIntensities est = estimateTissueIntensities(image, c, {1.0, 4.0, 4});
  EXPECT_NEAR(est.lumen, 1.0, 0.01);
  EXPECT_NEAR(est.bath, 0.8, 0.01);
  EXPECT_NEAR(est.wall, 0.1, 0.05);
  EXPECT_GT(est.wall_voxels, 100u);
}

}  // namespace
}  // namespace arteria::segmentation
