#include "registration/registration.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <tbb/global_control.h>

#include <algorithm>
#include <numeric>

#include "core/error.hpp"
#include "registration/registration_test_util.hpp"

namespace arteria {
namespace {

using namespace arteria::testing;

// A pair with a known answer: F samples the object f, R(x) = f(x + u(x)) (times an
// optional bias on F, plus optional noise), so the true transform is x + u(x).
struct Pair {
  ImageF reference, floating;
  Field truth;
  Object object;
  double label_threshold = 0.45;
  double object_threshold = 0.2;
};

Pair makePair(const ImageGeometry& rg, const ImageGeometry& fg, const Object& f, const Field& u,
              double bias = 0, double noise = 0) {
  Pair p;
  p.truth = u;
  p.object = f;
  p.reference = sampleObject(rg, [&](const Vec3& x) { return f(x + u(x)); });
  const auto b = smoothBias(fg.indexToPhysical(Vec3(fg.size[0], fg.size[1], fg.size[2]) / 2.0),
                            40.0, bias);
  p.floating = sampleObject(fg, [&](const Vec3& y) { return f(y) * b(y); });
  if (noise > 0) {
    addRicianNoise(p.reference, noise, 1);
    addRicianNoise(p.floating, noise, 2);
  }
  return p;
}

struct Accuracy {
  double mean = 0, p95 = 0, max = 0, dice = 0, min_det = 0;
};

Accuracy evaluate(const Pair& p, const ControlGridTransform& t) {
  const ImageGeometry& g = p.reference.geometry;
  std::vector<double> errors;
  ImageF f_label = sampleObject(p.floating.geometry, [&](const Vec3& y) {
    return p.object(y) > p.label_threshold ? 1.0 : 0.0;
  });
  const ImageF warped = warpImage(f_label, t, g);
  std::size_t both = 0, a = 0, b = 0;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const Vec3 x = g.indexToPhysical(Vec3(i, j, k));
        const Vec3 ux = p.truth(x);
        const double fx = p.object(x + ux);
        if (fx > p.object_threshold) errors.push_back((t.displacementAt(x) - ux).norm());
        const bool in_r = fx > p.label_threshold, in_w = warped.at(i, j, k) > 0.5f;
        both += in_r && in_w;
        a += in_r;
        b += in_w;
      }
  Accuracy acc;
  std::sort(errors.begin(), errors.end());
  acc.mean = std::accumulate(errors.begin(), errors.end(), 0.0) / errors.size();
  acc.p95 = errors[static_cast<std::size_t>(0.95 * (errors.size() - 1))];
  acc.max = errors.back();
  acc.dice = 2.0 * both / (a + b);
  const ImageF det = jacobianDeterminant(t.denseField(g));
  acc.min_det = *std::min_element(det.data.begin(), det.data.end());
  return acc;
}

double meanTruthMagnitude(const Pair& p) {
  const ImageGeometry& g = p.reference.geometry;
  double s = 0;
  int n = 0;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const Vec3 x = g.indexToPhysical(Vec3(i, j, k));
        if (p.object(x + p.truth(x)) > p.object_threshold) {
          s += p.truth(x).norm();
          ++n;
        }
      }
  return s / n;
}

void print(const char* name, const Accuracy& a, const RegistrationSummary& s) {
  std::printf("%-28s EPE mean %.3f p95 %.3f max %.3f mm, Dice %.4f, min detJ %.3f, %.2f s\n",
              name, a.mean, a.p95, a.max, a.dice, a.min_det, s.time_s);
}

TEST(ControlGridTransform, TrilinearReproducesAffineFieldsOnObliqueGrids) {
  ImageGeometry grid;
  grid.size = {10, 9, 11};
  grid.spacing = Vec3(3.0, 4.0, 2.5);
  grid.origin = Vec3(-5, 2, 7);
  grid.direction = Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  auto t = ControlGridTransform::identity(grid);
  const Mat3 a = (Mat3() << 0.01, -0.02, 0.03, 0.0, 0.02, 0.01, -0.01, 0.0, 0.015).finished();
  const Vec3 b(0.5, -1, 2);
  for (int k = 0; k < 11; ++k)
    for (int j = 0; j < 9; ++j)
      for (int i = 0; i < 10; ++i) {
        const std::size_t n = grid.linearIndex(i, j, k);
        const Vec3 x = grid.indexToPhysical(Vec3(i, j, k));
        t.displacement_mm[n] = a * x + b;
        t.intensity_offset[n] = x.sum();
      }
  const Vec3 p = grid.indexToPhysical(Vec3(1.3, 2.7, 4.1));
  EXPECT_LT((t.displacementAt(p) - (a * p + b)).norm(), 1e-12);
  EXPECT_NEAR(t.intensityOffsetAt(p), p.sum(), 1e-10);
  EXPECT_LT((t.mapPoint(p) - (p + a * p + b)).norm(), 1e-12);
  // The dense field on a finer, differently oriented grid agrees, and det(I + A) is exact.
  ImageGeometry g;
  g.size = {9, 8, 7};
  g.spacing = Vec3(1.1, 0.9, 1.3);
  g.direction = Eigen::AngleAxisd(-0.3, Vec3(0, 1, 1).normalized()).toRotationMatrix();
  g.origin = grid.indexToPhysical(Vec3(4, 4, 4));
  const ImageF field = t.denseField(g);
  const Vec3 q = g.indexToPhysical(Vec3(4, 3, 2));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(field.at(4, 3, 2, c), (a * q + b)[c], 1e-5);
  const ImageF det = jacobianDeterminant(field);
  for (float d : det.data) EXPECT_NEAR(d, (Mat3::Identity() + a).determinant(), 1e-4);
  // Points through the dense field agree with the transform where both are defined.
  const auto mapped = mapPoints({q, g.indexToPhysical(Vec3(2.5, 1.5, 3.25))}, field);
  EXPECT_LT((mapped[0] - t.mapPoint(q)).norm(), 1e-5);
  EXPECT_LT((mapped[1] - t.mapPoint(g.indexToPhysical(Vec3(2.5, 1.5, 3.25)))).norm(), 1e-5);
}

TEST(ControlGridTransform, WarpThroughTransformEqualsWarpThroughDenseField) {
  const ImageGeometry g = cubeGeometry(12, 2.0);
  const ImageF img = sampleObject(g, blobPhantom(Vec3::Zero(), 9));
  auto t = ControlGridTransform::identity(cubeGeometry(4, 7.0));
  for (std::size_t n = 0; n < t.displacement_mm.size(); ++n)
    t.displacement_mm[n] = Vec3(std::sin(n * 0.7), std::cos(n * 0.3), 0.5);
  const ImageF a = warpImage(img, t, g);
  const ImageF b = warpImage(img, t.denseField(g));
  EXPECT_EQ(a.data, b.data);
}

TEST(RegistrationOptions, ValidateNamesTheProblem) {
  RegistrationOptions o;
  EXPECT_EQ(o.validate(), "");
  o.lambda = -1;
  EXPECT_NE(o.validate().find("lambda"), std::string::npos);
  o = {};
  o.grid_final = 0;
  EXPECT_NE(o.validate().find("grid_final"), std::string::npos);
  o = {};
  o.max_iterations = 0;
  EXPECT_FALSE(o.validate().empty());
}

TEST(Registration, RejectsBadInput) {
  const ImageGeometry g = cubeGeometry(16, 1.0);
  const ImageF r = sampleObject(g, blobPhantom(Vec3::Zero(), 6));
  ImageGeometry g2 = g;
  g2.dimension = 2;
  g2.size[2] = 1;
  EXPECT_THROW(registerImages(r, sampleObject(g2, blobPhantom(Vec3::Zero(), 6))), InvalidInput);
  ImageF nan = r;
  nan.data[100] = std::nanf("");
  EXPECT_THROW(registerImages(r, nan), InvalidInput);
  LabelImage empty(g, 1, 0);
  EXPECT_THROW(registerImages(r, r, {}, {&empty, nullptr}), InvalidInput);
  EXPECT_THROW(registerImages(r, r, {}, {nullptr, &empty}), InvalidInput);
  ImageF far = r;
  far.geometry.origin += Vec3(500, 0, 0);
  EXPECT_THROW(registerImages(r, far), InvalidInput);
  RegistrationOptions bad;
  bad.lambda = 0;
  EXPECT_THROW(registerImages(r, r, bad), InvalidOption);
}

// F = R + a constant that only a shift far larger than the field of view explains (a
// linear ramp, no intensity dimension): the first Gauss-Newton step maps every reference
// voxel out of F. That used to end as "converged" with an empty overlap.
TEST(Registration, EmptiedOverlapIsFlaggedNotConverged) {
  const ImageGeometry g = cubeGeometry(24, 1.0);
  const ImageF r = sampleObject(g, [](const Vec3& p) { return 0.01 * p[0]; });
  ImageF f = r;
  for (float& v : f.data) v += 2.0f;  // ≙ a 200 mm shift along x; the image is 24 mm wide
  RegistrationOptions o;
  o.intensity = false;
  const auto res = registerImages(r, f, o);
  EXPECT_TRUE(res.summary.overlap_lost);
  EXPECT_GE(res.summary.overlap_lost_level, 0);
  EXPECT_FALSE(res.summary.converged);
  EXPECT_EQ(res.summary.overlap_fraction, 0.0);
  EXPECT_NE(res.summary.briefReport().find("warning: the overlap became empty"), std::string::npos);
  for (const auto& level : res.summary.levels) EXPECT_FALSE(level.converged);
  std::printf("%s\n", res.summary.briefReport().c_str());
  // The ordinary case still converges and keeps its overlap.
  const auto same = registerImages(r, r, o);
  EXPECT_FALSE(same.summary.overlap_lost);
}

TEST(Registration, IdenticalImagesGiveTheIdentity) {
  const ImageGeometry g = cubeGeometry(24, 1.5);
  const ImageF r = sampleObject(g, blobPhantom(Vec3::Zero(), 14));
  const auto res = registerImages(r, r);
  double worst = 0;
  for (const Vec3& u : res.transform.displacement_mm) worst = std::max(worst, u.norm());
  EXPECT_LT(worst, 1e-6);
  EXPECT_TRUE(res.summary.converged);
}

TEST(Registration, RecoversSmoothFieldOnBlobs) {
  const ImageGeometry g = cubeGeometry(40, 1.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 22), smoothField(Vec3::Zero(), 60, 4.0));
  const auto res = registerImages(p.reference, p.floating);
  const Accuracy acc = evaluate(p, res.transform);
  print("blobs 40^3, 4 mm", acc, res.summary);
  std::printf("%s\n", res.summary.briefReport().c_str());
  EXPECT_GT(meanTruthMagnitude(p), 1.5);
  EXPECT_LT(acc.mean, 0.3);
  EXPECT_LT(acc.p95, 0.6);
  EXPECT_GT(acc.dice, 0.9);
  EXPECT_GT(acc.min_det, 0.0);
  EXPECT_LT(res.summary.final_rms_residual, 0.2 * res.summary.initial_rms_residual);
}

// Chord steps (reuse_system_voxels) keep TᵀT but recompute Tᵀr exactly, so they must land
// where full Gauss-Newton steps land; a wrong right-hand side alone would not.
TEST(Registration, ChordStepsReachTheSameField) {
  const ImageGeometry g = cubeGeometry(32, 1.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 18), smoothField(Vec3::Zero(), 48, 3.0));
  RegistrationOptions full, chord;
  full.reuse_system_voxels = 0;
  full.objective_tolerance = chord.objective_tolerance = 0;  // run each level to its end
  full.tolerance_mm = chord.tolerance_mm = 1e-3;
  const auto a = registerImages(p.reference, p.floating, full);
  const auto b = registerImages(p.reference, p.floating, chord);
  int reused = 0;
  for (const auto& l : a.summary.levels) EXPECT_EQ(l.reused_systems, 0);
  for (const auto& l : b.summary.levels) reused += l.reused_systems;
  EXPECT_GT(reused, 0);
  double worst = 0;
  for (std::size_t n = 0; n < a.transform.displacement_mm.size(); ++n)
    worst = std::max(worst, (a.transform.displacement_mm[n] - b.transform.displacement_mm[n]).norm());
  std::printf("chord steps: %d reused, largest node difference %.4f mm\n", reused, worst);
  EXPECT_LT(worst, 0.02);
  EXPECT_LT(evaluate(p, b.transform).mean, 1.05 * evaluate(p, a.transform).mean + 0.005);
}

TEST(Registration, IntensityDimensionAbsorbsBiasOnTube) {
  const ImageGeometry g = cubeGeometry(40, 1.0);
  const Pair p = makePair(g, g, tubePhantom(Vec3::Zero(), 9.0),
                          smoothField(Vec3::Zero(), 40, 2.5), 0.3, 0.01);
  RegistrationOptions with, without;
  without.intensity = false;
  const auto a = registerImages(p.reference, p.floating, with);
  const auto b = registerImages(p.reference, p.floating, without);
  const Accuracy ea = evaluate(p, a.transform), eb = evaluate(p, b.transform);
  print("tube bias+noise, intensity", ea, a.summary);
  print("tube bias+noise, no intens.", eb, b.summary);
  EXPECT_LT(ea.mean, 0.7 * eb.mean);
  EXPECT_LT(ea.mean, 0.75);
  EXPECT_GT(ea.dice, 0.93);
  EXPECT_GT(ea.min_det, 0.0);
  // The recovered correction is the bias's effect: F(T(x)) − R(x) ≈ s(x).
  const ImageF warped = warpImage(p.floating, a.transform, g);
  const ImageF off = a.transform.intensityCorrection(p.reference, warped);
  const ImageSampler inside(p.floating, Interpolation::Linear);
  double err = 0, base = 0;
  for (std::size_t v = 0; v < off.data.size(); ++v) {
    const Vec3 x = g.indexToPhysical(Vec3(v % 40, (v / 40) % 40, v / 1600));
    if (!inside.inside(a.transform.mapPoint(x))) continue;
    err += std::pow(warped.data[v] - p.reference.data[v] - off.data[v], 2);
    base += std::pow(warped.data[v] - p.reference.data[v], 2);
  }
  EXPECT_LT(err, 0.5 * base);
}

// The bench's situation at a unit-test size: the same object in both images, F with a
// ±30% multiplicative bias. A gain follows the bias across the blobs' edges, an offset
// cannot (m·b − m is edge-shaped), so the offset's leftover residual becomes false motion.
TEST(Registration, GainModelFollowsMultiplicativeBias) {
  const ImageGeometry g = cubeGeometry(40, 1.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 22), smoothField(Vec3::Zero(), 60, 4.0),
                          0.3, 0.01);
  RegistrationOptions gain, offset;
  gain.intensity_model = IntensityModel::Gain;
  const auto a = registerImages(p.reference, p.floating, gain);
  const auto b = registerImages(p.reference, p.floating, offset);
  const Accuracy ea = evaluate(p, a.transform), eb = evaluate(p, b.transform);
  print("blobs bias+noise, gain", ea, a.summary);
  print("blobs bias+noise, offset", eb, b.summary);
  EXPECT_EQ(a.transform.intensity_model, IntensityModel::Gain);
  EXPECT_LT(ea.mean, 0.22);
  EXPECT_LT(ea.mean, 0.7 * eb.mean);
  EXPECT_GT(ea.min_det, 0.0);
  // The stalled-objective rule ends the levels long before max_iterations.
  EXPECT_TRUE(a.summary.converged);
  for (const auto& l : a.summary.levels) EXPECT_LT(l.iterations, gain.max_iterations);
  // F(T(x)) − R(x) ≈ G·(R + F(T))/2: the correction explains most of the bias.
  const ImageF warped = warpImage(p.floating, a.transform, g);
  const ImageF off = a.transform.intensityCorrection(p.reference, warped);
  double err = 0, base = 0;
  for (std::size_t v = 0; v < off.data.size(); ++v) {
    err += std::pow(warped.data[v] - p.reference.data[v] - off.data[v], 2);
    base += std::pow(warped.data[v] - p.reference.data[v], 2);
  }
  std::printf("unexplained F(T) - R: %.3f of its energy\n", err / base);
  EXPECT_LT(err, 0.4 * base);
}

TEST(Registration, NoiseWithoutBias) {
  const ImageGeometry g = cubeGeometry(36, 1.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 20),
                          smoothField(Vec3::Zero(), 54, 3.0), 0.0, 0.02);
  const auto res = registerImages(p.reference, p.floating);
  const Accuracy acc = evaluate(p, res.transform);
  print("blobs noise", acc, res.summary);
  EXPECT_LT(acc.mean, 0.35);
  EXPECT_GT(acc.dice, 0.93);
  EXPECT_GT(acc.min_det, 0.0);
}

TEST(Registration, TranslationOnObliqueAnisotropicGridHasTheRightSignAndFrame) {
  ImageGeometry rg;
  rg.size = {36, 30, 20};
  rg.spacing = Vec3(1.2, 1.0, 2.0);
  rg.direction = Eigen::AngleAxisd(0.5, Vec3(1, -1, 2).normalized()).toRotationMatrix();
  rg.origin = Vec3(10, -20, 5);
  ImageGeometry fg = rg;  // F on another oblique grid
  fg.direction = Eigen::AngleAxisd(-0.2, Vec3(0, 1, 0)).toRotationMatrix() * rg.direction;
  fg.spacing = Vec3(1.0, 1.1, 1.6);
  fg.size = {44, 32, 26};
  const Vec3 centre = rg.indexToPhysical(Vec3(17.5, 14.5, 9.5));
  fg.origin = centre - fg.indexToPhysicalMatrix() * Vec3(21.5, 15.5, 12.5);
  const Vec3 shift(2.0, -1.5, 1.0);  // LPS mm: R(x) = F(x + shift)
  const Pair p = makePair(rg, fg, blobPhantom(centre, 16), [&](const Vec3&) -> Vec3 { return shift; });
  const auto res = registerImages(p.reference, p.floating);
  const Accuracy acc = evaluate(p, res.transform);
  print("oblique translation", acc, res.summary);
  const Vec3 u = res.transform.displacementAt(centre);
  EXPECT_LT((u - shift).norm(), 0.1) << u.transpose();
  EXPECT_LT(acc.mean, 0.15);
}

TEST(Registration, TwoDimensionalImages) {
  ImageGeometry g;
  g.dimension = 2;
  g.size = {64, 56, 1};
  g.spacing = Vec3(1.0, 1.2, 5.0);
  g.direction = Eigen::AngleAxisd(0.3, Vec3(0, 0, 1)).toRotationMatrix();
  g.origin = Vec3(-30, -30, 0);
  const Vec3 centre = g.indexToPhysical(Vec3(31.5, 27.5, 0));
  const Field in_plane = [&](const Vec3& x) -> Vec3 {
    const Vec3 d = g.direction.transpose() * (x - centre);
    return Vec3(g.direction * Vec3(2.5 * std::sin(d[1] / 12), -2.0 * std::cos(d[0] / 15), 0));
  };
  Pair p = makePair(g, g, blobPhantom(centre, 26), in_plane);
  const auto res = registerImages(p.reference, p.floating);
  const Accuracy acc = evaluate(p, res.transform);
  print("2D", acc, res.summary);
  EXPECT_EQ(res.transform.grid.size[2], 1);
  EXPECT_LT(acc.mean, 0.5);
  EXPECT_GT(acc.min_det, 0.0);
}

TEST(Registration, BitIdenticalAtAnyThreadCount) {
  const ImageGeometry g = cubeGeometry(28, 1.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 16),
                          smoothField(Vec3::Zero(), 40, 2.0), 0.2, 0.01);
  for (const IntensityModel model : {IntensityModel::Offset, IntensityModel::Gain}) {
    RegistrationOptions o;
    o.direct_max_unknowns = 1000;  // exercise both CHOLMOD and PCG levels
    o.intensity_model = model;
    RegistrationResult one, many;
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      one = registerImages(p.reference, p.floating, o);
    }
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 4);
      many = registerImages(p.reference, p.floating, o);
    }
    ASSERT_EQ(one.transform.displacement_mm.size(), many.transform.displacement_mm.size());
    for (std::size_t n = 0; n < one.transform.displacement_mm.size(); ++n) {
      ASSERT_EQ(one.transform.displacement_mm[n], many.transform.displacement_mm[n]) << n;
      ASSERT_EQ(one.transform.intensity_offset[n], many.transform.intensity_offset[n]) << n;
    }
  }
}

TEST(Registration, CholmodAndPcgAgree) {
  const ImageGeometry g = cubeGeometry(16, 2.5);
  const Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 16), smoothField(Vec3::Zero(), 40, 2.0));
  RegistrationOptions direct, iterative;
  direct.solver = LinearSolver::Cholmod;
  iterative.solver = LinearSolver::Pcg;
  iterative.pcg_max_iterations = 200;
  iterative.pcg_relative_tolerance = 1e-8;
  const auto a = registerImages(p.reference, p.floating, direct);
  const auto b = registerImages(p.reference, p.floating, iterative);
  EXPECT_EQ(a.summary.levels.back().solver, "cholmod");
  EXPECT_EQ(b.summary.levels.back().solver, "pcg");
  double worst = 0;
  for (std::size_t n = 0; n < a.transform.displacement_mm.size(); ++n)
    worst = std::max(worst, (a.transform.displacement_mm[n] - b.transform.displacement_mm[n]).norm());
  EXPECT_LT(worst, 0.03);
}

TEST(Registration, ReferenceMaskIgnoresAnArtefact) {
  const ImageGeometry g = cubeGeometry(32, 1.5);
  Pair p = makePair(g, g, blobPhantom(Vec3::Zero(), 18), smoothField(Vec3::Zero(), 48, 2.5));
  // A bright artefact in R that F does not have, where the object is not.
  LabelImage mask(g, 1, 1);
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) {
        p.reference.at(i, j, k) += 0.8f * ((i / 4 + j / 4) % 2);
        mask.at(i, j, k) = 0;
      }
  const auto masked = registerImages(p.reference, p.floating, {}, {&mask, nullptr});
  const auto plain = registerImages(p.reference, p.floating);
  const Accuracy am = evaluate(p, masked.transform), ap = evaluate(p, plain.transform);
  print("masked artefact", am, masked.summary);
  print("unmasked artefact", ap, plain.summary);
  EXPECT_LT(am.mean, ap.mean);
  EXPECT_LT(masked.summary.overlap_fraction, 0.8);
}

TEST(Registration, SeriesFollowsProgressiveMotionFromNeighbours) {
  const ImageGeometry g = cubeGeometry(28, 1.5);
  const Object f = tubePhantom(Vec3::Zero(), 7.0);
  ImageSeries series;
  std::vector<Field> truth;
  for (int t = 0; t < 4; ++t) {
    // Frame t shows the object moved by a growing field: frame_t(y) = f(y - v_t(y)) ≈
    // so that T_t(x) = x + v_t(x) maps frame 0 onto frame t.
    const double amp = 0.8 * t;
    const Field v = [=](const Vec3& x) -> Vec3 {
      return Vec3(amp * std::cos(x[2] / 20), 0.5 * amp * std::sin(x[0] / 15), 0.0);
    };
    truth.push_back(v);
    // R = frame 0 = f; frame t sampled as f(T_t^{-1}(y)), by fixed-point inversion.
    series.frames.push_back(sampleObject(g, [&](const Vec3& y) {
      Vec3 x = y;
      for (int it = 0; it < 30; ++it) x = y - v(x);
      return f(x);
    }));
    series.time_s.push_back(0.1 * t);
  }
  const auto res = registerSeries(series, 0);
  ASSERT_EQ(res.transforms.size(), 4u);
  for (int t = 1; t < 4; ++t) {
    double worst = 0, sum = 0;
    int n = 0;
    for (int k = 4; k < 24; k += 3)
      for (int j = 4; j < 24; j += 3)
        for (int i = 4; i < 24; i += 3) {
          const Vec3 x = g.indexToPhysical(Vec3(i, j, k));
          if (std::abs(x.head<2>().norm() - 8) > 2.5) continue;  // near the wall
          const double e = (res.transforms[t].displacementAt(x) - truth[t](x)).norm();
          worst = std::max(worst, e);
          sum += e;
          ++n;
        }
    std::printf("series frame %d: wall EPE mean %.3f max %.3f mm\n", t, sum / n, worst);
    EXPECT_LT(sum / n, 0.45) << t;
  }
  EXPECT_EQ(res.transforms[0].displacementAt(Vec3(1, 2, 3)), Vec3::Zero());
}

TEST(Registration, ProgressCanCancel) {
  const ImageGeometry g = cubeGeometry(20, 1.5);
  const ImageF r = sampleObject(g, blobPhantom(Vec3::Zero(), 12));
  int calls = 0;
  EXPECT_THROW(registerImages(r, r, {}, {}, nullptr,
                              [&](double, std::string_view) { return ++calls < 2; }),
               Cancelled);
}

}  // namespace
}  // namespace arteria
