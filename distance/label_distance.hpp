// Exact Euclidean distance transforms of label images in physical units (mm), anisotropic
// spacing honoured (Felzenszwalb & Huttenlocher 2012: separable lower envelopes of
// parabolas, one pass per axis). Distances are between voxel centres; the direction
// matrix is a rotation and does not change them.
#pragma once

#include "core/image.hpp"
#include "core/progress.hpp"

namespace arteria {

// For every voxel, the distance (mm) from its centre to the centre of the nearest voxel
// with features != 0 (0 on feature voxels). Equals scipy.ndimage.distance_transform_edt(
// features == 0, sampling=spacing) with the axes reversed (scipy indexes [k, j, i]).
// Throws InvalidInput if there is no feature voxel. TBB-parallel, deterministic.
ImageD distanceTransform(const LabelImage& features, const ProgressCallback& progress = {});

// Signed distance of a binary segmentation (inside: label != 0), in mm:
//   outside voxels:  +distance to the nearest inside voxel centre,
//   inside voxels:   -distance to the nearest outside voxel centre.
// No voxel is 0; the zero level set lies between the two layers of boundary voxels.
// = edt(outside) - edt(inside) in scipy's terms. Throws InvalidInput when the image has no
// inside or no outside voxel (the distance is undefined).
ImageD signedDistanceFromLabels(const LabelImage& labels, const ProgressCallback& progress = {});

}  // namespace arteria
