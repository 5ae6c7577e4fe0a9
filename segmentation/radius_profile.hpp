// Radius of segmented surfaces relative to a straight axis, per frame and along the axis:
// the figure of merit of a tube segmentation (the wall of an 18 mm tube moves ~0.7 mm per
// beat) and what summary.json reports.
#pragma once

#include <vector>

#include "core/mesh.hpp"
#include "segmentation/cylinder_template.hpp"

namespace arteria::segmentation {

struct RadiusProfile {
  // Axial bins of width `bin_mm` from t = 0 (the axis start) to the axis length (mm).
  std::vector<double> bin_centre_mm;
  // Per frame: mean node radius (mm) over the measured nodes, and per bin (NaN in a bin
  // without nodes).
  std::vector<double> mean_radius_mm;
  std::vector<std::vector<double>> bin_radius_mm;
  // Per bin: max − min of the bin radius over the frames (mm), the pulsation amplitude.
  std::vector<double> bin_amplitude_mm;
};

// Radii of `nodes` (indices into each frame's points; empty = all) of `surfaces`, measured
// as the distance to the axis of `axis` (its radius is not used). Nodes whose axial
// coordinate falls outside [0, length] count in the frame mean but in no bin.
RadiusProfile measureRadiusProfile(const SurfaceSeries& surfaces, const Cylinder& axis,
                                   const std::vector<int>& nodes = {}, double bin_mm = 10.0);

}  // namespace arteria::segmentation
