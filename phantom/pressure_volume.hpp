// The seed's mechanical reference test (../shared/METHOD.md §6): a closed tube of length
// L and wall h, filled with water; volume increments against pressure increments give
//     E(p) = (2 - nu) V^(3/2) dp / (sqrt(pi L) dV h),
// with dV/dp taken from a least-squares polynomial fit of V(P) (seed: 4th order, 27
// samples, E at 47 mmHg). Also the simulation of that test for the phantom.
// Units: pressure mmHg, volume mL (1 mL = 1000 mm^3), lengths mm, E MPa.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "phantom/tube_model.hpp"

namespace arteria::phantom {

struct PvSample {
  double pressure_mmHg = 0;
  double volume_mL = 0;
};

// Simulated test of the unstrapped tube: the phantom's wall law (tube_model.hpp) with the
// tube material's E, the nominal radius (no collar) and `length_mm`, so that
// V(p) = pi R(p)^2 L exactly; samples at evenly spaced pressures, each reading perturbed
// by Gaussian measurement noise.
struct PvTestOptions {
  int samples = 27;
  double p_min_mmHg = 30.0, p_max_mmHg = 100.0;  // seed Figure 2
  double length_mm = 450.0;                      // the whole tube
  double pressure_noise_mmHg = 0.1;              // sd of the pressure reading
  double volume_noise_mL = 0.05;                 // sd of the volume reading
};

std::string validate(const PvTestOptions& options);  // "pv_test.<key>: problem" or empty

// Exact volume (mL) of the closed tube at pressure p (mmHg).
double pvTubeVolume_mL(const TubeModel& model, const PvTestOptions& options, double p_mmHg);

std::vector<PvSample> simulatePvTest(const TubeModel& model, const PvTestOptions& options,
                                     std::uint64_t seed);

// CSV with header "pressure_mmHg,volume_mL" (columns found by name; others ignored).
// Read errors: IoError naming the file and line.
void writePvCsv(const std::filesystem::path& path, const std::vector<PvSample>& samples);
std::vector<PvSample> readPvCsv(const std::filesystem::path& path);

struct PvEstimateOptions {
  double length_mm = 450.0;    // L
  double thickness_mm = 1.0;   // h
  double poisson = 0.45;       // nu
  int order = 4;               // polynomial order of V(P)
  double at_mmHg = 47.0;       // where the headline E is reported
  double table_step_mmHg = 1.0;  // spacing of the E(p) table over the sampled range
};

struct PvEstimateRow {
  double pressure_mmHg, volume_mL, dVdp_mL_per_mmHg, E_MPa;
};

struct PvEstimate {
  std::vector<double> coefficients;  // V(mL) = sum c_k x^k, x = (p - centre) / scale
  double centre_mmHg = 0, scale_mmHg = 1;
  double residual_rms_mL = 0;
  double E_at_MPa = 0;               // E at options.at_mmHg
  std::vector<PvEstimateRow> table;  // E(p) at multiples of table_step within the samples

  double volume_mL(double p_mmHg) const;
  double dVdp_mL_per_mmHg(double p_mmHg) const;
};

// Throws InvalidOption for bad options (order, lengths, Poisson, `at` outside the sampled
// range) and InvalidInput ("pressure-volume data: ...") for too few or non-finite samples
// or a fit whose slope is not positive at `at`.
PvEstimate estimatePvModulus(const std::vector<PvSample>& samples, const PvEstimateOptions& options);

// E (MPa) from the seed's formula at volume V (mL) and slope dV/dp (mL/mmHg).
double pvModulus_MPa(double volume_mL, double dVdp_mL_per_mmHg, const PvEstimateOptions& options);

}  // namespace arteria::phantom
