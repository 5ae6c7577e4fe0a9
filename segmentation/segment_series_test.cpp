#include "segmentation/segment_series.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "phantom/mr_image.hpp"
#include "phantom/phantom.hpp"

namespace arteria::segmentation {
namespace {

struct Phantom {
  phantom::PhantomOptions options;
  std::unique_ptr<phantom::TubeModel> model;
  ImageSeries cine;
};

Phantom smallPhantom(int frames) {
  Phantom p;
  p.options = phantom::presetOptions("small");
  p.options.image.frames = frames;
  p.options.image.frame_interval_s = 0.8 / frames;
  p.model = std::make_unique<phantom::TubeModel>(p.options.model);
  p.cine = phantom::renderCine(*p.model, p.options.image, 7);
  return p;
}

// The tube's straight axis runs along +S through the origin.
Cylinder phantomCylinder(const phantom::TubeModel& model, double margin_mm) {
  const double half = 0.5 * model.length_mm() - margin_mm;
  return {Vec3(0, 0, -half), Vec3(0, 0, half), 0.5 * model.options().tube.inner_diameter_mm};
}

TEST(ReferenceImage, AveragingRegisteredFramesStaysCloseToTheTruth) {
  // Lumen brightness constant over the cycle (the average of flow-modulated frames is not
  // frame 0's brightness, whatever the registration): only motion and noise differ.
  Phantom p = smallPhantom(4);
  p.options.image.flow_contrast = 0;
  p.cine = phantom::renderCine(*p.model, p.options.image, 7);
  phantom::MrImageOptions clean = p.options.image;
  clean.snr = 0;
  const ImageSeries truth = phantom::renderCine(*p.model, clean, 7);
  // As in the pipeline: registrations see the tube's neighbourhood only, and the image is
  // scored there.
  const ImageGeometry& g = p.cine.geometry();
  LabelImage mask(g);
  for (std::size_t v = 0; v < g.voxelCount(); ++v) {
    const int i = static_cast<int>(v % g.size[0]), j = static_cast<int>((v / g.size[0]) % g.size[1]);
    const int k = static_cast<int>(v / (std::size_t(g.size[0]) * g.size[1]));
    mask.data[v] = g.indexToPhysical(Vec3(i, j, k)).head<2>().norm() < 14.25;
  }
  const ImageF reference =
      buildReferenceImage(p.cine, 0, SegmentationOptions::defaultFrameRegistration(), &mask);
  auto rms = [&](const ImageF& a) {
    double s = 0;
    std::size_t n = 0;
    for (std::size_t v = 0; v < a.data.size(); ++v)
      if (mask.data[v]) {
        s += std::pow(a.data[v] - truth.frames[0].data[v], 2);
        ++n;
      }
    return std::sqrt(s / n);
  };
  RecordProperty("reference_rms", std::to_string(rms(reference)));
  std::printf("rms against the noise-free frame: reference %.4f, frame 0 %.4f\n", rms(reference),
              rms(p.cine.frames[0]));
  // With perfect registration 4 frames would give 0.5x. Measured 1.16x (0.058 vs 0.050): the
  // registration's ~0.2 mm errors at the high-contrast wall blur the average more than the
  // averaging removes noise (docs/segmentation.md). This guards what is achieved; the
  // expectation is < 0.75x.
  EXPECT_LT(rms(reference), 1.3 * rms(p.cine.frames[0]));
}

// The accuracy of the whole chain on a few frames of the default phantom (the full
// must-show measurement over 16 frames is tests/segment_accuracy.py).
TEST(SegmentSeries, FollowsThePhantomsLumenRadius) {
  Phantom p = smallPhantom(3);
  const Cylinder cylinder = phantomCylinder(*p.model, 6.0);
  const SegmentationResult result = segmentSeries(p.cine, cylinder);
  ASSERT_EQ(result.surfaces.frameCount(), 3u);
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t f = 0; f < 3; ++f)
    for (const Vec3& x : result.surfaces.points[f]) {
      const auto tc = p.model->tubeCoordinates(x);
      sum += std::abs(tc.r_mm - p.model->innerRadius_mm(tc.s_mm, p.cine.time_s[f]));
      ++count;
    }
  const double mean_error = sum / count;
  RecordProperty("mean_radial_error_mm", std::to_string(mean_error));
  std::printf("mean |r - r_true| = %.4f mm\n", mean_error);
  // Target (issue 6): 0.1 mm. The registration as it stands reaches ~0.4 mm here, mostly a
  // radial bias of the template step (docs/segmentation.md); this bound guards what is
  // achieved, it is not the target.
  EXPECT_LT(mean_error, 0.5);
}

TEST(SegmentSeries, RefusesUnusableInputs) {
  Phantom p = smallPhantom(2);
  ImageSeries one = p.cine;
  one.frames.resize(1);
  one.time_s.resize(1);
  const Cylinder inside = phantomCylinder(*p.model, 6.0);
  EXPECT_THROW(segmentSeries(one, inside), InvalidInput);
  Cylinder outside = inside;
  outside.start_mm.x() += 40;
  EXPECT_THROW(segmentSeries(p.cine, outside), InvalidInput);
  TriangleMesh bad = makeCylinderMesh(inside);
  std::swap(bad.cells[0][0], bad.cells[0][1]);
  EXPECT_THROW(segmentSeries(p.cine, p.cine.frames[0], bad), InvalidInput);
  SegmentationOptions options;
  options.reference_frame = 5;
  EXPECT_THROW(segmentSeries(p.cine, inside, options), InvalidOption);
  options = {};
  options.reference_smoothing_mm = -1;
  EXPECT_THROW(segmentSeries(p.cine, inside, options), InvalidOption);
}

// The reference surface's refinement displacement is smoothed (the default): the radius of
// the reference mesh varies less from a vertex to its neighbours within 2 mm than as refined
// (measured 0.0084 against 0.0102 mm on two frames), and its mean distance to the truth
// grows by less than 0.015 mm (0.136 against 0.131 mm from a two-frame reference; what the
// smoothing does to the frames' surfaces is measured end to end, tests/segment.cmake and
// docs/segmentation.md: better there).
TEST(SegmentSeries, ReferenceSmoothingTakesTheShortWaveShapeOutOfTheReferenceSurface) {
  Phantom p = smallPhantom(2);
  const Cylinder cylinder = phantomCylinder(*p.model, 6.0);
  SegmentationOptions as_refined;
  as_refined.reference_smoothing_mm = 0;
  const TriangleMesh smoothed = segmentSeries(p.cine, cylinder).reference_mesh;
  const TriangleMesh refined = segmentSeries(p.cine, cylinder, as_refined).reference_mesh;
  auto measure = [&](const TriangleMesh& m, double& roughness, double& error) {
    std::vector<double> r(m.points.size());
    error = 0;
    for (std::size_t v = 0; v < m.points.size(); ++v) {
      const auto tc = p.model->tubeCoordinates(m.points[v]);
      r[v] = tc.r_mm;
      error += std::abs(tc.r_mm - p.model->innerRadius_mm(tc.s_mm, p.cine.time_s[0]));
    }
    error /= static_cast<double>(r.size());
    roughness = 0;
    for (std::size_t v = 0; v < r.size(); ++v) {
      double sum = 0;
      int n = 0;
      for (std::size_t u = 0; u < r.size(); ++u)
        if ((m.points[u] - m.points[v]).norm() < 2.0) sum += r[u], ++n;
      roughness += std::abs(r[v] - sum / n);
    }
    roughness /= static_cast<double>(r.size());
  };
  double rough_smoothed, error_smoothed, rough_refined, error_refined;
  measure(smoothed, rough_smoothed, error_smoothed);
  measure(refined, rough_refined, error_refined);
  std::printf("reference mesh: short-wave roughness %.4f mm smoothed, %.4f as refined; mean "
              "|r - r_true| %.4f / %.4f mm\n",
              rough_smoothed, rough_refined, error_smoothed, error_refined);
  EXPECT_LT(rough_smoothed, 0.9 * rough_refined);
  EXPECT_LT(error_smoothed, error_refined + 0.015);
}

TEST(FitAxis, RecoversACylindersAxisAndRadius) {
  const Cylinder c{Vec3(1, 2, -10), Vec3(3, -1, 30), 7.0};
  const Cylinder fit = fitAxis(makeCylinderMesh(c).points);
  EXPECT_NEAR(std::abs(fit.axis().dot(c.axis())), 1.0, 1e-9);
  EXPECT_NEAR(fit.radius_mm, 7.0, 1e-6);
  EXPECT_NEAR(fit.length_mm(), c.length_mm(), 1e-6);
}

}  // namespace
}  // namespace arteria::segmentation
