// The template of registration-based segmentation (../shared/METHOD.md §2): a synthetic
// image of a hollow cylinder (bright lumen, dark wall, surrounding bath) on which a
// triangle mesh of the lumen surface is defined. Registering this image to the series'
// reference image carries the mesh onto the vessel.
//
// All positions are physical LPS mm. The axial coordinate t of a point is measured from
// the first axis end point towards the second; its radius r is its distance to the axis
// line.
#pragma once

#include <string>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace arteria::segmentation {

// A straight cylinder: axis end points and lumen (inner wall) radius, LPS mm.
struct Cylinder {
  Vec3 start_mm = Vec3::Zero();
  Vec3 end_mm = Vec3::UnitZ();
  double radius_mm = 1.0;

  double length_mm() const { return (end_mm - start_mm).norm(); }
  Vec3 axis() const { return (end_mm - start_mm).normalized(); }
  // Axial coordinate t (mm from start along the axis) and radius r (mm) of a point.
  double axial_mm(const Vec3& p) const { return (p - start_mm).dot(axis()); }
  double radial_mm(const Vec3& p) const;

  // Parses "x0,y0,z0,x1,y1,z1,r" (LPS mm). Throws InvalidOption("--cylinder", ...).
  static Cylinder parse(const std::string& text);
  // Empty if usable (finite, positive radius, end points distinct), else why not.
  std::string validate() const;
};

// Throws InvalidInput naming `subject` unless both axis end points lie inside the image
// (within half a voxel of the outermost voxel centres) and the lumen fits laterally:
// a cylinder outside the image cannot be segmented from it.
void requireCylinderInside(const Cylinder& cylinder, const ImageGeometry& geometry,
                           const std::string& subject);

// Intensities of the three tissues of the template, in the reference image's units.
struct TissueIntensities {
  double lumen = 1, wall = 0, bath = 1;
  // Voxels each estimate used (0 means the default above was kept).
  std::size_t lumen_voxels = 0, wall_voxels = 0, bath_voxels = 0;
};

struct TemplateOptions {
  // Wall thickness of the template (mm). The phantom's and the seed's tube: 1 mm.
  double wall_mm = 1.0;
  // Thickness of the bath shell outside the wall whose median gives the bath intensity
  // (mm); further out the image may hold other structures.
  double bath_shell_mm = 4.0;
  // Partial volume: each voxel is the mean of n×n×n point samples over its box.
  int supersampling = 4;

  std::string validate() const;
};

// Robust intensities from `image` along the cylinder (only voxels whose axial coordinate
// lies within the axis segment): lumen = median of voxels entirely inside the lumen, bath =
// median of voxels entirely in the bath shell, wall = median over voxels at least 25% wall
// of (I − f_lumen·lumen − f_bath·bath) / f_wall, the f being the voxel's partial-volume
// fractions. Partial-volume aware because a 1 mm wall at 1.5 mm voxels has no pure voxels.
TissueIntensities estimateTissueIntensities(const ImageF& image, const Cylinder& cylinder,
                                            const TemplateOptions& options = {});

// The template image on `geometry` (normally the reference's grid): lumen inside r < R,
// wall for R ≤ r < R + wall, bath beyond, with partial volume by supersampling. The
// cylinder is continued along its axis beyond its end points, as a vessel crosses the
// field of view.
ImageF makeCylinderImage(const ImageGeometry& geometry, const Cylinder& cylinder,
                         const TissueIntensities& intensities, const TemplateOptions& options = {});

struct CylinderMeshOptions {
  // Target edge length (mm) around and along the cylinder.
  double edge_mm = 1.5;
  // Close the tube with a triangle fan at each end (normals along −axis at the start and
  // +axis at the end), making a closed surface; else an open tube.
  bool capped = false;

  std::string validate() const;
};

// Triangle mesh of the lumen surface r = R between the axis end points. Normals point away
// from the axis (triangles counter-clockwise seen from outside). Nodes sit on rings of
// equal t; the point array `ring` (integer) gives each node's ring index (−1 for cap
// centres), which makes profile measurements along the axis trivial.
TriangleMesh makeCylinderMesh(const Cylinder& cylinder, const CylinderMeshOptions& options = {});

}  // namespace arteria::segmentation
