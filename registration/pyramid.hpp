// The smoothed images of the registration pyramid (docs/registration.md, "Pyramid"). A
// level works on the reference sampled every `factor` voxels and on the whole floating
// image (it is sampled at warped, non-grid positions), each Gaussian-smoothed.
//
// Internal to registration/ (not installed API).
#pragma once

#include <array>

#include "core/image.hpp"

namespace arteria::registration_detail {

// gaussianSmooth(image, sigma_mm) (core/image.hpp) at the voxels (i·f₀, j·f₁, k·f₂) of a
// scalar image, bit for bit: the same kernel and mirrored edges, each output summed in the
// same order in double. Faster because each axis pass computes only the outputs that are
// kept (the axes already passed are subsampled) and looks the mirrored taps up in a table
// instead of a modulo per tap, and because the strided axes are summed row by row (the
// same sums, vectorised across neighbouring lines). The result's grid is the sampled one:
// size (n−1)/f + 1, spacing × f, same origin and direction.
ImageF smoothedSamples(const ImageF& image, double sigma_mm, const std::array<int, 3>& factor);

}  // namespace arteria::registration_detail
