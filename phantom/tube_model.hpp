// The synthetic in-vitro experiment of the seed (../shared/METHOD.md §4, seed §5): a
// silicone tube with a coarctation collar at the middle and a strapped, stiffer distal
// part, loaded by a travelling pressure wave. Everything here is closed-form, so it is the
// ground truth that images, surfaces and pressures are generated from.
//
// Frames and units: s is the arc length along the tube axis in mm, 0 at the inlet
// (proximal, where the wave enters) and `length_mm` at the outlet (distal). Points are
// physical LPS mm; the tube's midpoint sits at the LPS origin and its axis runs along +S
// (bending towards +L when curved). Pressures are transmural gauge pressures in mmHg,
// moduli in MPa, times in s.
//
// Wall law (thin-walled, closed-ended, length held fixed, as in the seed's eq. 9): every
// pressure increment dilates the current radius by dR/R = (1 - nu/2) R dp / (E h), with h
// the nominal wall thickness. Integrated exactly from the reference state (R_ref at
// p_ref):
//     R(s, t) = R_ref(s) / (1 - (1 - nu/2) R_ref(s) (p(s, t) - p_ref) / (E(s) h))
// and inverted exactly:
//     E(s) = (1 - nu/2) (p - p_ref) R R_ref / (h (R - R_ref)).
// Because the law holds for every increment, a model linearised about any frame sees the
// same incremental modulus E, whatever frame it starts from.
#pragma once

#include <string>
#include <vector>

#include "core/image.hpp"

namespace arteria::phantom {

inline constexpr double kMPaPerMmHg = 133.322387415e-6;

struct TubeOptions {
  double inner_diameter_mm = 18.5;  // at the reference pressure, outside the collar
  double wall_mm = 1.0;             // h, nominal wall thickness (kept constant)
  double length_mm = 96.0;          // modelled length; regions partition [0, length]
  double curvature_radius_mm = 0.0; // 0 = straight; else a planar arc of this radius
  double poisson = 0.45;            // nu (seed: 0.45)
  double reference_pressure_mmHg = 0.0;  // p_ref: the nominal geometry is unloaded
};

// Wall stiffness per axial region. Region k covers [k L/K, (k+1) L/K]; log E blends
// smoothly (C1 smoothstep) over `transition_mm` centred on each boundary, so E equals
// E_k exactly in the region's core (more than transition/2 from a boundary).
struct RegionOptions {
  int count = 5;
  double E_MPa = 1.0;                 // tube material (also the pressure-volume test's E)
  std::vector<double> region_E_MPa;   // explicit per-region E; empty = E_MPa and the strap
  double transition_mm = 4.0;
};

// Elastic strap around the distal regions: multiplies their E (when region_E_MPa is
// empty) and shows as a thin dark layer outside the wall.
struct StrapOptions {
  int regions = 1;           // how many regions at the outlet end are strapped
  double factor = 2.5;       // E multiplier of strapped regions
  double thickness_mm = 0.5; // rendered layer thickness (0: invisible)
};

// Rubber collar: narrows the reference lumen by a cosine bump centred at `centre_mm`
// (negative: the middle of the tube) and shows as a dark ring outside the wall.
struct CollarOptions {
  double centre_mm = -1.0;
  double length_mm = 20.0;     // full axial extent of the bump
  double narrowing = 0.15;     // fractional radius reduction at the centre (0 = none)
  double thickness_mm = 2.0;   // rendered ring thickness
};

// p(s, t) = p_dia(s) + (p_sys(s) - p_dia(s)) w(tau), tau = (t - onset - s / c) mod period,
// w(tau) = (1 - cos(pi tau / T_peak)) / 2 for tau < T_peak, else
// (1 + cos(pi (tau - T_peak) / (period - T_peak))) / 2; p_dia, p_sys linear from inlet to
// outlet. Defaults follow the seed: diastole 29 -> 26 mmHg, systole 110 -> 105 mmHg 0.3 s
// later, and ~47 mmHg at 0.19 s near the inlet.
struct WaveformOptions {
  double period_s = 0.8;
  double time_to_peak_s = 0.3;
  double onset_s = 0.09;          // time of the diastolic minimum at the inlet
  double diastolic_inlet_mmHg = 29.0, diastolic_outlet_mmHg = 26.0;
  double systolic_inlet_mmHg = 110.0, systolic_outlet_mmHg = 105.0;
  double wave_speed_m_per_s = 7.0;  // ~ Moens-Korteweg sqrt(E h / (2 rho R)) for 1 MPa
};

struct TubeModelOptions {
  TubeOptions tube;
  RegionOptions regions;
  StrapOptions strap;
  CollarOptions collar;
  WaveformOptions waveform;
};

// Empty if usable, else the first problem, naming the option (e.g. "tube.wall_mm: ...").
std::string validate(const TubeModelOptions& options);

// Position of a point relative to the tube: arc length s (mm, may fall outside
// [0, length] where the tube is continued straight along its end tangents) and distance r
// from the axis (mm).
struct TubeCoordinates {
  double s_mm = 0, r_mm = 0;
};

struct RegionInfo {
  double start_mm = 0, end_mm = 0;            // axial extent
  double core_start_mm = 0, core_end_mm = 0;  // where E == E_MPa exactly
  double E_MPa = 0;
  bool strapped = false;
};

class TubeModel {
 public:
  // Throws InvalidOption (message of validate()) if the options are unusable, including
  // a modulus too small for the pressure (the closed-form radius would diverge).
  explicit TubeModel(const TubeModelOptions& options);

  const TubeModelOptions& options() const { return options_; }
  const std::vector<RegionInfo>& regions() const { return regions_; }
  double length_mm() const { return options_.tube.length_mm; }
  double wall_mm() const { return options_.tube.wall_mm; }
  double collarCentre_mm() const { return collar_centre_mm_; }

  // Centreline point, unit tangent and the cross-section frame (e1 towards the outside of
  // the bend, e2 = tangent x e1) at arc length s (mm; straight continuation outside
  // [0, L]). A cross-section point at angle theta is C + r (cos theta e1 + sin theta e2).
  Vec3 centreline(double s_mm) const;
  Vec3 tangent(double s_mm) const;
  Vec3 crossSectionAxis1(double s_mm) const;
  Vec3 crossSectionAxis2(double s_mm) const;
  TubeCoordinates tubeCoordinates(const Vec3& point_lps_mm) const;

  double referenceRadius_mm(double s_mm) const;   // R_ref(s), inner
  double youngModulus_MPa(double s_mm) const;     // E(s), blended
  double pressure_mmHg(double s_mm, double t_s) const;
  // Normalised flow proxy in [-1, 1]: dw/dtau scaled by its maximum, at the local phase.
  double flowPhase(double s_mm, double t_s) const;
  double innerRadius_mm(double s_mm, double t_s) const;  // R(s, t), closed form above

  // Exact inverse of innerRadius_mm: the E that gives inner radius R at pressure p.
  double modulusFromRadius_MPa(double s_mm, double inner_radius_mm, double pressure_mmHg) const;

  // Strap and collar layers present at s (for rendering).
  bool strapped(double s_mm) const;
  bool underCollar(double s_mm) const;

 private:
  TubeModelOptions options_;
  std::vector<RegionInfo> regions_;
  std::vector<double> log_E_;
  double collar_centre_mm_ = 0;
  double strap_start_mm_ = 0;
};

// Throws InvalidOption(key, problem) for a validate() message "key: problem"; no-op if
// `why` is empty.
void throwIfInvalid(const std::string& why);

// Smooth partition weight: 0 below -1/2, 1 above +1/2, C1 cubic in between.
double smoothStep(double x);

}  // namespace arteria::phantom
