// Static mode of the segmentation (../shared/METHOD.md §2, the seed's aorta case): a static
// 3D contrast image is segmented by region growing from a seed point, the boundary of the
// region placed on the lumen edge by registrations of a two-level template of the region
// itself; the grown lumen becomes a triangle surface that serves as the template mesh of
// the cine series (with the static image as the template image).
//
//   GrowResult grown = growLumen(image, seed_mm);
//   TriangleMesh mesh = lumenSurface(grown.fraction, {1.5});
//
// All positions are physical LPS mm. The lumen must be brighter than what surrounds it
// (contrast-enhanced or bright-blood MR).
#pragma once

#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "registration/registration.hpp"

namespace arteria::segmentation {

struct GrowOptions {
  // The region starts as a ball of this radius about the seed (mm): big enough for a
  // robust first lumen level, small enough to fit inside a small vessel.
  double seed_radius_mm = 3.0;
  // Each iteration the region may advance by at most this much (mm) into voxels closer to
  // the lumen level than to the background level, after which both levels are measured
  // again from the new region.
  double growth_step_mm = 3.0;
  // The background level is the median of the voxels within this distance outside the
  // region (mm): the tissue right outside the lumen edge, not what lies beyond it.
  double shell_mm = 2.0;
  // Growth stops when an iteration adds no voxel, or after this many iterations.
  int max_iterations = 60;
  // A region covering more than this fraction of the image has leaked out of the vessel
  // (InvalidInput) rather than found a lumen.
  double max_image_fraction = 0.5;

  // Registrations of the region's two-level template to the image once the region has
  // stopped growing (0: none, the fraction is the smoothed label): they move the voxel
  // boundary onto the image's edge to below a voxel.
  int registration_passes = 2;
  // Partial volume of the template: the label smoothed with this sigma (mm).
  double template_smoothing_mm = 0.75;
  // The registrations use the voxels from band_inner_mm inside the region's boundary to
  // band_outer_mm outside it: only the lumen edge is modelled by the template. Outside, the
  // band ends within the tissue right behind the edge: beyond a thin dark wall a bright
  // bath follows (the phantom's), which a two-level template cannot model and which pulls
  // the template's lumen onto it (measured: the label collapsed with a ±3 mm band).
  double band_inner_mm = 3.0;
  double band_outer_mm = 1.5;
  // Defaults: control grid 8 -> 4 voxels, the registration's other defaults.
  RegistrationOptions registration = defaultGrowRegistration();

  static RegistrationOptions defaultGrowRegistration();
  // Empty if usable, else what is wrong (one line).
  std::string validate() const;
};

struct GrowSummary {
  int iterations = 0;             // growth iterations run
  bool stopped_growing = false;   // the last iteration added nothing (else max_iterations)
  std::size_t seed_voxels = 0;    // voxels of the initial ball
  std::size_t voxels = 0;         // of the final label
  double lumen_level = 0, background_level = 0;  // last estimates (image units)
  std::vector<RegistrationSummary> registrations;
};

struct GrowResult {
  LabelImage label;  // 1 = lumen, on the image's grid; the seed's 6-connected component
  // Lumen fraction in [0, 1] on the image's grid: the smoothed label carried by the last
  // registration (its 0.5 level is the lumen surface, to sub-voxel precision).
  ImageF fraction;
  GrowSummary summary;
};

// Grows the lumen containing `seed_mm` in the 3D scalar `image`. Throws InvalidInput
// naming `subject` for a 2D, vector or non-finite image, a seed outside it, a seed whose
// surroundings are not darker than it, a region that does not grow beyond the seed ball or
// that leaks over most of the image; InvalidOption for bad options.
GrowResult growLumen(const ImageF& image, const Vec3& seed_mm, const GrowOptions& options = {},
                     const std::string& subject = "static image");

struct LumenSurfaceOptions {
  // Target edge length of the remeshed surface (mm); the cine pipeline's mesh edge.
  double edge_mm = 1.5;
  // Iterations of CGAL isotropic remeshing (each with tangential relaxation).
  int remesh_iterations = 5;

  std::string validate() const;
};

// The surface at level 0.5 of `fraction` (marching tetrahedra on the Kuhn subdivision of
// the voxel grid, which is conforming and unambiguous, so the result is manifold), remeshed
// by CGAL to `edge_mm`. Normals point out of the lumen (towards lower fraction). Where the
// lumen reaches the image's border the surface is open (a vessel crossing the field of
// view gets no caps); its border edges are kept on the border while remeshing. Throws
// InvalidInput if the fraction has no 0.5 crossing, InvalidOption for bad options.
TriangleMesh lumenSurface(const ImageF& fraction, const LumenSurfaceOptions& options = {});

// Parses "x,y,z" (LPS mm). Throws InvalidOption(option, ...).
Vec3 parsePoint(const std::string& text, const std::string& option);

}  // namespace arteria::segmentation
