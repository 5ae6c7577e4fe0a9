// Sub-voxel refinement of a lumen surface against one image: each vertex moves along its
// normal to where a partial-volume model of the wall fits the voxels around it best.
//
// Why: the registrations carry the mesh through the series and keep the correspondence of
// its nodes, but a smooth control-grid field places a 1 mm wall seen through 1.5 mm voxels
// only to a few tenths of a millimetre (docs/segmentation.md: bias at the collar, where the
// template's wall is thinner than the image's dark band; lumen brightness that changes with
// flow). The refinement measures the edge in the image itself.
//
// Model, along the outward normal with d the signed distance (mm) of a voxel centre to the
// current surface: intensity(d) = L + (W − L)·G(d − δ) + (B − W)·G(d − δ − h): lumen L
// inside, a dark band W (the wall, and any dark tissue on it) of width h, outer tissue B
// beyond, each edge seen through the voxel's box projected on the normal (G = fraction of
// the box beyond the edge, exact for a planar edge and a box-averaging voxel). L, B and h
// are free per vertex (so bias, flow enhancement and the tissue outside the wall, collar
// or bath, need no model), W is shared by the vertices around (wall_level_radius_mm); δ is
// the vertex's offset.
// Offsets are smoothed over the surface, applied, and the fit repeated.
//
// Positions are physical LPS mm; the mesh's triangles must be oriented so that their
// normals point out of the lumen (as makeCylinderMesh's do), and the lumen must be
// brighter than the wall (bright-blood cine MR).
#pragma once

#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace arteria::segmentation {

struct SurfaceRefineOptions {
  bool enabled = true;
  // Wall thickness h of the model (mm): the template's wall.
  double wall_mm = 1.0;
  // Dark tissue that may lie on the wall (mm): the fitted dark band is wall_mm to
  // wall_mm + extra_dark_mm wide.
  double extra_dark_mm = 2.0;
  // Profile window: voxels from `inner_mm` inside the surface to `outer_mm` beyond the
  // widest dark band (wall_mm + extra_dark_mm) outside, so that B is seen.
  double inner_mm = 4.0;
  double outer_mm = 1.5;
  // Voxels whose closest surface point lies within this distance of a vertex fit its
  // offset and levels (mm). Larger: less noise, less detail.
  double patch_mm = 3.0;
  // Offsets are searched within ±max_offset_mm of the current surface per pass.
  double max_offset_mm = 1.5;
  // Gaussian smoothing of the offsets over the surface (sigma, mm; 0 = none).
  double smoothing_mm = 2.0;
  // Vertices with no fitted vertex within 3·smoothing_mm (between the slices of a sparse
  // protocol) take the offsets of the fitted ones smoothed with this sigma (mm; 0 = stay).
  double fill_mm = 5.0;
  // The wall's level W is poorly determined by one vertex's voxels (a 1 mm wall seen
  // through 1.5 mm voxels has no pure voxel; offset, band width and W trade against each
  // other), and the median of the vertices' own estimates carries their noise bias: with
  // SNR 20 it shifted the edge by −0.004…−0.026 mm depending on the edge's sub-voxel phase,
  // a false pulsation gain. So each vertex's final fit takes the W that minimises the
  // summed residual of the vertices within this radius (mm; W is smooth: wall signal times
  // bias field). On a static tube with SNR 20, pooled over 6 mm the edge still moved by up
  // to 0.014 mm, over 12 mm by ≤ 0.002 mm (RefineSurface.NoiseDoesNotBiasTheEdge).
  double wall_level_radius_mm = 12.0;
  // Passes of fit → smooth → move.
  int iterations = 3;

  std::string validate() const;
};

// Per vertex (same order as the mesh's points): the dark band's width h (mm) and the wall's
// level W (image units) of the refinement's model; NaN = not known.
struct VertexTissue {
  std::vector<double> band_mm, wall_level;
};

struct SurfaceRefineSummary {
  int vertices = 0;
  int vertices_fitted = 0;    // vertices with enough voxels and a bright-lumen fit
  double mean_abs_offset_mm = 0;  // total |movement| along the normals, over all passes
  double mean_signed_offset_mm = 0;
  // Per vertex, the band width and wall level of its last fit (NaN where never fitted).
  VertexTissue tissue;
};

// The refined vertex positions (same order as mesh.points). Vertices without data (no
// voxel near them, e.g. between the slices of a sparse protocol) follow the smoothed
// offsets of their neighbours (fill_mm), or stay. With `fixed`, each vertex's final fit keeps
// its band width (the nearest searched) and wall level where they are finite — tissue
// properties measured elsewhere (the segmentation passes their medians over the frames).
// Throws InvalidInput for a non-manifold mesh or `fixed` of the wrong size, InvalidOption
// for bad options.
std::vector<Vec3> refineSurface(const ImageF& image, const TriangleMesh& mesh,
                                const SurfaceRefineOptions& options = {},
                                SurfaceRefineSummary* summary = nullptr,
                                const VertexTissue* fixed = nullptr);

// `to` with each point's motion from `from` replaced by the Gaussian-weighted mean (sigma
// `sigma_mm`, cut at 3 sigma, distances between the `from` points) of the motions near it;
// sigma 0: `to` as it is. Why: a mesh carried by a trilinear control-grid field takes the
// field's kinks at every grid cell, ripples shorter than the refinement's patch, which the
// refinement cannot see (it measures each edge relative to the surface around the vertex)
// and so keeps (docs/segmentation.md).
std::vector<Vec3> smoothMotionOverSurface(const std::vector<Vec3>& from, const std::vector<Vec3>& to,
                                          double sigma_mm);

// Area-weighted vertex normals (unit; zero for an isolated vertex).
std::vector<Vec3> vertexNormals(const TriangleMesh& mesh);

}  // namespace arteria::segmentation
