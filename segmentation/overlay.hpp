// Overlay pictures of a segmentation (the look of the seed's Figures 5 and 7): one image
// slice with the cross-section of the segmented surface drawn on it. Used to judge a
// segmentation by eye, frame by frame.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace arteria::segmentation {

// Line segments (LPS mm end points) where the triangles of `mesh` cross the plane through
// `point_mm` with normal `normal` (need not be unit). A node exactly on the plane counts as
// on its positive side, so each crossing is reported once.
std::vector<std::array<Vec3, 2>> intersectWithPlane(const TriangleMesh& mesh, const Vec3& point_mm,
                                                    const Vec3& normal);

// A plane of constant voxel index: index `index` along image axis `axis` (0, 1 or 2).
struct IndexPlane {
  int axis = 2;
  int index = 0;
};

struct OverlayOptions {
  // Grey window in image intensity units; lo >= hi means the frame's 1st..99th percentile.
  double window_lo = 0, window_hi = 0;
  // The picture's longer side in pixels; voxels are drawn as blocks of that scale (nearest
  // neighbour, so voxel size and slice thickness stay visible, as on a scanner console).
  int size_px = 512;
  // Text drawn at the top left (e.g. "frame 3  t = 0.030 s"); empty for none.
  std::string label;
};

// Draws slice `plane` of `image` with the cross-section of `surface` in magenta and writes
// it as PNG (atomically). The slice is shown in physical proportions: pixel rows and
// columns follow the two other index axes in increasing order. Throws InvalidOption for a
// plane outside the image, IoError if the file cannot be written.
void writeOverlayPng(const std::filesystem::path& path, const ImageF& image,
                     const TriangleMesh& surface, const IndexPlane& plane,
                     const OverlayOptions& options = {});

}  // namespace arteria::segmentation
