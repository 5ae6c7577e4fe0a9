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

TEST(RefineSurface, SmoothedCarryingMotionRemovesRipplesShorterThanThePatch) {
  // A mesh carried by a trilinear field is rippled on the scale of the control grid; the
  // refinement measures each edge relative to the surface around its vertex and keeps such
  // ripples. Smoothing the carrying motion first (the segmentation does) removes them.
  const double R = 8.3;
  const ImageF image = tubeImage(R, 1.0, 0.0, 1);
  const TriangleMesh from = makeCylinderMesh({Vec3(0, 0, -12), Vec3(0, 0, 12), R + 0.4});
  TriangleMesh carried = from;
  for (Vec3& p : carried.points) {
    const double theta = std::atan2(p.y(), p.x());
    const double r = R + 0.2 + 0.1 * std::cos(2 * M_PI * p.z() / 3.0);
    p.x() = r * std::cos(theta), p.y() = r * std::sin(theta);
  }
  const double as_carried = meanRadialError(refineSurface(image, carried), R);
  TriangleMesh smoothed = carried;
  smoothed.points = smoothMotionOverSurface(from.points, carried.points, 2.0);
  const double with_smoothing = meanRadialError(refineSurface(image, smoothed), R);
  // Measured: 0.106 mm as carried (the 0.1 mm ripple stays), 0.005 mm smoothed first.
  EXPECT_GT(as_carried, 0.05) << "the ripple stays without the smoothing";
  EXPECT_LT(with_smoothing, 0.015);
  EXPECT_LT(with_smoothing, 0.4 * as_carried);
  // A uniform motion passes unchanged; sigma 0 is the identity.
  std::vector<Vec3> shifted = from.points;
  for (Vec3& p : shifted) p += Vec3(0.3, -0.2, 0.1);
  const std::vector<Vec3> same = smoothMotionOverSurface(from.points, shifted, 2.0);
  for (std::size_t v = 0; v < same.size(); ++v) EXPECT_LT((same[v] - shifted[v]).norm(), 1e-12);
  EXPECT_EQ(smoothMotionOverSurface(from.points, carried.points, 0.0), carried.points);
}

// Mean signed radial error (mm) of the refined vertices in |z| <= 8 mm, averaged over
// `seeds` noise draws.
double meanSignedError(double R, double sigma, int seeds, const SurfaceRefineOptions& o) {
  double s = 0;
  int n = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const std::vector<Vec3> out = refineSurface(tubeImage(R, 1.0, sigma, seed), startMesh(R + 0.1, 0.0), o);
    for (const Vec3& p : out)
      if (std::abs(p.z()) <= 8) s += std::hypot(p.x(), p.y()) - R, ++n;
  }
  return s / n;
}

TEST(RefineSurface, NoiseDoesNotBiasTheEdge) {
  // The wall level W is poorly determined per vertex, and a noisy W shifts the edge by an
  // amount that depends on its sub-voxel phase: a false pulsation gain as the wall moves
  // through the voxels. Pooling W's evidence over 12 mm keeps noisy fits (SNR 20, 4 draws)
  // where the noise-free ones are. Measured: |noisy − noise-free| at most 0.0015 mm over
  // R = 9.3 ... 9.7; pooled over 6 mm up to 0.0137 mm (fails).
  double worst = 0;
  for (double R : {9.3, 9.4, 9.5, 9.7}) {
    const SurfaceRefineOptions o;
    worst = std::max(worst, std::abs(meanSignedError(R, 0.05, 4, o) - meanSignedError(R, 0.0, 1, o)));
  }
  EXPECT_LT(worst, 0.006);
}

TEST(RefineSurface, FixedTissueIsKeptAndReported) {
  // The segmentation holds each vertex's band width and wall level at their medians over
  // the frames: given them, the final fits use them, and the summary reports what was used.
  const double R = 8.3;
  const ImageF image = tubeImage(R, 1.0, 0.0, 1);
  const TriangleMesh mesh = startMesh(R + 0.3, 0.0);
  SurfaceRefineSummary free_fit;
  refineSurface(image, mesh, {}, &free_fit);
  ASSERT_EQ(free_fit.tissue.band_mm.size(), mesh.points.size());
  const std::size_t nv = mesh.points.size();
  // The truth (band 1 mm, W 0.1) held: as accurate as the free fit.
  VertexTissue truth{std::vector<double>(nv, 1.0), std::vector<double>(nv, 0.1)};
  EXPECT_LT(meanRadialError(refineSurface(image, mesh, {}, nullptr, &truth), R), 0.03);
  // A width between those searched takes the nearest; NaN leaves a vertex free.
  VertexTissue fixed{std::vector<double>(nv, 1.26), std::vector<double>(nv, 0.1)};
  fixed.band_mm[0] = fixed.wall_level[0] = NAN;
  SurfaceRefineSummary held;
  const std::vector<Vec3> out = refineSurface(image, mesh, {}, &held, &fixed);
  int checked = 0;
  for (std::size_t v = 1; v < nv; ++v) {
    if (!std::isfinite(held.tissue.band_mm[v])) continue;
    EXPECT_NEAR(held.tissue.band_mm[v], 1.25, 1e-9);
    EXPECT_DOUBLE_EQ(held.tissue.wall_level[v], 0.1);
    ++checked;
  }
  EXPECT_GT(checked, static_cast<int>(nv) / 2);
  // Measured: a band held 0.25 mm too wide puts the edge 0.09 mm off: why the frames hold
  // their own median, not a width measured on another image.
  EXPECT_GT(meanRadialError(out, R), 0.05);
  VertexTissue wrong{std::vector<double>(nv - 1, 1.0), std::vector<double>(nv - 1, 0.1)};
  EXPECT_THROW(refineSurface(image, mesh, {}, nullptr, &wrong), InvalidInput);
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

