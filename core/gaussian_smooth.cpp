// gaussianSmooth and its sampled form: one implementation of the separable Gaussian, so
// the registration's pyramid (which keeps every f-th voxel) and every other caller get the
// same bits from the same code.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.hpp"
#include "core/image.hpp"

namespace arteria {
namespace {

// Normalised taps for `sigma` voxels: radius ⌈4σ⌉, tap r at index r + radius.
std::vector<double> gaussianKernel(double sigma) {
  const int radius = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> kernel(2 * radius + 1);
  double total = 0;
  for (int r = -radius; r <= radius; ++r)
    total += kernel[r + radius] = std::exp(-0.5 * r * r / (sigma * sigma));
  for (double& k : kernel) k /= total;
  return kernel;
}

// Half-sample symmetric reflection into [0, n): −1 → 0, n → n − 1.
int mirrorIndex(int i, int n) {
  if (n == 1) return 0;
  const int period = 2 * n;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - 1 - i;
}

// One separable pass over an array laid out [outer][n][inner] (the pass axis has n
// samples, `inner` is the product of the faster axes' extents): out[o][x][c] =
// Σ_r kernel[r] · in[o][source[x·step + r]][c] for x < m, r ascending from a zero sum.
// `source` maps a padded position to the mirrored sample.
void pass(const std::vector<double>& in, std::vector<double>& out, std::size_t outer, int n,
          std::size_t inner, int m, int step, const std::vector<double>& kernel,
          const std::vector<int>& source) {
  const int taps = static_cast<int>(kernel.size());
  out.assign(outer * m * inner, 0.0);
  if (inner == 1) {  // contiguous lines: gather each (mirror-padded) once, then sum
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, outer), [&](const auto& range) {
      std::vector<double> padded(source.size());
      for (std::size_t o = range.begin(); o != range.end(); ++o) {
        const double* line = in.data() + o * n;
        for (std::size_t p = 0; p < source.size(); ++p) padded[p] = line[source[p]];
        double* sum = out.data() + o * m;
        for (int r = 0; r < taps; ++r)
          for (int x = 0; x < m; ++x) sum[x] += kernel[r] * padded[x * step + r];
      }
    });
    return;
  }
  // Strided axis: whole rows of `inner` values per tap, in chunks that stay in cache.
  constexpr std::size_t kChunk = 256;
  const std::size_t chunks = (inner + kChunk - 1) / kChunk;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, outer * chunks), [&](const auto& range) {
    for (std::size_t b = range.begin(); b != range.end(); ++b) {
      const std::size_t o = b / chunks, c0 = (b % chunks) * kChunk;
      const std::size_t width = std::min(kChunk, inner - c0);
      const double* block = in.data() + o * n * inner + c0;
      for (int x = 0; x < m; ++x) {
        double* sum = out.data() + (o * m + x) * inner + c0;
        for (int r = 0; r < taps; ++r) {
          const double k = kernel[r];
          const double* row = block + source[x * step + r] * inner;
          for (std::size_t c = 0; c < width; ++c) sum[c] += k * row[c];
        }
      }
    }
  });
}

// One component (`values`, x fastest) smoothed and sampled along every axis in turn;
// returns the sampled extent.
std::array<int, 3> smoothComponent(std::vector<double>& values, const ImageGeometry& g,
                                   double sigma_mm, const std::array<int, 3>& step_of) {
  std::array<int, 3> extent = g.size;  // of `values`: the passed axes already subsampled
  std::vector<double> next;
  for (int axis = 0; axis < 3; ++axis) {
    const int n = g.size[axis], step = std::max(step_of[axis], 1), m = (n - 1) / step + 1;
    std::size_t inner = 1, outer = 1;
    for (int a = 0; a < axis; ++a) inner *= extent[a];
    for (int a = axis + 1; a < 3; ++a) outer *= extent[a];
    const double sigma = sigma_mm / g.spacing[axis];
    if (n >= 2 && sigma >= 1e-3) {
      const std::vector<double> kernel = gaussianKernel(sigma);
      const int radius = static_cast<int>(kernel.size() / 2);
      std::vector<int> source(n + 2 * radius);
      for (int p = 0; p < static_cast<int>(source.size()); ++p) source[p] = mirrorIndex(p - radius, n);
      pass(values, next, outer, n, inner, m, step, kernel, source);
      values.swap(next);
    } else if (step > 1) {  // only subsampled (a copy: a sum would turn −0 into +0)
      next.resize(outer * m * inner);
      for (std::size_t o = 0; o < outer; ++o)
        for (int x = 0; x < m; ++x)
          std::copy_n(values.begin() + (o * n + std::size_t(x) * step) * inner, inner,
                      next.begin() + (o * m + x) * inner);
      values.swap(next);
    }
    extent[axis] = m;
  }
  return extent;
}

}  // namespace

ImageF gaussianSmoothSampled(const ImageF& image, double sigma_mm, const std::array<int, 3>& step) {
  if (!(sigma_mm >= 0) || !std::isfinite(sigma_mm))
    throw InvalidOption("sigma", "must be a non-negative number of mm");
  const ImageGeometry& g = image.geometry;
  const int nc = image.components;
  ImageGeometry sampled = g;
  for (int a = 0; a < 3; ++a) {
    sampled.size[a] = (g.size[a] - 1) / std::max(step[a], 1) + 1;
    sampled.spacing[a] = g.spacing[a] * std::max(step[a], 1);
  }
  ImageF out(sampled, nc);
  std::vector<double> values;
  for (int c = 0; c < nc; ++c) {
    values.resize(image.voxelCount());
    for (std::size_t v = 0; v < values.size(); ++v) values[v] = image.data[v * nc + c];
    smoothComponent(values, g, sigma_mm, step);
    for (std::size_t v = 0; v < values.size(); ++v) out.data[v * nc + c] = static_cast<float>(values[v]);
  }
  return out;
}

ImageF gaussianSmooth(const ImageF& image, double sigma_mm) {
  return gaussianSmoothSampled(image, sigma_mm, {1, 1, 1});
}

}  // namespace arteria
