// Test helper of segmentation/: an axis-aligned grid centred on the LPS origin, so that
// shapes drawn about the origin sit in the middle of the image.
#pragma once

#include <array>

#include "core/image.hpp"

namespace arteria::segmentation::testing {

inline ImageGeometry centredGrid(std::array<int, 3> size, Vec3 spacing_mm) {
  ImageGeometry g;
  g.size = size;
  g.spacing = spacing_mm;
  g.origin = -0.5 * Vec3(size[0] - 1, size[1] - 1, size[2] - 1).cwiseProduct(spacing_mm);
  return g;
}

}  // namespace arteria::segmentation::testing
