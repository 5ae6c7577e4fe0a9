#include "segmentation/radius_profile.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "core/error.hpp"

namespace arteria::segmentation {

RadiusProfile measureRadiusProfile(const SurfaceSeries& surfaces, const Cylinder& axis,
                                   const std::vector<int>& nodes, double bin_mm) {
  if (!(bin_mm > 0)) throw InvalidOption("bin_mm", "must be positive");
  RadiusProfile out;
  const double L = axis.length_mm();
  const int bins = std::max(1, static_cast<int>(std::ceil(L / bin_mm - 1e-9)));
  const double width = L / bins;
  for (int b = 0; b < bins; ++b) out.bin_centre_mm.push_back((b + 0.5) * width);
  std::vector<int> selected = nodes;
  if (selected.empty() && surfaces.frameCount() > 0) {
    selected.resize(surfaces.points[0].size());
    std::iota(selected.begin(), selected.end(), 0);
  }
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  for (const auto& points : surfaces.points) {
    std::vector<double> sum(bins, 0.0);
    std::vector<int> count(bins, 0);
    double total = 0;
    for (int n : selected) {
      const Vec3& p = points.at(n);
      const double r = axis.radial_mm(p), t = axis.axial_mm(p);
      total += r;
      if (t < 0 || t > L) continue;
      const int b = std::min(bins - 1, static_cast<int>(t / width));
      sum[b] += r;
      ++count[b];
    }
    out.mean_radius_mm.push_back(selected.empty() ? nan : total / selected.size());
    std::vector<double> profile(bins);
    for (int b = 0; b < bins; ++b) profile[b] = count[b] ? sum[b] / count[b] : nan;
    out.bin_radius_mm.push_back(std::move(profile));
  }
  for (int b = 0; b < bins; ++b) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& profile : out.bin_radius_mm) {
      lo = std::min(lo, profile[b]);
      hi = std::max(hi, profile[b]);
    }
    out.bin_amplitude_mm.push_back(std::isfinite(hi - lo) ? hi - lo : nan);
  }
  return out;
}

}  // namespace arteria::segmentation
