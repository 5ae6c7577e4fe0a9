#include "segmentation/surface_refine.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.hpp"
#include "segmentation/cylinder_template.hpp"
#include "segmentation/test_grid.hpp"

namespace arteria::segmentation {
namespace {

// A hollow tube along z, oblique to nothing (the hard case: normals along the grid axes),
// drawn with fine partial volume so that the truth is the radius to a few microns.
ImageF tubeImage(double radius_mm, double wall_mm, double noise_sigma, unsigned seed) {
  const ImageGeometry g = testing::centredGrid({32, 32, 12}, Vec3(1.5, 1.5, 3.0));
  TissueIntensities tissue;
  tissue.lumen = 1.0, tissue.wall = 0.1, tissue.bath = 0.8;
  TemplateOptions draw;
  draw.wall_mm = wall_mm;
  draw.supersampling = 12;
  ImageF image = makeCylinderImage(g, {Vec3(0, 0, -20), Vec3(0, 0, 20), radius_mm}, tissue, draw);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_sigma);
  if (noise_sigma > 0)
    for (float& v : image.data) v = static_cast<float>(v + noise(rng));
  return image;
}

// The lumen mesh of radius r0 with a ripple of `ripple_mm` around and along it.
TriangleMesh startMesh(double r0, double ripple_mm) {
  TriangleMesh m = makeCylinderMesh({Vec3(0, 0, -12), Vec3(0, 0, 12), r0});
  for (Vec3& p : m.points) {
    const double theta = std::atan2(p.y(), p.x());
    const double r = r0 + ripple_mm * std::sin(3 * theta) * std::cos(p.z() / 4.0);
    p.x() = r * std::cos(theta), p.y() = r * std::sin(theta);
  }
  return m;
}

double meanRadialError(const std::vector<Vec3>& points, double radius_mm) {
  double e = 0;
  for (const Vec3& p : points) e += std::abs(std::hypot(p.x(), p.y()) - radius_mm);
  return e / static_cast<double>(points.size());
}

TEST(RefineSurface, PlacesTheLumenEdgeToAFewHundredthsOfAVoxel) {
  const double R = 8.3;
  const ImageF image = tubeImage(R, 1.0, 0.0, 1);
  const TriangleMesh mesh = startMesh(R + 0.6, 0.3);
  ASSERT_GT(meanRadialError(mesh.points, R), 0.5);  // the start is well off
  SurfaceRefineSummary summary;
  const std::vector<Vec3> out = refineSurface(image, mesh, {}, &summary);
  EXPECT_LT(meanRadialError(out, R), 0.03);  // with 1.5 mm voxels
  EXPECT_EQ(summary.vertices_fitted, summary.vertices);
  EXPECT_LT(summary.mean_signed_offset_mm, -0.4);
}

TEST(RefineSurface, NoiseAndAThickDarkBandOutsideTheWall) {
  // SNR 25 against the lumen, and a 3 mm dark band where the model's wall is 1 mm (the
  // phantom's collar): the band's width is fitted, so its far edge does not pull the lumen
  // edge.
  const double R = 7.7;
  const ImageF image = tubeImage(R, 3.0, 0.04, 2);
  const TriangleMesh mesh = startMesh(R - 0.5, 0.2);
  const std::vector<Vec3> out = refineSurface(image, mesh);
  EXPECT_LT(meanRadialError(out, R), 0.1);  // measured 0.081 mm
}

TEST(RefineSurface, OptionsAreChecked) {
  SurfaceRefineOptions o;
  EXPECT_TRUE(o.validate().empty());
  o.patch_mm = 0;
  EXPECT_FALSE(o.validate().empty());
  const ImageF image = tubeImage(8, 1, 0, 4);
  EXPECT_THROW(refineSurface(image, startMesh(8, 0), o), InvalidOption);
}

}  // namespace
}  // namespace arteria::segmentation
