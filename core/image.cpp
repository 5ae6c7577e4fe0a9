#include "core/image.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.hpp"

namespace arteria {

std::pair<Vec3, Vec3> ImageGeometry::physicalBounds() const {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 hi = -lo;
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3 index((corner & 1) ? size[0] - 1 : 0, (corner & 2) ? size[1] - 1 : 0,
                     (corner & 4) ? size[2] - 1 : 0);
    const Vec3 p = indexToPhysical(index);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return {lo, hi};
}

bool ImageGeometry::sameGrid(const ImageGeometry& other, double tolerance_mm) const {
  return size == other.size && dimension == other.dimension &&
         (origin - other.origin).cwiseAbs().maxCoeff() <= tolerance_mm &&
         (spacing - other.spacing).cwiseAbs().maxCoeff() <= tolerance_mm &&
         (direction - other.direction).cwiseAbs().maxCoeff() <= 1e-6;
}

std::string ImageGeometry::validate() const {
  if (dimension != 2 && dimension != 3) return "dimension must be 2 or 3";
  for (int a = 0; a < 3; ++a)
    if (size[a] < 1) return "size along axis " + std::to_string(a) + " is " + std::to_string(size[a]);
  if (dimension == 2 && size[2] != 1) return "a 2D image must have one slice";
  if (!origin.allFinite() || !spacing.allFinite() || !direction.allFinite())
    return "geometry has non-finite values";
  if ((spacing.array() <= 0).any()) return "spacing must be positive";
  if ((direction.transpose() * direction - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-4)
    return "direction matrix is not orthonormal";
  return {};
}

namespace {

// Whole-sample symmetric reflection (B-spline convention): -1 → 1, n → n-2.
inline int mirrorIndexWhole(int i, int n) {
  if (n == 1) return 0;
  const int period = 2 * n - 2;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - i;
}

inline void cubicBSplineWeights(double t, double w[4]) {
  // t in [0, 1): weights of samples floor-1 .. floor+2.
  const double s = 1.0 - t;
  w[0] = s * s * s / 6.0;
  w[1] = (4.0 - 6.0 * t * t + 3.0 * t * t * t) / 6.0;
  w[2] = (4.0 - 6.0 * s * s + 3.0 * s * s * s) / 6.0;
  w[3] = t * t * t / 6.0;
}

// In-place interpolation prefilter for cubic B-splines on one line (Unser 1993,
// mirror boundaries), so that the spline passes through the samples.
void bsplinePrefilterLine(double* c, int n, std::ptrdiff_t stride) {
  if (n < 2) return;
  const double z = std::sqrt(3.0) - 2.0;
  const double lambda = (1.0 - z) * (1.0 - 1.0 / z);
  auto at = [&](int k) -> double& { return c[k * stride]; };
  for (int k = 0; k < n; ++k) at(k) *= lambda;
  // Causal initialisation, truncated where z^k is below double precision.
  const int horizon = static_cast<int>(std::ceil(std::log(1e-16) / std::log(std::abs(z))));
  double sum;
  if (horizon < n) {
    double zn = z;
    sum = at(0);
    for (int k = 1; k < horizon; ++k) {
      sum += zn * at(k);
      zn *= z;
    }
  } else {
    double zn = z;
    const double iz = 1.0 / z;
    double z2n = std::pow(z, n - 1);
    sum = at(0) + z2n * at(n - 1);
    z2n *= z2n * iz;
    for (int k = 1; k <= n - 2; ++k) {
      sum += (zn + z2n) * at(k);
      zn *= z;
      z2n *= iz;
    }
    sum /= (1.0 - zn * zn);
  }
  at(0) = sum;
  for (int k = 1; k < n; ++k) at(k) += z * at(k - 1);
  at(n - 1) = (z / (z * z - 1.0)) * (z * at(n - 2) + at(n - 1));
  for (int k = n - 2; k >= 0; --k) at(k) = z * (at(k + 1) - at(k));
}

}  // namespace

ImageSampler::ImageSampler(const ImageF& image, Interpolation interpolation, float outside_value)
    : image_(&image),
      interpolation_(interpolation),
      outside_value_(outside_value),
      physical_to_index_(image.geometry.indexToPhysicalMatrix().inverse()) {
  if (image.data.size() != image.voxelCount() * image.components || image.components < 1)
    throw InvalidInput("image", "voxel data do not match the image size");
  if (interpolation_ != Interpolation::CubicBSpline) return;
  const auto& g = image.geometry;
  const int nc = image.components;
  coefficients_ = ImageD(g, nc);
  std::copy(image.data.begin(), image.data.end(), coefficients_.data.begin());
  const std::ptrdiff_t stride[3] = {nc, static_cast<std::ptrdiff_t>(nc) * g.size[0],
                                    static_cast<std::ptrdiff_t>(nc) * g.size[0] * g.size[1]};
  for (int axis = 0; axis < 3; ++axis) {
    const int n = g.size[axis];
    if (n < 2) continue;
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const int lines = g.size[a1] * g.size[a2];
    tbb::parallel_for(0, lines, [&](int line) {
      const int i1 = line % g.size[a1], i2 = line / g.size[a1];
      for (int c = 0; c < nc; ++c) {
        double* start = coefficients_.data.data() + i1 * stride[a1] + i2 * stride[a2] + c;
        bsplinePrefilterLine(start, n, stride[axis]);
      }
    });
  }
}

bool ImageSampler::inside(const Vec3& point_mm) const {
  const Vec3 index = physical_to_index_ * (point_mm - image_->geometry.origin);
  const auto& s = image_->geometry.size;
  for (int a = 0; a < 3; ++a)
    if (!(index[a] >= -0.5 && index[a] <= s[a] - 0.5)) return false;
  return true;
}

double ImageSampler::value(const Vec3& point_mm, int c) const {
  return valueAtIndex(physical_to_index_ * (point_mm - image_->geometry.origin), c);
}

double ImageSampler::valueAtIndex(const Vec3& index, int c) const {
  const auto& s = image_->geometry.size;
  for (int a = 0; a < 3; ++a)
    if (!(index[a] >= -0.5 && index[a] <= s[a] - 0.5)) return outside_value_;
  return sampleComponent(index, c);
}

bool ImageSampler::values(const Vec3& point_mm, double* out) const {
  const Vec3 index = physical_to_index_ * (point_mm - image_->geometry.origin);
  const auto& s = image_->geometry.size;
  bool in = true;
  for (int a = 0; a < 3; ++a)
    if (!(index[a] >= -0.5 && index[a] <= s[a] - 0.5)) in = false;
  for (int c = 0; c < image_->components; ++c)
    out[c] = in ? sampleComponent(index, c) : outside_value_;
  return in;
}

double ImageSampler::sampleComponent(const Vec3& index, int c) const {
  const auto& g = image_->geometry;
  const auto& s = g.size;
  const int nc = image_->components;
  switch (interpolation_) {
    case Interpolation::Nearest: {
      int i[3];
      for (int a = 0; a < 3; ++a)
        i[a] = std::clamp(static_cast<int>(std::lround(index[a])), 0, s[a] - 1);
      return image_->data[g.linearIndex(i[0], i[1], i[2]) * nc + c];
    }
    case Interpolation::Linear: {
      int i0[3], i1[3];
      double t[3];
      for (int a = 0; a < 3; ++a) {
        const double x = std::clamp(index[a], 0.0, static_cast<double>(s[a] - 1));
        i0[a] = std::min(static_cast<int>(x), std::max(s[a] - 2, 0));
        i1[a] = std::min(i0[a] + 1, s[a] - 1);
        t[a] = x - i0[a];
      }
      const float* d = image_->data.data();
      auto v = [&](int i, int j, int k) { return double(d[g.linearIndex(i, j, k) * nc + c]); };
      const double c00 = v(i0[0], i0[1], i0[2]) * (1 - t[0]) + v(i1[0], i0[1], i0[2]) * t[0];
      const double c10 = v(i0[0], i1[1], i0[2]) * (1 - t[0]) + v(i1[0], i1[1], i0[2]) * t[0];
      const double c01 = v(i0[0], i0[1], i1[2]) * (1 - t[0]) + v(i1[0], i0[1], i1[2]) * t[0];
      const double c11 = v(i0[0], i1[1], i1[2]) * (1 - t[0]) + v(i1[0], i1[1], i1[2]) * t[0];
      const double c0 = c00 * (1 - t[1]) + c10 * t[1];
      const double c1 = c01 * (1 - t[1]) + c11 * t[1];
      return c0 * (1 - t[2]) + c1 * t[2];
    }
    case Interpolation::CubicBSpline: {
      int base[3];
      double w[3][4];
      for (int a = 0; a < 3; ++a) {
        const double x = std::clamp(index[a], 0.0, static_cast<double>(s[a] - 1));
        const double f = std::floor(x);
        base[a] = static_cast<int>(f) - 1;
        cubicBSplineWeights(x - f, w[a]);
      }
      const double* d = coefficients_.data.data();
      double sum = 0.0;
      for (int kk = 0; kk < 4; ++kk) {
        if (s[2] == 1 && kk != 1) continue;  // a single slice: no spline across it
        const int k = mirrorIndexWhole(base[2] + kk, s[2]);
        const double wk = s[2] == 1 ? 1.0 : w[2][kk];
        for (int jj = 0; jj < 4; ++jj) {
          const int j = mirrorIndexWhole(base[1] + jj, s[1]);
          const double wjk = wk * w[1][jj];
          for (int ii = 0; ii < 4; ++ii) {
            const int i = mirrorIndexWhole(base[0] + ii, s[0]);
            sum += wjk * w[0][ii] * d[g.linearIndex(i, j, k) * nc + c];
          }
        }
      }
      return sum;
    }
  }
  return outside_value_;
}

ImageF resample(const ImageF& source, const ImageGeometry& target, Interpolation interpolation,
                float outside_value) {
  const ImageSampler sampler(source, interpolation, outside_value);
  ImageF out(target, source.components);
  const Mat3 to_source = source.geometry.indexToPhysicalMatrix().inverse() *
                         target.indexToPhysicalMatrix();
  const Vec3 offset = source.geometry.indexToPhysicalMatrix().inverse() *
                      (target.origin - source.geometry.origin);
  const int nc = source.components;
  tbb::parallel_for(0, target.size[2], [&](int k) {
    for (int j = 0; j < target.size[1]; ++j)
      for (int i = 0; i < target.size[0]; ++i) {
        const Vec3 index = offset + to_source * Vec3(i, j, k);
        float* dst = &out.data[target.linearIndex(i, j, k) * nc];
        for (int c = 0; c < nc; ++c) dst[c] = static_cast<float>(sampler.valueAtIndex(index, c));
      }
  });
  return out;
}

ImageStatistics computeStatistics(const ImageF& image, const LabelImage* mask, int component) {
  if (component < 0 || component >= image.components)
    throw InvalidOption("component", "out of range");
  if (mask && !mask->geometry.sameGrid(image.geometry))
    throw InvalidInput("mask", "is not on the image's grid");
  ImageStatistics st;
  std::vector<float> values;
  values.reserve(image.voxelCount());
  for (std::size_t v = 0; v < image.voxelCount(); ++v) {
    if (mask && !mask->data[v]) continue;
    const float x = image.data[v * image.components + component];
    if (std::isnan(x)) {
      ++st.nan_count;
      continue;
    }
    if (!std::isfinite(x)) continue;
    values.push_back(x);
  }
  st.count = values.size();
  if (values.empty()) return st;
  // Two passes in a fixed order: deterministic and accurate.
  double sum = 0;
  for (float x : values) sum += x;
  st.mean = sum / values.size();
  double sq = 0;
  for (float x : values) sq += (x - st.mean) * (x - st.mean);
  st.stddev = std::sqrt(sq / values.size());
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  st.min = *lo;
  st.max = *hi;
  auto percentile = [&](double q) {
    const std::size_t k = static_cast<std::size_t>(std::llround(q * (values.size() - 1)));
    std::nth_element(values.begin(), values.begin() + k, values.end());
    return static_cast<double>(values[k]);
  };
  st.p01 = percentile(0.01);
  st.p50 = percentile(0.50);
  st.p99 = percentile(0.99);
  return st;
}

bool hasNonFinite(const ImageF& image) {
  return std::any_of(image.data.begin(), image.data.end(),
                     [](float v) { return !std::isfinite(v); });
}

}  // namespace arteria
