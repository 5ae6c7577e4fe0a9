#include "core/image.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "core/error.hpp"

namespace arteria {
namespace {

ImageGeometry obliqueGeometry(std::array<int, 3> size) {
  ImageGeometry g;
  g.size = size;
  g.origin = Vec3(-12.5, 30.0, 4.25);
  g.spacing = Vec3(0.9, 1.3, 2.1);
  g.direction = (Eigen::AngleAxisd(0.4, Vec3(1, 2, 3).normalized()) *
                 Eigen::AngleAxisd(-0.2, Vec3::UnitZ()))
                    .toRotationMatrix();
  return g;
}

// A smooth function of physical position (mm).
double smoothField(const Vec3& p) {
  return std::sin(0.11 * p.x()) * std::cos(0.07 * p.y()) + 0.03 * p.z();
}

ImageF sampleFunction(const ImageGeometry& g, double (*f)(const Vec3&)) {
  ImageF im(g);
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i)
        im.at(i, j, k) = static_cast<float>(f(g.indexToPhysical(Vec3(i, j, k))));
  return im;
}

TEST(ImageGeometry, IndexPhysicalRoundTrip) {
  const auto g = obliqueGeometry({20, 15, 10});
  EXPECT_EQ(g.validate(), "");
  const Vec3 index(3.25, -1.5, 7.75);
  const Vec3 p = g.indexToPhysical(index);
  EXPECT_LT((g.physicalToIndex(p) - index).norm(), 1e-12);
  // One voxel along i moves spacing[0] mm along direction column 0.
  const Vec3 step = g.indexToPhysical(index + Vec3::UnitX()) - p;
  EXPECT_NEAR(step.norm(), 0.9, 1e-12);
  EXPECT_LT((step.normalized() - g.direction.col(0)).norm(), 1e-12);
}

TEST(ImageGeometry, ValidateRejectsBadGeometry) {
  ImageGeometry g;
  g.spacing = Vec3(1, 0, 1);
  EXPECT_NE(g.validate(), "");
  g.spacing = Vec3::Ones();
  g.direction(0, 1) = 0.5;
  EXPECT_NE(g.validate(), "");
  g.direction = Mat3::Identity();
  g.origin.x() = std::nan("");
  EXPECT_NE(g.validate(), "");
}

TEST(ImageSampler, LinearIsExactForAffineFunctions) {
  const auto g = obliqueGeometry({12, 10, 8});
  auto affine = [](const Vec3& p) { return 2.0 * p.x() - 0.5 * p.y() + 0.25 * p.z() + 3.0; };
  ImageF im(g);
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 10; ++j)
      for (int i = 0; i < 12; ++i) im.at(i, j, k) = affine(g.indexToPhysical(Vec3(i, j, k)));
  const ImageSampler s(im, Interpolation::Linear);
  for (const Vec3& idx : {Vec3(2.3, 4.7, 1.1), Vec3(10.9, 0.2, 6.5), Vec3(0, 0, 0)}) {
    const Vec3 p = g.indexToPhysical(idx);
    EXPECT_NEAR(s.value(p), affine(p), 2e-4);
  }
}

TEST(ImageSampler, OutsideValueBeyondHalfVoxel) {
  ImageGeometry g;
  g.size = {4, 4, 4};
  ImageF im(g, 1, 5.0f);
  const ImageSampler s(im, Interpolation::Linear, -7.0f);
  EXPECT_EQ(s.value(Vec3(-0.4, 0, 0)), 5.0);  // within the half-voxel margin: edge value
  EXPECT_EQ(s.value(Vec3(-0.6, 0, 0)), -7.0);
  EXPECT_EQ(s.value(Vec3(1, 1, 3.6)), -7.0);
  EXPECT_FALSE(s.inside(Vec3(1, 1, 3.6)));
}

TEST(ImageSampler, NearestPicksClosestVoxel) {
  ImageGeometry g;
  g.size = {3, 1, 1};
  g.dimension = 2;
  ImageF im(g);
  im.data = {1, 2, 3};
  const ImageSampler s(im, Interpolation::Nearest);
  EXPECT_EQ(s.value(Vec3(0.6, 0, 0)), 2.0);
  EXPECT_EQ(s.value(Vec3(1.4, 0, 0)), 2.0);
  EXPECT_EQ(s.value(Vec3(1.6, 0, 0)), 3.0);
}

TEST(ImageSampler, CubicBSplineInterpolatesAndBeatsLinear) {
  const auto g = obliqueGeometry({24, 20, 16});
  const ImageF im = sampleFunction(g, smoothField);
  const ImageSampler cubic(im, Interpolation::CubicBSpline);
  const ImageSampler linear(im, Interpolation::Linear);
  // Passes through the samples.
  for (const Vec3& idx : {Vec3(0, 0, 0), Vec3(5, 7, 3), Vec3(23, 19, 15)})
    EXPECT_NEAR(cubic.valueAtIndex(idx), im.at(idx.x(), idx.y(), idx.z()), 1e-5);
  // Between samples, in the interior, much closer to the function than linear.
  double err_cubic = 0, err_linear = 0;
  for (double t = 0; t < 1; t += 0.05) {
    const Vec3 idx(6.5 + 10 * t, 5.5 + 8 * t, 4.5 + 6 * t);
    const Vec3 p = g.indexToPhysical(idx);
    err_cubic = std::max(err_cubic, std::abs(cubic.value(p) - smoothField(p)));
    err_linear = std::max(err_linear, std::abs(linear.value(p) - smoothField(p)));
  }
  EXPECT_LT(err_cubic, 0.1 * err_linear);
  EXPECT_LT(err_cubic, 1e-3);
}

TEST(ImageSampler, VectorImagesSampleEachComponent) {
  ImageGeometry g;
  g.size = {4, 4, 4};
  ImageF im(g, 3);
  for (std::size_t v = 0; v < im.voxelCount(); ++v) {
    im.data[3 * v] = 1;
    im.data[3 * v + 1] = 2;
    im.data[3 * v + 2] = float(v);
  }
  const ImageSampler s(im, Interpolation::Linear);
  double out[3];
  EXPECT_TRUE(s.values(Vec3(1, 1, 1), out));
  EXPECT_EQ(out[0], 1);
  EXPECT_EQ(out[1], 2);
  EXPECT_EQ(out[2], double(g.linearIndex(1, 1, 1)));
}

TEST(Resample, OntoObliqueGridMatchesFunction) {
  ImageGeometry src;
  src.size = {60, 60, 60};
  src.origin = Vec3(-30, -30, -30);
  const ImageF im = sampleFunction(src, smoothField);
  ImageGeometry dst = obliqueGeometry({20, 20, 12});
  dst.origin = Vec3(-8, -9, -7);
  const ImageF out = resample(im, dst, Interpolation::CubicBSpline);
  double max_err = 0;
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 20; ++j)
      for (int i = 0; i < 20; ++i)
        max_err = std::max(max_err, std::abs(out.at(i, j, k) -
                                             smoothField(dst.indexToPhysical(Vec3(i, j, k)))));
  EXPECT_LT(max_err, 1e-3);
}

TEST(GaussianSmooth, ImpulseHasRequestedVarianceInMillimetres) {
  ImageGeometry g;
  g.size = {41, 41, 41};
  g.spacing = Vec3(0.5, 1.0, 2.0);
  ImageF im(g);
  im.at(20, 20, 20) = 1.0f;
  const double sigma = 3.0;
  const ImageF out = gaussianSmooth(im, sigma);
  double total = 0;
  Vec3 second = Vec3::Zero();
  for (int k = 0; k < 41; ++k)
    for (int j = 0; j < 41; ++j)
      for (int i = 0; i < 41; ++i) {
        const double v = out.at(i, j, k);
        const Vec3 d = (Vec3(i, j, k) - Vec3(20, 20, 20)).cwiseProduct(g.spacing);
        total += v;
        second += v * d.cwiseProduct(d);
      }
  EXPECT_NEAR(total, 1.0, 1e-5);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(std::sqrt(second[a] / total), sigma, 0.02 * sigma);
}

TEST(GaussianSmooth, PreservesConstantsAndRejectsNegativeSigma) {
  ImageGeometry g;
  g.size = {9, 7, 5};
  const ImageF im(g, 1, 4.0f);
  const ImageF out = gaussianSmooth(im, 2.0);
  for (float v : out.data) EXPECT_NEAR(v, 4.0f, 1e-5);
  EXPECT_THROW(gaussianSmooth(im, -1.0), InvalidOption);
}

TEST(Statistics, MaskedAndNan) {
  ImageGeometry g;
  g.size = {5, 1, 1};
  g.dimension = 2;
  ImageF im(g);
  im.data = {1, 2, 3, 4, std::nanf("")};
  auto st = computeStatistics(im);
  EXPECT_EQ(st.count, 4u);
  EXPECT_EQ(st.nan_count, 1u);
  EXPECT_DOUBLE_EQ(st.mean, 2.5);
  EXPECT_DOUBLE_EQ(st.min, 1);
  EXPECT_DOUBLE_EQ(st.max, 4);
  EXPECT_NEAR(st.stddev, std::sqrt(1.25), 1e-12);
  EXPECT_TRUE(hasNonFinite(im));
  LabelImage mask(g);
  mask.data = {0, 1, 1, 0, 0};
  st = computeStatistics(im, &mask);
  EXPECT_EQ(st.count, 2u);
  EXPECT_DOUBLE_EQ(st.mean, 2.5);
  EXPECT_DOUBLE_EQ(st.p50, 3);  // nearest-rank median of {2, 3}
}

}  // namespace
}  // namespace arteria
