#include "registration/pyramid.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cstring>
#include <random>

#include "core/error.hpp"

namespace arteria::registration_detail {
namespace {

ImageF randomImage(const std::array<int, 3>& size, const Vec3& spacing, int dimension) {
  ImageGeometry g;
  g.size = size;
  g.spacing = spacing;
  g.dimension = dimension;
  ImageF im(g);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  for (float& v : im.data) v = noise(rng);
  im.data[3] = -0.0f;  // a signed zero survives unsmoothed axes
  return im;
}

// Every sampled voxel equals gaussianSmooth's, bit for bit (the registration's outputs
// depend on it).
void expectSamplesOfGaussianSmooth(const ImageF& im, double sigma, const std::array<int, 3>& f) {
  const ImageF full = gaussianSmooth(im, sigma);
  const ImageF s = smoothedSamples(im, sigma, f);
  for (int a = 0; a < 3; ++a) {
    ASSERT_EQ(s.geometry.size[a], (im.geometry.size[a] - 1) / f[a] + 1);
    EXPECT_EQ(s.geometry.spacing[a], im.geometry.spacing[a] * f[a]);
  }
  for (int k = 0; k < s.geometry.size[2]; ++k)
    for (int j = 0; j < s.geometry.size[1]; ++j)
      for (int i = 0; i < s.geometry.size[0]; ++i) {
        const float a = s.at(i, j, k), b = full.at(i * f[0], j * f[1], k * f[2]);
        ASSERT_EQ(std::memcmp(&a, &b, sizeof a), 0)
            << "sigma " << sigma << " factor " << f[0] << f[1] << f[2] << " at " << i << ","
            << j << "," << k << ": " << a << " vs " << b;
      }
}

TEST(PyramidSmoothing, SamplesEqualGaussianSmoothBitForBit) {
  const ImageF iso = randomImage({23, 18, 13}, Vec3(1, 1, 1), 3);
  const ImageF aniso = randomImage({21, 16, 11}, Vec3(0.8, 1.5, 1.0), 3);
  for (const ImageF* im : {&iso, &aniso})
    for (double sigma : {0.0, 0.0004, 0.7, 2.0, 4.0, 9.0})  // 9 mm: taps reflect twice
      for (const std::array<int, 3>& f :
           {std::array<int, 3>{1, 1, 1}, {2, 2, 2}, {4, 4, 4}, {1, 3, 2}, {5, 1, 4}})
        expectSamplesOfGaussianSmooth(*im, sigma, f);
}

TEST(PyramidSmoothing, TwoDimensionalImages) {
  const ImageF im = randomImage({31, 17, 1}, Vec3(1, 1.3, 1), 2);
  for (double sigma : {0.0, 1.0, 4.0})
    for (const std::array<int, 3>& f : {std::array<int, 3>{1, 1, 1}, {2, 2, 1}, {4, 2, 1}})
      expectSamplesOfGaussianSmooth(im, sigma, f);
}

TEST(PyramidSmoothing, BitIdenticalAtAnyThreadCount) {
  const ImageF im = randomImage({40, 33, 29}, Vec3(1, 1, 1), 3);
  ImageF one;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = smoothedSamples(im, 3.0, {2, 2, 2});
  }
  const ImageF many = smoothedSamples(im, 3.0, {2, 2, 2});
  ASSERT_EQ(one.data.size(), many.data.size());
  EXPECT_EQ(std::memcmp(one.data.data(), many.data.data(), one.data.size() * sizeof(float)), 0);
}

TEST(PyramidSmoothing, RejectsNegativeSigmaAndVectorImages) {
  const ImageF im = randomImage({8, 8, 8}, Vec3(1, 1, 1), 3);
  EXPECT_THROW(smoothedSamples(im, -1.0, {1, 1, 1}), InvalidOption);
  ImageF vec(im.geometry, 3);
  EXPECT_THROW(smoothedSamples(vec, 1.0, {1, 1, 1}), InvalidInput);
}

}  // namespace
}  // namespace arteria::registration_detail
