// Signed distance volume of a triangle surface on an image grid. Voxel centres are placed
// in physical LPS space through the grid's origin, spacing and direction, so oblique and
// anisotropic grids get true physical distances (mm).
#pragma once

#include <cmath>
#include <cstddef>

#include "core/image.hpp"
#include "core/progress.hpp"
#include "distance/mesh_distance.hpp"

namespace arteria {

struct DistanceVolumeOptions {
  // Narrow band half-width (mm). Voxels whose centre is within `band_mm` of the surface get
  // the exact signed distance; all others get +band_mm or -band_mm with their sign. The
  // sign of those far voxels is exact for the winding-number rule and for the pseudonormal
  // rule on a closed, consistently oriented surface without self-intersections (where both
  // are constant off the surface and are passed between voxels whose surface-free balls
  // overlap); for the pseudonormal rule
  // on an open surface (whose sign is not constant away from it) it is the sign of the centre
  // of their 4^3-voxel block when that block holds no surface, else their own.
  // Infinity (default) computes every voxel.
  double band_mm = INFINITY;
  std::string validate() const;
};

struct DistanceVolumeSummary {
  SignRule sign = SignRule::Pseudonormal;  // rule used
  std::size_t exact_voxels = 0;   // voxels given an exact distance (|d| <= band)
  std::size_t clamped_voxels = 0; // voxels set to +-band
  double seconds = 0;
};

// Distance volume of `field`'s surface on `grid` (float voxels, mm). TBB-parallel over
// blocks of voxels; bit-identical at any thread count. Throws InvalidInput for an invalid
// grid, InvalidOption for bad options, Cancelled when `progress` returns false.
ImageF signedDistanceVolume(const SignedDistanceField& field, const ImageGeometry& grid,
                            const DistanceVolumeOptions& options = {},
                            DistanceVolumeSummary* summary = nullptr,
                            const ProgressCallback& progress = {});

}  // namespace arteria
