#include "registration/control_grid.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace arteria {
namespace {

// Trilinear corner weights of continuous index `index` on a grid of `size`, clamped to
// the grid (constant extension). Calls f(linear_index, weight) for up to 8 corners.
template <class F>
void forEachCorner(const std::array<int, 3>& size, const Vec3& index, F&& f) {
  int i0[3];
  double t[3];
  for (int a = 0; a < 3; ++a) {
    const double x = std::clamp(index[a], 0.0, static_cast<double>(size[a] - 1));
    i0[a] = std::min(static_cast<int>(std::floor(x)), std::max(size[a] - 2, 0));
    t[a] = size[a] > 1 ? x - i0[a] : 0.0;
  }
  for (int c = 0; c < 8; ++c) {
    const int d[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
    double w = 1;
    bool skip = false;
    for (int a = 0; a < 3; ++a) {
      if (d[a] && size[a] == 1) skip = true;
      w *= d[a] ? t[a] : 1 - t[a];
    }
    if (skip || w == 0) continue;
    const std::size_t n =
        (static_cast<std::size_t>(i0[2] + d[2]) * size[1] + (i0[1] + d[1])) * size[0] +
        (i0[0] + d[0]);
    f(n, w);
  }
}

Vec3 fieldAt(const ImageF& field, const Mat3& to_index, const Vec3& point_mm) {
  const Vec3 index = to_index * (point_mm - field.geometry.origin);
  Vec3 u = Vec3::Zero();
  forEachCorner(field.geometry.size, index, [&](std::size_t n, double w) {
    for (int c = 0; c < 3; ++c) u[c] += w * field.data[n * 3 + c];
  });
  return u;
}

void requireField(const ImageF& field) {
  if (field.components != 3 || field.empty())
    throw InvalidInput("displacement field", "must be a 3-component image");
}

}  // namespace

ControlGridTransform ControlGridTransform::identity(const ImageGeometry& grid) {
  ControlGridTransform t;
  t.grid = grid;
  t.displacement_mm.assign(grid.voxelCount(), Vec3::Zero());
  t.intensity_offset.assign(grid.voxelCount(), 0.0);
  return t;
}

Vec3 ControlGridTransform::displacementAt(const Vec3& point_mm) const {
  Vec3 u = Vec3::Zero();
  forEachCorner(grid.size, grid.physicalToIndex(point_mm),
                [&](std::size_t n, double w) { u += w * displacement_mm[n]; });
  return u;
}

double ControlGridTransform::intensityOffsetAt(const Vec3& point_mm) const {
  double s = 0;
  forEachCorner(grid.size, grid.physicalToIndex(point_mm),
                [&](std::size_t n, double w) { s += w * intensity_offset[n]; });
  return s;
}

ImageF ControlGridTransform::denseField(const ImageGeometry& geometry) const {
  ImageF out(geometry, 3);
  tbb::parallel_for(0, geometry.size[2], [&](int k) {
    for (int j = 0; j < geometry.size[1]; ++j)
      for (int i = 0; i < geometry.size[0]; ++i) {
        const Vec3 u = displacementAt(geometry.indexToPhysical(Vec3(i, j, k)));
        for (int c = 0; c < 3; ++c) out.at(i, j, k, c) = static_cast<float>(u[c]);
      }
  });
  return out;
}

ImageF ControlGridTransform::intensityOffset(const ImageGeometry& geometry) const {
  ImageF out(geometry, 1);
  tbb::parallel_for(0, geometry.size[2], [&](int k) {
    for (int j = 0; j < geometry.size[1]; ++j)
      for (int i = 0; i < geometry.size[0]; ++i)
        out.at(i, j, k) =
            static_cast<float>(intensityOffsetAt(geometry.indexToPhysical(Vec3(i, j, k))));
  });
  return out;
}

ImageF ControlGridTransform::intensityCorrection(const ImageF& reference,
                                                 const ImageF& warped) const {
  if (!warped.geometry.sameGrid(reference.geometry))
    throw InvalidInput("warped image", "is not on the reference's grid");
  ImageF out = intensityOffset(reference.geometry);
  if (intensity_model == IntensityModel::Gain)
    for (std::size_t v = 0; v < out.data.size(); ++v)
      out.data[v] = static_cast<float>(0.5 * out.data[v] * (double(reference.data[v]) + warped.data[v]));
  return out;
}

ImageF warpImage(const ImageF& image, const ControlGridTransform& transform,
                 const ImageGeometry& target, Interpolation interpolation, float outside_value) {
  return warpImage(image, transform.denseField(target), interpolation, outside_value);
}

ImageF warpImage(const ImageF& image, const ImageF& field, Interpolation interpolation,
                 float outside_value) {
  requireField(field);
  const ImageSampler sampler(image, interpolation, outside_value);
  const ImageGeometry& g = field.geometry;
  ImageF out(g, image.components);
  tbb::parallel_for(0, g.size[2], [&](int k) {
    std::vector<double> v(image.components);
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        Vec3 p = g.indexToPhysical(Vec3(i, j, k));
        for (int c = 0; c < 3; ++c) p[c] += field.at(i, j, k, c);
        const bool inside = sampler.values(p, v.data());
        for (int c = 0; c < image.components; ++c)
          out.at(i, j, k, c) = inside ? static_cast<float>(v[c]) : outside_value;
      }
  });
  return out;
}

std::vector<Vec3> mapPoints(const std::vector<Vec3>& points_mm, const ImageF& field) {
  requireField(field);
  const Mat3 to_index = field.geometry.indexToPhysicalMatrix().inverse();
  std::vector<Vec3> out(points_mm.size());
  for (std::size_t p = 0; p < points_mm.size(); ++p)
    out[p] = points_mm[p] + fieldAt(field, to_index, points_mm[p]);
  return out;
}

ImageF jacobianDeterminant(const ImageF& field) {
  requireField(field);
  const ImageGeometry& g = field.geometry;
  const Mat3 dir = g.direction;
  const int dims = g.dimension == 2 ? 2 : 3;
  ImageF out(g, 1);
  tbb::parallel_for(0, g.size[2], [&](int k) {
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const int idx[3] = {i, j, k};
        // Columns: derivative of u (LPS) along index axis a, per mm.
        Mat3 du_daxis = Mat3::Zero();
        for (int a = 0; a < dims; ++a) {
          if (g.size[a] < 2) continue;
          int lo[3] = {i, j, k}, hi[3] = {i, j, k};
          lo[a] = std::max(idx[a] - 1, 0);
          hi[a] = std::min(idx[a] + 1, g.size[a] - 1);
          const double h = (hi[a] - lo[a]) * g.spacing[a];
          for (int c = 0; c < 3; ++c)
            du_daxis(c, a) =
                (field.at(hi[0], hi[1], hi[2], c) - field.at(lo[0], lo[1], lo[2], c)) / h;
        }
        // ∇u in LPS = (du/daxis) · directionᵀ; det(I + ∇u) is frame independent, so use
        // the axis frame: J = I + directionᵀ · du/daxis.
        Mat3 j_axes = Mat3::Identity() + dir.transpose() * du_daxis;
        const double det =
            dims == 2 ? j_axes(0, 0) * j_axes(1, 1) - j_axes(0, 1) * j_axes(1, 0)
                      : j_axes.determinant();
        out.at(i, j, k) = static_cast<float>(det);
      }
  });
  return out;
}

}  // namespace arteria
