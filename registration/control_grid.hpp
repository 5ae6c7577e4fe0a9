// The result of a registration: a displacement and an intensity offset given by trilinear
// interpolation of values on a regular control grid laid over the reference image.
//
// Direction convention (../shared/CONVENTIONS.md): the transform T is defined on the
// reference R's space and maps a physical LPS point x of R to T(x) = x + u(x) in the
// floating image F's space, so that F(T(x)) ≈ R(x) + s(x), s the intensity correction
// (an offset, or a relative gain G with s = G·(R + F(T))/2: IntensityModel).
// Resampling F through T gives an image aligned with R; points and meshes given in R's
// space are carried into F's space by mapPoint.
#pragma once

#include <vector>

#include "core/image.hpp"

namespace arteria {

// What the intensity unknown of the control nodes means (docs/registration.md).
enum class IntensityModel {
  Gain,    // a relative gain G (dimensionless): F(T(x))·(1 − G/2) ≈ R(x)·(1 + G/2), i.e.
           // F(T(x)) ≈ R(x) + G·(R + F(T))/2 — what a smooth multiplicative bias needs
  Offset,  // an additive offset s (intensity units): F(T(x)) ≈ R(x) + s(x)
};

struct ControlGridTransform {
  // Where the control nodes sit: same origin and direction as the reference image,
  // spacing = reference spacing times an integer per axis, sized to cover the reference's
  // voxel centres. A 2D grid has size[2] == 1.
  ImageGeometry grid;
  // Per node (grid.linearIndex order): displacement in LPS mm, and the intensity value:
  // an offset in the images' intensity units, or with IntensityModel::Gain a relative
  // gain (dimensionless); zero when the intensity dimension is off.
  std::vector<Vec3> displacement_mm;
  std::vector<double> intensity_offset;
  IntensityModel intensity_model = IntensityModel::Offset;

  // An identity transform on `grid`.
  static ControlGridTransform identity(const ImageGeometry& grid);

  // u(x) in LPS mm at LPS point `point_mm`: trilinear interpolation of the node values.
  // Outside the grid the nearest boundary value is used (constant extension).
  Vec3 displacementAt(const Vec3& point_mm) const;
  // T(x) = x + u(x), LPS mm.
  Vec3 mapPoint(const Vec3& point_mm) const { return point_mm + displacementAt(point_mm); }
  // The node intensity value interpolated at LPS point `point_mm` (offset in intensity
  // units, or gain: intensity_model).
  double intensityOffsetAt(const Vec3& point_mm) const;

  // u sampled at the voxel centres of `geometry`: a 3-component image of LPS mm.
  ImageF denseField(const ImageGeometry& geometry) const;
  // The same sampled at the voxel centres of `geometry` (scalar image).
  ImageF intensityOffset(const ImageGeometry& geometry) const;
  // The additive correction s(x) on `reference`'s grid, with F(T(x)) ≈ R(x) + s(x) in
  // either model: the offset, or G·(R + F(T))/2 with `warped` = F(T(x)) on that grid.
  ImageF intensityCorrection(const ImageF& reference, const ImageF& warped) const;
};

// `image` resampled through the transform onto `target` (normally the reference grid):
// out(x) = image(T(x)), with `outside_value` where T(x) leaves the image.
ImageF warpImage(const ImageF& image, const ControlGridTransform& transform,
                 const ImageGeometry& target, Interpolation interpolation = Interpolation::Linear,
                 float outside_value = 0.0f);

// The same through a dense displacement field (3 components, LPS mm, on the target grid):
// out(x) = image(x + field(x)) at the field's voxel centres. Used by `arteria-register
// apply`; warpImage(image, t, g) equals warpImage(image, t.denseField(g)) exactly.
ImageF warpImage(const ImageF& image, const ImageF& displacement_field,
                 Interpolation interpolation = Interpolation::Linear, float outside_value = 0.0f);

// Points carried by a dense displacement field: p + field(p), the field interpolated
// trilinearly (LPS mm in, LPS mm out; outside the field the nearest voxel's value).
std::vector<Vec3> mapPoints(const std::vector<Vec3>& points_mm, const ImageF& displacement_field);

// det(I + ∇u) of a dense displacement field at its voxel centres (central differences
// in physical space, one-sided at the border; 2D fields use the in-plane 2×2 Jacobian).
// Values ≤ 0 mean the map folds there.
ImageF jacobianDeterminant(const ImageF& displacement_field);

}  // namespace arteria
