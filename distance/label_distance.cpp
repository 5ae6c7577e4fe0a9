#include "distance/label_distance.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>
#include <vector>

#include "core/error.hpp"

namespace arteria {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Lower envelope of the parabolas w (x - q)^2 + f[q] over x = 0..n-1 (Felzenszwalb &
// Huttenlocher), f read and written with `stride`. v, z: scratch of n and n + 1.
void envelope1d(double* f, int n, std::ptrdiff_t stride, double w, std::vector<double>& in,
                std::vector<int>& v, std::vector<double>& z) {
  in.resize(n), v.resize(n), z.resize(n + 1);
  int first = -1;
  for (int q = 0; q < n; ++q) {
    in[q] = f[q * stride];
    if (first < 0 && in[q] < kInf) first = q;
  }
  if (first < 0) return;  // no feature on this line yet: stays infinite
  auto intersect = [&](int q, int p) {
    return ((in[q] + w * q * q) - (in[p] + w * p * p)) / (2.0 * w * (q - p));
  };
  int k = 0;
  v[0] = first, z[0] = -kInf, z[1] = kInf;
  for (int q = first + 1; q < n; ++q) {
    if (in[q] == kInf) continue;
    double s = intersect(q, v[k]);
    while (s <= z[k]) s = intersect(q, v[--k]);
    ++k;
    v[k] = q, z[k] = s, z[k + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q) ++k;
    const double d = q - v[k];
    f[q * stride] = w * d * d + in[v[k]];
  }
}

// Squared distances (mm^2) to the nearest voxel where is_feature(label) holds, into sq.
template <class Pred>
void squaredTransform(const LabelImage& image, Pred is_feature, std::vector<double>& sq,
                      const ProgressCallback& progress) {
  const auto& g = image.geometry;
  const int nx = g.size[0], ny = g.size[1], nz = g.size[2];
  sq.resize(g.voxelCount());
  const double wx = g.spacing[0] * g.spacing[0], wy = g.spacing[1] * g.spacing[1],
               wz = g.spacing[2] * g.spacing[2];
  // Axis i: distance along the row to the nearest feature, two scans.
  tbb::parallel_for(tbb::blocked_range<int>(0, ny * nz), [&](const tbb::blocked_range<int>& r) {
    for (int row = r.begin(); row != r.end(); ++row) {
      const std::size_t base = static_cast<std::size_t>(row) * nx;
      const std::uint8_t* labels = image.data.data() + base;
      double* out = sq.data() + base;
      double last = -kInf;
      for (int i = 0; i < nx; ++i) {
        if (is_feature(labels[i])) last = i;
        out[i] = i - last;  // +inf when none yet
      }
      last = kInf;
      for (int i = nx - 1; i >= 0; --i) {
        if (is_feature(labels[i])) last = i;
        const double d = std::min(out[i], last - i);
        out[i] = d == kInf ? kInf : wx * d * d;
      }
    }
  });
  reportProgress(progress, 1.0 / 3.0, "distance transform");
  // Axis j: columns of each k-slice.
  tbb::parallel_for(tbb::blocked_range<int>(0, nz), [&](const tbb::blocked_range<int>& r) {
    std::vector<double> in, z;
    std::vector<int> v;
    for (int k = r.begin(); k != r.end(); ++k)
      for (int i = 0; i < nx; ++i)
        envelope1d(sq.data() + static_cast<std::size_t>(k) * nx * ny + i, ny, nx, wy, in, v, z);
  });
  reportProgress(progress, 2.0 / 3.0, "distance transform");
  // Axis k: for each j, copy the (k, i) slab so that lines are short-strided.
  tbb::parallel_for(tbb::blocked_range<int>(0, ny), [&](const tbb::blocked_range<int>& r) {
    std::vector<double> in, z, slab(static_cast<std::size_t>(nx) * nz);
    std::vector<int> v;
    for (int j = r.begin(); j != r.end(); ++j) {
      for (int k = 0; k < nz; ++k)
        std::copy_n(sq.data() + (static_cast<std::size_t>(k) * ny + j) * nx, nx, slab.data() + static_cast<std::size_t>(k) * nx);
      for (int i = 0; i < nx; ++i) envelope1d(slab.data() + i, nz, nx, wz, in, v, z);
      for (int k = 0; k < nz; ++k)
        std::copy_n(slab.data() + static_cast<std::size_t>(k) * nx, nx, sq.data() + (static_cast<std::size_t>(k) * ny + j) * nx);
    }
  });
  reportProgress(progress, 1.0, "distance transform");
}

void requireValid(const LabelImage& image, const char* what) {
  if (const std::string why = image.geometry.validate(); !why.empty()) throw InvalidInput(what, why);
  if (image.components != 1) throw InvalidInput(what, "has " + std::to_string(image.components) + " components, expected 1");
  if (image.data.size() != image.geometry.voxelCount())
    throw InvalidInput(what, "has " + std::to_string(image.data.size()) + " voxels, geometry says " +
                                 std::to_string(image.geometry.voxelCount()));
}

}  // namespace

ImageD distanceTransform(const LabelImage& features, const ProgressCallback& progress) {
  requireValid(features, "label image");
  if (std::none_of(features.data.begin(), features.data.end(), [](std::uint8_t l) { return l != 0; }))
    throw InvalidInput("label image", "has no nonzero voxel to measure distances to");
  ImageD out;
  out.geometry = features.geometry;
  squaredTransform(features, [](std::uint8_t l) { return l != 0; }, out.data, progress);
  tbb::parallel_for(std::size_t{0}, out.data.size(), [&](std::size_t i) { out.data[i] = std::sqrt(out.data[i]); });
  return out;
}

ImageD signedDistanceFromLabels(const LabelImage& labels, const ProgressCallback& progress) {
  requireValid(labels, "label image");
  const std::size_t inside = std::count_if(labels.data.begin(), labels.data.end(), [](std::uint8_t l) { return l != 0; });
  if (inside == 0) throw InvalidInput("label image", "has no inside (nonzero) voxel");
  if (inside == labels.data.size()) throw InvalidInput("label image", "has no outside (zero) voxel");
  ImageD out;
  out.geometry = labels.geometry;
  std::vector<double> to_outside;
  auto half = [&](double from, double to) {
    return [&progress, from, to](double f, std::string_view stage) {
      return !progress || progress(from + f * (to - from), stage);
    };
  };
  squaredTransform(labels, [](std::uint8_t l) { return l != 0; }, out.data, half(0.0, 0.5));
  squaredTransform(labels, [](std::uint8_t l) { return l == 0; }, to_outside, half(0.5, 1.0));
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, out.data.size(), 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i)
                        out.data[i] = labels.data[i] ? -std::sqrt(to_outside[i]) : std::sqrt(out.data[i]);
                    });
  return out;
}

}  // namespace arteria
