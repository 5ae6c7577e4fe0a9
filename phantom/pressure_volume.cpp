#include "phantom/pressure_volume.hpp"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include "core/atomic_file.hpp"
#include <fmt/format.h>

#include "core/error.hpp"
#include "phantom/mr_image.hpp"

namespace arteria::phantom {

std::string validate(const PvTestOptions& o) {
  if (o.samples < 6 || o.samples > 100000) return "pv_test.samples: must be in [6, 100000]";
  if (!std::isfinite(o.p_min_mmHg) || !std::isfinite(o.p_max_mmHg) || o.p_max_mmHg <= o.p_min_mmHg)
    return "pv_test.p_max_mmHg: must exceed p_min_mmHg";
  if (!std::isfinite(o.length_mm) || o.length_mm <= 0) return "pv_test.length_mm: must be positive";
  if (!std::isfinite(o.pressure_noise_mmHg) || o.pressure_noise_mmHg < 0)
    return "pv_test.pressure_noise_mmHg: must be >= 0";
  if (!std::isfinite(o.volume_noise_mL) || o.volume_noise_mL < 0)
    return "pv_test.volume_noise_mL: must be >= 0";
  return {};
}

double pvTubeVolume_mL(const TubeModel& m, const PvTestOptions& o, double p) {
  const auto& t = m.options().tube;
  const double r0 = t.inner_diameter_mm / 2;
  const double dp = (p - t.reference_pressure_mmHg) * kMPaPerMmHg;
  const double r = r0 / (1 - (1 - t.poisson / 2) * r0 * dp / (m.options().regions.E_MPa * t.wall_mm));
  return std::numbers::pi * r * r * o.length_mm / 1000.0;
}

std::vector<PvSample> simulatePvTest(const TubeModel& m, const PvTestOptions& o,
                                     std::uint64_t seed) {
  throwIfInvalid(validate(o));
  Random rng(seed, 2, 0);
  std::vector<PvSample> out;
  for (int i = 0; i < o.samples; ++i) {
    const double p = o.p_min_mmHg + (o.p_max_mmHg - o.p_min_mmHg) * i / (o.samples - 1);
    const double v = pvTubeVolume_mL(m, o, p);
    const double np = rng.normal(), nv = rng.normal();
    out.push_back({p + o.pressure_noise_mmHg * np, v + o.volume_noise_mL * nv});
  }
  return out;
}

void writePvCsv(const std::filesystem::path& path, const std::vector<PvSample>& samples) {
  std::ostringstream s;
  s.precision(10);
  s << "pressure_mmHg,volume_mL\n";
  for (const auto& x : samples) s << x.pressure_mmHg << ',' << x.volume_mL << '\n';
  writeFileAtomically(path, s.str());
}

std::vector<PvSample> readPvCsv(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError(path, "cannot open");
  std::string line;
  if (!std::getline(in, line)) throw IoError(path, "empty file, expected header pressure_mmHg,volume_mL");
  const auto split = [](const std::string& l) {
    std::vector<std::string> cells;
    std::stringstream ss(l);
    std::string c;
    while (std::getline(ss, c, ',')) {
      c.erase(0, c.find_first_not_of(" \t\r"));
      c.erase(c.find_last_not_of(" \t\r") + 1);
      cells.push_back(c);
    }
    return cells;
  };
  const auto header = split(line);
  const auto column = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) throw IoError(path, "header has no column '" + name + "'");
    return static_cast<std::size_t>(it - header.begin());
  };
  const std::size_t cp = column("pressure_mmHg"), cv = column("volume_mL");
  std::vector<PvSample> out;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto cells = split(line);
    PvSample x;
    try {
      std::size_t used = 0;
      if (cells.size() <= std::max(cp, cv)) throw std::invalid_argument("short");
      x.pressure_mmHg = std::stod(cells[cp], &used);
      if (used != cells[cp].size()) throw std::invalid_argument("junk");
      x.volume_mL = std::stod(cells[cv], &used);
      if (used != cells[cv].size()) throw std::invalid_argument("junk");
    } catch (const std::exception&) {
      throw IoError(path, "line " + std::to_string(number) + ": expected two numbers, got '" + line + "'");
    }
    out.push_back(x);
  }
  return out;
}

double PvEstimate::volume_mL(double p) const {
  const double x = (p - centre_mmHg) / scale_mmHg;
  double v = 0;
  for (std::size_t k = coefficients.size(); k-- > 0;) v = v * x + coefficients[k];
  return v;
}

double PvEstimate::dVdp_mL_per_mmHg(double p) const {
  const double x = (p - centre_mmHg) / scale_mmHg;
  double d = 0;
  for (std::size_t k = coefficients.size(); k-- > 1;) d = d * x + k * coefficients[k];
  return d / scale_mmHg;
}

double pvModulus_MPa(double volume_mL, double dVdp, const PvEstimateOptions& o) {
  const double v_mm3 = volume_mL * 1000.0;
  const double dvdp_mm3_per_MPa = dVdp * 1000.0 / kMPaPerMmHg;
  return (2 - o.poisson) * std::pow(v_mm3, 1.5) /
         (std::sqrt(std::numbers::pi * o.length_mm) * dvdp_mm3_per_MPa * o.thickness_mm);
}

PvEstimate estimatePvModulus(const std::vector<PvSample>& samples, const PvEstimateOptions& o) {
  if (!(o.length_mm > 0) || !std::isfinite(o.length_mm))
    throw InvalidOption("--length", "must be a positive length in mm");
  if (!(o.thickness_mm > 0) || !std::isfinite(o.thickness_mm))
    throw InvalidOption("--thickness", "must be a positive thickness in mm");
  if (!(o.poisson >= 0 && o.poisson <= 0.5)) throw InvalidOption("--poisson", "must be in [0, 0.5]");
  if (o.order < 1 || o.order > 8) throw InvalidOption("--order", "must be in [1, 8]");
  if (!(o.table_step_mmHg > 0)) throw InvalidOption("--step", "must be positive");
  const int n = static_cast<int>(samples.size());
  if (n < o.order + 2)
    throw InvalidInput("pressure-volume data", std::to_string(n) + " samples are too few for a fit of order " +
                                                   std::to_string(o.order));
  double p_lo = samples[0].pressure_mmHg, p_hi = p_lo;
  for (const auto& s : samples) {
    if (!std::isfinite(s.pressure_mmHg) || !std::isfinite(s.volume_mL))
      throw InvalidInput("pressure-volume data", "non-finite sample");
    p_lo = std::min(p_lo, s.pressure_mmHg);
    p_hi = std::max(p_hi, s.pressure_mmHg);
  }
  if (!(p_hi > p_lo)) throw InvalidInput("pressure-volume data", "all pressures are equal");
  if (!std::isfinite(o.at_mmHg) || o.at_mmHg < p_lo || o.at_mmHg > p_hi)
    throw InvalidOption("--at", fmt::format("{:.4g}", o.at_mmHg) + " mmHg is outside the sampled range [" +
                                    fmt::format("{:.4g}", p_lo) + ", " + fmt::format("{:.4g}", p_hi) + "] mmHg");
  PvEstimate e;
  // Centred, scaled abscissa keeps the Vandermonde matrix well conditioned.
  e.centre_mmHg = 0.5 * (p_lo + p_hi);
  e.scale_mmHg = 0.5 * (p_hi - p_lo);
  Eigen::MatrixXd a(n, o.order + 1);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const double x = (samples[i].pressure_mmHg - e.centre_mmHg) / e.scale_mmHg;
    double xk = 1;
    for (int k = 0; k <= o.order; ++k, xk *= x) a(i, k) = xk;
    b(i) = samples[i].volume_mL;
  }
  const Eigen::VectorXd c = a.colPivHouseholderQr().solve(b);
  e.coefficients.assign(c.data(), c.data() + c.size());
  e.residual_rms_mL = std::sqrt((a * c - b).squaredNorm() / n);
  const auto row = [&](double p) {
    const double v = e.volume_mL(p), d = e.dVdp_mL_per_mmHg(p);
    return PvEstimateRow{p, v, d, d > 0 ? pvModulus_MPa(v, d, o) : std::nan("")};
  };
  const PvEstimateRow at = row(o.at_mmHg);
  if (!(at.dVdp_mL_per_mmHg > 0))
    throw InvalidInput("pressure-volume data", "the fitted volume does not increase with pressure at " +
                                                   fmt::format("{:.4g}", o.at_mmHg) + " mmHg");
  e.E_at_MPa = at.E_MPa;
  // Rows on multiples of the step, so tables of different data line up.
  const long first = static_cast<long>(std::ceil(p_lo / o.table_step_mmHg - 1e-9));
  const long last = static_cast<long>(std::floor(p_hi / o.table_step_mmHg + 1e-9));
  for (long i = first; i <= last; ++i) e.table.push_back(row(i * o.table_step_mmHg));
  return e;
}

}  // namespace arteria::phantom
