// gaussianSmooth / gaussianSmoothSampled against a plain reference convolution (the
// direct per-line loop they replaced), bit for bit, since the registration's outputs
// depend on these bits.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <cstring>
#include <random>

#include "core/error.hpp"
#include "core/image.hpp"

namespace arteria {
namespace {

// The definition, written the slow way: per axis, per line, per output voxel, the taps
// r = −R..R of the normalised kernel (R = ⌈4σ⌉) on the half-sample mirrored line.
ImageF referenceSmooth(const ImageF& image, double sigma_mm) {
  const auto& g = image.geometry;
  std::vector<double> work(image.data.begin(), image.data.end());
  auto mirror = [](int i, int n) {
    if (n == 1) return 0;
    i %= 2 * n;
    if (i < 0) i += 2 * n;
    return i < n ? i : 2 * n - 1 - i;
  };
  const long stride[3] = {1, g.size[0], long(g.size[0]) * g.size[1]};
  for (int axis = 0; axis < 3; ++axis) {
    const int n = g.size[axis];
    const double sigma = sigma_mm / g.spacing[axis];
    if (n < 2 || sigma < 1e-3) continue;
    const int radius = static_cast<int>(std::ceil(4.0 * sigma));
    std::vector<double> kernel(2 * radius + 1);
    double total = 0;
    for (int r = -radius; r <= radius; ++r)
      total += kernel[r + radius] = std::exp(-0.5 * r * r / (sigma * sigma));
    for (double& k : kernel) k /= total;
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    std::vector<double> line(n);
    for (int i2 = 0; i2 < g.size[a2]; ++i2)
      for (int i1 = 0; i1 < g.size[a1]; ++i1) {
        double* start = work.data() + i1 * stride[a1] + i2 * stride[a2];
        for (int x = 0; x < n; ++x) line[x] = start[x * stride[axis]];
        for (int x = 0; x < n; ++x) {
          double sum = 0;
          for (int r = -radius; r <= radius; ++r) sum += kernel[r + radius] * line[mirror(x + r, n)];
          start[x * stride[axis]] = sum;
        }
      }
  }
  ImageF out(g);
  for (std::size_t v = 0; v < work.size(); ++v) out.data[v] = static_cast<float>(work[v]);
  return out;
}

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

// Every sampled voxel equals the reference's, bit for bit; so does gaussianSmooth.
void expectSamplesOfGaussianSmooth(const ImageF& im, double sigma, const std::array<int, 3>& f) {
  const ImageF full = referenceSmooth(im, sigma);
  const ImageF s = gaussianSmoothSampled(im, sigma, f);
  const ImageF whole = gaussianSmooth(im, sigma);
  ASSERT_EQ(whole.data.size(), full.data.size());
  ASSERT_EQ(std::memcmp(whole.data.data(), full.data.data(), full.data.size() * sizeof(float)), 0)
      << "gaussianSmooth, sigma " << sigma;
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

TEST(GaussianSmooth, SampledEqualsTheReferenceBitForBit) {
  const ImageF iso = randomImage({23, 18, 13}, Vec3(1, 1, 1), 3);
  const ImageF aniso = randomImage({21, 16, 11}, Vec3(0.8, 1.5, 1.0), 3);
  for (const ImageF* im : {&iso, &aniso})
    for (double sigma : {0.0, 0.0004, 0.7, 2.0, 4.0, 9.0})  // 9 mm: taps reflect twice
      for (const std::array<int, 3>& f :
           {std::array<int, 3>{1, 1, 1}, {2, 2, 2}, {4, 4, 4}, {1, 3, 2}, {5, 1, 4}})
        expectSamplesOfGaussianSmooth(*im, sigma, f);
}

TEST(GaussianSmooth, TwoDimensionalImages) {
  const ImageF im = randomImage({31, 17, 1}, Vec3(1, 1.3, 1), 2);
  for (double sigma : {0.0, 1.0, 4.0})
    for (const std::array<int, 3>& f : {std::array<int, 3>{1, 1, 1}, {2, 2, 1}, {4, 2, 1}})
      expectSamplesOfGaussianSmooth(im, sigma, f);
}

TEST(GaussianSmooth, BitIdenticalAtAnyThreadCount) {
  const ImageF im = randomImage({40, 33, 29}, Vec3(1, 1, 1), 3);
  ImageF one;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = gaussianSmoothSampled(im, 3.0, {2, 2, 2});
  }
  const ImageF many = gaussianSmoothSampled(im, 3.0, {2, 2, 2});
  ASSERT_EQ(one.data.size(), many.data.size());
  EXPECT_EQ(std::memcmp(one.data.data(), many.data.data(), one.data.size() * sizeof(float)), 0);
}

TEST(GaussianSmooth, RejectsNegativeSigma) {
  const ImageF im = randomImage({8, 8, 8}, Vec3(1, 1, 1), 3);
  EXPECT_THROW(gaussianSmoothSampled(im, -1.0, {1, 1, 1}), InvalidOption);
  EXPECT_THROW(gaussianSmooth(im, std::nan("")), InvalidOption);
}

// Components are smoothed independently: each equals its scalar image smoothed alone.
TEST(GaussianSmooth, ComponentsAreSmoothedIndependently) {
  const ImageF a = randomImage({12, 9, 7}, Vec3(1, 1.2, 0.9), 3);
  ImageF b = randomImage({12, 9, 7}, Vec3(1, 1.2, 0.9), 3);
  for (float& v : b.data) v = 3 * v + 1;
  ImageF both(a.geometry, 2);
  for (std::size_t v = 0; v < a.data.size(); ++v) {
    both.data[2 * v] = a.data[v];
    both.data[2 * v + 1] = b.data[v];
  }
  const ImageF s = gaussianSmoothSampled(both, 1.5, {2, 1, 3});
  const ImageF sa = referenceSmooth(a, 1.5), sb = referenceSmooth(b, 1.5);
  ASSERT_EQ(s.components, 2);
  for (int k = 0; k < s.geometry.size[2]; ++k)
    for (int j = 0; j < s.geometry.size[1]; ++j)
      for (int i = 0; i < s.geometry.size[0]; ++i) {
        const std::size_t v = s.geometry.linearIndex(i, j, k);
        ASSERT_EQ(s.data[2 * v], sa.at(2 * i, j, 3 * k));
        ASSERT_EQ(s.data[2 * v + 1], sb.at(2 * i, j, 3 * k));
      }
}

}  // namespace
}  // namespace arteria
