// The observation operator of the assimilation (../shared/METHOD.md §3): signed distance
// from every node of a surface A (the model's wall) to a surface B (the segmented surface at
// one frame), with A's lumped interface mass matrix M_Sigma as per-vertex weights.
// Build one SignedDistanceField per frame of B and query it for every node and sigma point.
#pragma once

#include <span>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "distance/mesh_distance.hpp"

namespace arteria {

// Lumped L2 mass matrix of a triangle surface: each vertex gets one third of the area of
// every triangle it belongs to (mm^2). Sums to the surface area. Vertices in no triangle
// get 0. Deterministic (serial, cell order).
std::vector<double> lumpedVertexAreas(const TriangleMesh& mesh);

struct SurfaceDistances {
  std::vector<double> distance;  // per vertex of A, signed, mm
  std::vector<double> area;      // per vertex of A, lumped area, mm^2
  SignRule sign = SignRule::Pseudonormal;  // rule used for B
  double rms_mm = 0;       // sqrt(sum area d^2 / sum area): the M_Sigma-weighted norm
  double max_abs_mm = 0;
  double mean_mm = 0;      // area-weighted mean (bias: > 0 when A lies outside B)
};

// Signed distance of A's vertices (LPS mm) to the surface of `target` (B), with A's
// lumped areas and area-weighted statistics. Throws InvalidInput for an invalid A.
SurfaceDistances surfaceDistances(const TriangleMesh& a, const SignedDistanceField& target);

// Fast path when B is fixed and many point sets are evaluated: trilinear interpolation of
// a distance volume (e.g. from signedDistanceVolume) at LPS points (mm). Accurate to
// O(h^2 curvature) where the volume is exact; points outside the volume get NaN.
std::vector<double> sampleDistanceVolume(const ImageF& volume, std::span<const Vec3> points_mm);

}  // namespace arteria
