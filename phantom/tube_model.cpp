#include "phantom/tube_model.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "core/error.hpp"

namespace arteria::phantom {

namespace {

constexpr double kPi = std::numbers::pi;

std::string problem(const std::string& key, const std::string& what) { return key + ": " + what; }

}  // namespace

void throwIfInvalid(const std::string& why) {
  if (why.empty()) return;
  const auto colon = why.find(':');
  if (colon == std::string::npos) throw InvalidOption("phantom", why);
  throw InvalidOption(why.substr(0, colon), why.substr(colon + 2));
}

double smoothStep(double x) {
  if (x <= -0.5) return 0.0;
  if (x >= 0.5) return 1.0;
  const double u = x + 0.5;
  return u * u * (3.0 - 2.0 * u);
}

std::string validate(const TubeModelOptions& o) {
  const auto& t = o.tube;
  const auto finite = [](double v) { return std::isfinite(v); };
  if (!finite(t.inner_diameter_mm) || t.inner_diameter_mm <= 0)
    return problem("tube.inner_diameter_mm", "must be positive");
  if (!finite(t.wall_mm) || t.wall_mm <= 0) return problem("tube.wall_mm", "must be positive");
  if (t.wall_mm >= t.inner_diameter_mm / 2)
    return problem("tube.wall_mm", "wall (" + fmt::format("{:.4g}", t.wall_mm) +
                                       " mm) must be thinner than the inner radius (" +
                                       fmt::format("{:.4g}", t.inner_diameter_mm / 2) +
                                       " mm) for the thin-walled law");
  if (!finite(t.length_mm) || t.length_mm <= 0) return problem("tube.length_mm", "must be positive");
  if (!finite(t.curvature_radius_mm) || t.curvature_radius_mm < 0 ||
      (t.curvature_radius_mm > 0 && t.curvature_radius_mm < t.length_mm))
    return problem("tube.curvature_radius_mm",
                   "must be 0 (straight) or at least the tube length (a gentle bend)");
  if (!finite(t.poisson) || t.poisson < 0 || t.poisson > 0.5)
    return problem("tube.poisson", "must be in [0, 0.5]");
  if (!finite(t.reference_pressure_mmHg))
    return problem("tube.reference_pressure_mmHg", "must be finite");

  const auto& r = o.regions;
  if (r.count < 1 || r.count > 1000) return problem("regions.count", "must be in [1, 1000]");
  if (!finite(r.E_MPa) || r.E_MPa <= 0) return problem("regions.E_MPa", "must be positive");
  if (!r.region_E_MPa.empty() && static_cast<int>(r.region_E_MPa.size()) != r.count)
    return problem("regions.region_E_MPa", "has " + std::to_string(r.region_E_MPa.size()) +
                                               " values for " + std::to_string(r.count) +
                                               " regions");
  for (std::size_t k = 0; k < r.region_E_MPa.size(); ++k)
    if (!finite(r.region_E_MPa[k]) || r.region_E_MPa[k] <= 0)
      return problem("regions.region_E_MPa", "value " + std::to_string(k) + " (" +
                                                 fmt::format("{:.4g}", r.region_E_MPa[k]) +
                                                 ") must be positive");
  if (!finite(r.transition_mm) || r.transition_mm < 0 || r.transition_mm >= t.length_mm / r.count)
    return problem("regions.transition_mm", "must be in [0, region length)");

  const auto& st = o.strap;
  if (st.regions < 0 || st.regions > r.count)
    return problem("strap.regions", "must be between 0 and regions.count");
  if (!finite(st.factor) || st.factor <= 0) return problem("strap.factor", "must be positive");
  if (!finite(st.thickness_mm) || st.thickness_mm < 0)
    return problem("strap.thickness_mm", "must be >= 0");

  const auto& c = o.collar;
  if (!finite(c.centre_mm) || c.centre_mm > t.length_mm)
    return problem("collar.centre_mm", "must be within the tube (negative: the middle)");
  if (!finite(c.length_mm) || c.length_mm <= 0) return problem("collar.length_mm", "must be positive");
  if (!finite(c.narrowing) || c.narrowing < 0 || c.narrowing >= 0.9)
    return problem("collar.narrowing", "must be in [0, 0.9)");
  if (!finite(c.thickness_mm) || c.thickness_mm < 0)
    return problem("collar.thickness_mm", "must be >= 0");

  const auto& w = o.waveform;
  if (!finite(w.period_s) || w.period_s <= 0) return problem("waveform.period_s", "must be positive");
  if (!finite(w.time_to_peak_s) || w.time_to_peak_s <= 0 || w.time_to_peak_s >= w.period_s)
    return problem("waveform.time_to_peak_s", "must be in (0, period_s)");
  if (!finite(w.onset_s)) return problem("waveform.onset_s", "must be finite");
  for (const auto& [key, value] :
       {std::pair{"waveform.diastolic_inlet_mmHg", w.diastolic_inlet_mmHg},
        std::pair{"waveform.diastolic_outlet_mmHg", w.diastolic_outlet_mmHg},
        std::pair{"waveform.systolic_inlet_mmHg", w.systolic_inlet_mmHg},
        std::pair{"waveform.systolic_outlet_mmHg", w.systolic_outlet_mmHg}})
    if (!finite(value)) return problem(key, "must be finite");
  if (w.systolic_inlet_mmHg < w.diastolic_inlet_mmHg ||
      w.systolic_outlet_mmHg < w.diastolic_outlet_mmHg)
    return problem("waveform.systolic_inlet_mmHg", "systolic pressure below diastolic");
  if (!finite(w.wave_speed_m_per_s) || w.wave_speed_m_per_s <= 0)
    return problem("waveform.wave_speed_m_per_s", "must be positive");

  // The closed-form radius diverges when (1 - nu/2) R dp / (E h) reaches 1; refuse
  // dilatations beyond 50 %, far outside the thin-walled small-increment regime anyway.
  double e_min = r.E_MPa;
  if (!r.region_E_MPa.empty())
    e_min = *std::min_element(r.region_E_MPa.begin(), r.region_E_MPa.end());
  const double p_max = std::max(w.systolic_inlet_mmHg, w.systolic_outlet_mmHg);
  const double load = (1 - t.poisson / 2) * (t.inner_diameter_mm / 2) *
                      (p_max - t.reference_pressure_mmHg) * kMPaPerMmHg / (e_min * t.wall_mm);
  if (load > 1.0 / 3.0)
    return problem("regions.E_MPa", "modulus " + fmt::format("{:.4g}", e_min) +
                                        " MPa is too small for the systolic pressure (radius "
                                        "would grow by more than 50 %)");
  return {};
}

TubeModel::TubeModel(const TubeModelOptions& options) : options_(options) {
  throwIfInvalid(validate(options_));
  const auto& r = options_.regions;
  const double L = options_.tube.length_mm;
  const double w = r.transition_mm;
  collar_centre_mm_ = options_.collar.centre_mm < 0 ? L / 2 : options_.collar.centre_mm;
  strap_start_mm_ = L * (r.count - options_.strap.regions) / r.count;
  for (int k = 0; k < r.count; ++k) {
    RegionInfo info;
    info.start_mm = L * k / r.count;
    info.end_mm = L * (k + 1) / r.count;
    info.core_start_mm = k == 0 ? 0.0 : info.start_mm + w / 2;
    info.core_end_mm = k == r.count - 1 ? L : info.end_mm - w / 2;
    info.strapped = k >= r.count - options_.strap.regions;
    info.E_MPa = r.region_E_MPa.empty() ? r.E_MPa * (info.strapped ? options_.strap.factor : 1.0)
                                        : r.region_E_MPa[k];
    regions_.push_back(info);
    log_E_.push_back(std::log(info.E_MPa));
  }
}

namespace {
double clampS(double s, double L) { return std::clamp(s, 0.0, L); }
}  // namespace

Vec3 TubeModel::centreline(double s) const {
  const double L = length_mm();
  const double rc = options_.tube.curvature_radius_mm;
  const double se = clampS(s, L);
  Vec3 c;
  if (rc == 0) {
    c = Vec3(0, 0, se - L / 2);
  } else {
    const double phi = (se - L / 2) / rc;
    c = Vec3(rc * (1 - std::cos(phi)), 0, rc * std::sin(phi));
  }
  return c + (s - se) * tangent(se);
}

Vec3 TubeModel::tangent(double s) const {
  const double rc = options_.tube.curvature_radius_mm;
  if (rc == 0) return Vec3(0, 0, 1);
  const double phi = (clampS(s, length_mm()) - length_mm() / 2) / rc;
  return Vec3(std::sin(phi), 0, std::cos(phi));
}

Vec3 TubeModel::crossSectionAxis1(double s) const {
  const double rc = options_.tube.curvature_radius_mm;
  if (rc == 0) return Vec3(-1, 0, 0);
  const double phi = (clampS(s, length_mm()) - length_mm() / 2) / rc;
  return Vec3(-std::cos(phi), 0, std::sin(phi));
}

Vec3 TubeModel::crossSectionAxis2(double) const { return Vec3(0, -1, 0); }

TubeCoordinates TubeModel::tubeCoordinates(const Vec3& p) const {
  const double L = length_mm();
  const double rc = options_.tube.curvature_radius_mm;
  if (rc == 0) return {p.z() + L / 2, std::hypot(p.x(), p.y())};
  const double phi = std::atan2(p.z(), rc - p.x());
  const double s = L / 2 + rc * phi;
  if (s >= 0 && s <= L) {
    const double rho = std::hypot(rc - p.x(), p.z());
    return {s, std::hypot(rho - rc, p.y())};
  }
  const double se = s < 0 ? 0.0 : L;
  const Vec3 ce = centreline(se);
  const Vec3 te = tangent(se);
  const double a = (p - ce).dot(te);
  return {se + a, (p - ce - a * te).norm()};
}

double TubeModel::referenceRadius_mm(double s) const {
  const double r0 = options_.tube.inner_diameter_mm / 2;
  const auto& c = options_.collar;
  const double d = clampS(s, length_mm()) - collar_centre_mm_;
  if (c.narrowing == 0 || std::abs(d) >= c.length_mm / 2) return r0;
  return r0 * (1 - c.narrowing * 0.5 * (1 + std::cos(2 * kPi * d / c.length_mm)));
}

double TubeModel::youngModulus_MPa(double s) const {
  const double se = clampS(s, length_mm());
  const double w = options_.regions.transition_mm;
  double log_e = log_E_[0];
  for (std::size_t k = 1; k < regions_.size(); ++k) {
    const double b = regions_[k].start_mm;
    const double weight = w == 0 ? (se >= b ? 1.0 : 0.0) : smoothStep((se - b) / w);
    log_e += (log_E_[k] - log_E_[k - 1]) * weight;
  }
  // Exactly E_k in a region's core: exp(log(E)) may differ from E in the last bit.
  for (std::size_t k = 0; k < regions_.size(); ++k)
    if (se >= regions_[k].core_start_mm && se <= regions_[k].core_end_mm) return regions_[k].E_MPa;
  return std::exp(log_e);
}

namespace {
// Phase in [0, period) of the waveform seen at s.
double localPhase(const WaveformOptions& w, double s, double t) {
  const double delay = s / (w.wave_speed_m_per_s * 1000.0);
  double tau = std::fmod(t - w.onset_s - delay, w.period_s);
  if (tau < 0) tau += w.period_s;
  return tau;
}
}  // namespace

double TubeModel::pressure_mmHg(double s, double t) const {
  const auto& w = options_.waveform;
  const double se = clampS(s, length_mm());
  const double f = se / length_mm();
  const double dia = w.diastolic_inlet_mmHg + f * (w.diastolic_outlet_mmHg - w.diastolic_inlet_mmHg);
  const double sys = w.systolic_inlet_mmHg + f * (w.systolic_outlet_mmHg - w.systolic_inlet_mmHg);
  const double tau = localPhase(w, se, t);
  const double tp = w.time_to_peak_s;
  const double shape = tau < tp ? 0.5 * (1 - std::cos(kPi * tau / tp))
                                : 0.5 * (1 + std::cos(kPi * (tau - tp) / (w.period_s - tp)));
  return dia + (sys - dia) * shape;
}

double TubeModel::flowPhase(double s, double t) const {
  const auto& w = options_.waveform;
  const double tau = localPhase(w, clampS(s, length_mm()), t);
  const double tp = w.time_to_peak_s;
  if (tau < tp) return std::sin(kPi * tau / tp);
  const double fall = w.period_s - tp;
  return -(tp / fall) * std::sin(kPi * (tau - tp) / fall);
}

double TubeModel::innerRadius_mm(double s, double t) const {
  const double nu = options_.tube.poisson;
  const double r_ref = referenceRadius_mm(s);
  const double dp = (pressure_mmHg(s, t) - options_.tube.reference_pressure_mmHg) * kMPaPerMmHg;
  return r_ref / (1 - (1 - nu / 2) * r_ref * dp / (youngModulus_MPa(s) * wall_mm()));
}

double TubeModel::modulusFromRadius_MPa(double s, double radius, double pressure) const {
  const double nu = options_.tube.poisson;
  const double r_ref = referenceRadius_mm(s);
  const double dp = (pressure - options_.tube.reference_pressure_mmHg) * kMPaPerMmHg;
  return (1 - nu / 2) * dp * radius * r_ref / (wall_mm() * (radius - r_ref));
}

bool TubeModel::strapped(double s) const {
  // The strap continues with the tube beyond the modelled outlet.
  return options_.strap.regions > 0 && options_.strap.thickness_mm > 0 && s >= strap_start_mm_;
}

bool TubeModel::underCollar(double s) const {
  return options_.collar.thickness_mm > 0 &&
         std::abs(s - collar_centre_mm_) < options_.collar.length_mm / 2;
}

}  // namespace arteria::phantom
