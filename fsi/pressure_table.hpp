// Measured pressures along a vessel: samples at probe positions on the axis, through time.
// The wall model interpolates them linearly along the axis and in time.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <vector>

#include "core/image.hpp"

namespace arteria::fsi {

struct PressureTable {
  std::vector<double> time_s;       // increasing
  std::vector<Vec3> probe_mm;       // probe positions, LPS mm
  Eigen::MatrixXd pressure_mmHg;    // time_s.size() × probe_mm.size()

  // Where a point sits between two probes along an axis: pressure = (1 − w) p[a] + w p[b].
  struct AxialWeights {
    std::size_t a = 0, b = 0;
    double w = 0;
  };
  // Weights for axial coordinate `axial_mm` (mm along unit `axis_direction` from
  // `axis_point`), clamped to the probes' span; probes are ordered by their own axial
  // coordinate on the same axis. Computed once per wall node.
  AxialWeights axialWeights(double axial_mm, const Vec3& axis_point,
                            const Vec3& axis_direction) const;
  // Pressure (mmHg) at time t (s, clamped to the table's span) at a point given by its
  // axial weights.
  double at(double t, const AxialWeights& where) const;

  // Empty if usable (≥ 1 probe, ≥ 2 times increasing, finite values, sizes agree).
  std::string validate() const;
};

// Reads pressures as `arteria-phantom` writes them (docs/phantom.md): `pressure_csv` has the
// header `time_s,p_mmHg@s=<s>mm,...` and one row per time; `probes_csv` has the header
// `x,y,z,s_mm` with each probe's LPS position (mm) and its arc length s, matched to the
// pressure columns by s. Throws IoError naming the file and the problem.
PressureTable readPressureCsv(const std::filesystem::path& pressure_csv,
                              const std::filesystem::path& probes_csv);

}  // namespace arteria::fsi
