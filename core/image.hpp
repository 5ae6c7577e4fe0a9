// Voxel images with physical geometry. Every position handed to or returned by these
// functions is in physical LPS millimetres unless the name says "index" (continuous voxel
// index, voxel centres at integers). See ../shared/CONVENTIONS.md.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products of Vec3 everywhere
#include <Eigen/LU>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace arteria {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// Where the voxels of an image sit in physical space.
// x_LPS = origin + direction * diag(spacing) * index. A 2D image has size[2] == 1 and
// dimension == 2; its third axis still has a direction and spacing so that it can be
// placed in 3D space.
struct ImageGeometry {
  std::array<int, 3> size{1, 1, 1};     // voxels along i, j, k
  Vec3 origin = Vec3::Zero();           // LPS mm of the centre of voxel (0, 0, 0)
  Vec3 spacing = Vec3::Ones();          // mm between voxel centres along i, j, k
  Mat3 direction = Mat3::Identity();    // column a: unit LPS vector of index axis a
  int dimension = 3;                    // 2 or 3

  std::size_t voxelCount() const {
    return static_cast<std::size_t>(size[0]) * size[1] * size[2];
  }
  std::size_t linearIndex(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * size[1] + j) * size[0] + i;
  }
  // direction * diag(spacing): maps index offsets to physical offsets (mm).
  Mat3 indexToPhysicalMatrix() const { return direction * spacing.asDiagonal(); }
  Vec3 indexToPhysical(const Vec3& index) const {
    return origin + indexToPhysicalMatrix() * index;
  }
  Vec3 physicalToIndex(const Vec3& point_mm) const {
    return indexToPhysicalMatrix().inverse() * (point_mm - origin);
  }
  // Physical LPS bounding box of the voxel centres (min, max corners).
  std::pair<Vec3, Vec3> physicalBounds() const;
  // Same size, and origin/spacing/direction equal within `tolerance_mm` (and 1e-6 for
  // direction cosines).
  bool sameGrid(const ImageGeometry& other, double tolerance_mm = 1e-4) const;
  // Empty string if valid, else why not (non-positive size or spacing, singular or
  // non-orthonormal direction, NaN).
  std::string validate() const;
};

// A voxel image. Vector images (displacement fields) have `components` == 3 with the
// components interleaved per voxel, as LPS mm. Storage: i fastest, then j, then k.
template <class T>
struct Image {
  ImageGeometry geometry;
  int components = 1;
  std::vector<T> data;

  Image() = default;
  explicit Image(const ImageGeometry& g, int components_ = 1, T fill = T{})
      : geometry(g), components(components_), data(g.voxelCount() * components_, fill) {}

  std::size_t voxelCount() const { return geometry.voxelCount(); }
  bool empty() const { return data.empty(); }
  T& at(int i, int j, int k, int c = 0) {
    return data[geometry.linearIndex(i, j, k) * components + c];
  }
  const T& at(int i, int j, int k, int c = 0) const {
    return data[geometry.linearIndex(i, j, k) * components + c];
  }
};

using ImageF = Image<float>;     // scalar or vector image, float voxels
using ImageD = Image<double>;
using LabelImage = Image<std::uint8_t>;  // masks and labels

// A 4D series: 3D frames on one grid, at times `time_s` (seconds, increasing).
struct ImageSeries {
  std::vector<ImageF> frames;
  std::vector<double> time_s;

  std::size_t frameCount() const { return frames.size(); }
  const ImageGeometry& geometry() const { return frames.at(0).geometry; }
};

enum class Interpolation { Nearest, Linear, CubicBSpline };

// Samples a scalar or vector image at physical points. Construct once per image and
// reuse: it caches the physical→index map and, for cubic B-splines, the prefiltered
// coefficients (Unser's recursive filter, mirror boundaries). Points outside the image
// (beyond half a voxel from the outermost centres) give `outside_value`; inside that
// margin the edge value is extended. Thread-safe for concurrent reads.
class ImageSampler {
 public:
  ImageSampler(const ImageF& image, Interpolation interpolation, float outside_value = 0.0f);

  // Component `c` at LPS point `point_mm`.
  double value(const Vec3& point_mm, int c = 0) const;
  // Component `c` at continuous voxel index `index`.
  double valueAtIndex(const Vec3& index, int c = 0) const;
  // All components into `out` (size components). Returns false if outside.
  bool values(const Vec3& point_mm, double* out) const;
  bool inside(const Vec3& point_mm) const;
  const ImageF& image() const { return *image_; }

 private:
  double sampleComponent(const Vec3& index, int c) const;
  const ImageF* image_;
  Interpolation interpolation_;
  float outside_value_;
  Mat3 physical_to_index_;
  ImageD coefficients_;  // B-spline coefficients (CubicBSpline only)
};

// Resamples `source` onto the grid `target` (any orientation/spacing): each target voxel
// takes the source's value at the same physical point.
ImageF resample(const ImageF& source, const ImageGeometry& target,
                Interpolation interpolation = Interpolation::Linear, float outside_value = 0.0f);

// Gaussian smoothing with standard deviation `sigma_mm` (physical, isotropic), separable
// along the grid axes with per-axis sigma in voxels (an axis below 10⁻³ voxel is left as
// it is), kernel truncated at ⌈4 sigma⌉ taps, half-sample symmetric boundaries (−1 → 0,
// n → n − 1). Components are smoothed independently. Sums in double, taps in ascending
// order: the same result at any thread count (core/gaussian_smooth.cpp).
ImageF gaussianSmooth(const ImageF& image, double sigma_mm);

// gaussianSmooth(image, sigma_mm) at the voxels (i·s₀, j·s₁, k·s₂) only, bit for bit, and
// faster than smoothing everything: each axis pass computes only the outputs kept (the
// registration's pyramid). The result's grid: size (n − 1)/s + 1, spacing × s, same origin
// and direction.
ImageF gaussianSmoothSampled(const ImageF& image, double sigma_mm, const std::array<int, 3>& step);

struct ImageStatistics {
  std::size_t count = 0;  // finite voxels counted (inside the mask if given)
  std::size_t nan_count = 0;
  double min = 0, max = 0, mean = 0, stddev = 0;
  double p01 = 0, p50 = 0, p99 = 0;  // percentiles 1, 50, 99
};

// Statistics of component `component` over all voxels, or over voxels where mask != 0
// (mask must be on the same grid). Deterministic regardless of thread count.
ImageStatistics computeStatistics(const ImageF& image, const LabelImage* mask = nullptr,
                                  int component = 0);

// True if any voxel value is NaN or infinite.
bool hasNonFinite(const ImageF& image);

}  // namespace arteria
