#include "phantom/phantom.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <numbers>
#include <sstream>

#include "core/error.hpp"

namespace arteria::phantom {

using nlohmann::json;

namespace {

// Calls f(section, key, field) for every option, in a fixed order: the single list that
// both serialisation and parsing use, so they cannot drift apart.
template <class Options, class F>
void visitFields(Options& o, F&& f) {
  auto& t = o.model.tube;
  f("tube", "inner_diameter_mm", t.inner_diameter_mm);
  f("tube", "wall_mm", t.wall_mm);
  f("tube", "length_mm", t.length_mm);
  f("tube", "curvature_radius_mm", t.curvature_radius_mm);
  f("tube", "poisson", t.poisson);
  f("tube", "reference_pressure_mmHg", t.reference_pressure_mmHg);
  auto& r = o.model.regions;
  f("regions", "count", r.count);
  f("regions", "E_MPa", r.E_MPa);
  f("regions", "region_E_MPa", r.region_E_MPa);
  f("regions", "transition_mm", r.transition_mm);
  auto& s = o.model.strap;
  f("strap", "regions", s.regions);
  f("strap", "factor", s.factor);
  f("strap", "thickness_mm", s.thickness_mm);
  auto& c = o.model.collar;
  f("collar", "centre_mm", c.centre_mm);
  f("collar", "length_mm", c.length_mm);
  f("collar", "narrowing", c.narrowing);
  f("collar", "thickness_mm", c.thickness_mm);
  auto& w = o.model.waveform;
  f("waveform", "period_s", w.period_s);
  f("waveform", "time_to_peak_s", w.time_to_peak_s);
  f("waveform", "onset_s", w.onset_s);
  f("waveform", "diastolic_inlet_mmHg", w.diastolic_inlet_mmHg);
  f("waveform", "diastolic_outlet_mmHg", w.diastolic_outlet_mmHg);
  f("waveform", "systolic_inlet_mmHg", w.systolic_inlet_mmHg);
  f("waveform", "systolic_outlet_mmHg", w.systolic_outlet_mmHg);
  f("waveform", "wave_speed_m_per_s", w.wave_speed_m_per_s);
  auto& i = o.image;
  f("image", "size", i.size);
  f("image", "spacing_mm", i.spacing_mm);
  f("image", "slice_thickness_mm", i.slice_thickness_mm);
  f("image", "rotation_deg", i.rotation_deg);
  f("image", "shift_mm", i.shift_mm);
  f("image", "frames", i.frames);
  f("image", "frame_interval_s", i.frame_interval_s);
  f("image", "in_plane_supersampling", i.in_plane_supersampling);
  f("image", "through_plane_step_mm", i.through_plane_step_mm);
  f("image", "lumen", i.lumen);
  f("image", "bath", i.bath);
  f("image", "wall", i.wall);
  f("image", "layer", i.layer);
  f("image", "air", i.air);
  f("image", "flow_contrast", i.flow_contrast);
  f("image", "bath_radius_mm", i.bath_radius_mm);
  f("image", "bias_amplitude", i.bias_amplitude);
  f("image", "bias_direction", i.bias_direction);
  f("image", "snr", i.snr);
  f("surfaces", "axial_spacing_mm", o.surfaces.axial_spacing_mm);
  f("surfaces", "nodes_around", o.surfaces.nodes_around);
  f("probes", "count", o.probes.count);
  f("probes", "spacing_mm", o.probes.spacing_mm);
  f("probes", "rate_hz", o.probes.rate_hz);
  auto& p = o.pv_test;
  f("pv_test", "samples", p.samples);
  f("pv_test", "p_min_mmHg", p.p_min_mmHg);
  f("pv_test", "p_max_mmHg", p.p_max_mmHg);
  f("pv_test", "length_mm", p.length_mm);
  f("pv_test", "pressure_noise_mmHg", p.pressure_noise_mmHg);
  f("pv_test", "volume_noise_mL", p.volume_noise_mL);
}

json toJsonValue(double v) { return v; }
json toJsonValue(int v) { return v; }
json toJsonValue(const std::vector<double>& v) { return v; }
json toJsonValue(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }
json toJsonValue(const std::array<int, 3>& v) { return json::array({v[0], v[1], v[2]}); }

void fromJsonValue(const json& j, double& v) {
  if (!j.is_number()) throw std::invalid_argument("expected a number");
  v = j.get<double>();
}
void fromJsonValue(const json& j, int& v) {
  if (!j.is_number_integer()) throw std::invalid_argument("expected an integer");
  v = j.get<int>();
}
void fromJsonValue(const json& j, std::vector<double>& v) {
  if (!j.is_array()) throw std::invalid_argument("expected an array of numbers");
  v.clear();
  for (const auto& x : j) {
    if (!x.is_number()) throw std::invalid_argument("expected an array of numbers");
    v.push_back(x.get<double>());
  }
}
void fromJsonValue(const json& j, Vec3& v) {
  if (!j.is_array() || j.size() != 3) throw std::invalid_argument("expected an array of 3 numbers");
  for (int a = 0; a < 3; ++a) {
    if (!j[a].is_number()) throw std::invalid_argument("expected an array of 3 numbers");
    v[a] = j[a].get<double>();
  }
}
void fromJsonValue(const json& j, std::array<int, 3>& v) {
  if (!j.is_array() || j.size() != 3) throw std::invalid_argument("expected an array of 3 integers");
  for (int a = 0; a < 3; ++a) {
    if (!j[a].is_number_integer()) throw std::invalid_argument("expected an array of 3 integers");
    v[a] = j[a].get<int>();
  }
}

std::string fmtMm(double v) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(3);
  s << v;
  return s.str();
}

}  // namespace

std::size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

std::string nearestKey(const std::string& key, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t best_d = std::string::npos;
  for (const auto& c : candidates)
    if (const std::size_t d = editDistance(key, c); d < best_d) {
      best_d = d;
      best = c;
    }
  return best;
}

PhantomOptions presetOptions(const std::string& name) {
  PhantomOptions o;
  if (name == "small") return o;
  if (name != "seed") throw InvalidOption("--preset", "unknown preset '" + name + "' (small, seed)");
  o.model.tube.length_mm = 240.0;
  o.model.regions.count = 10;
  o.model.strap.regions = 2;
  o.image.size = {36, 26, 13};
  o.image.spacing_mm = Vec3(1.8, 2.5, 20.0);
  o.image.slice_thickness_mm = 8.0;
  o.image.frames = 80;
  o.image.frame_interval_s = 0.01;
  o.image.in_plane_supersampling = 3;
  o.image.bath_radius_mm = 28.0;
  o.surfaces.axial_spacing_mm = 2.0;
  o.surfaces.nodes_around = 40;
  o.probes.count = 13;
  o.probes.spacing_mm = 20.0;
  return o;
}

json toJson(const PhantomOptions& options) {
  json j = json::object();
  visitFields(options, [&](const char* section, const char* key, const auto& v) {
    j[section][key] = toJsonValue(v);
  });
  return j;
}

void applyJson(const json& config, PhantomOptions& options) {
  if (!config.is_object()) throw InvalidOption("--config", "expected a JSON object");
  std::map<std::string, std::function<void(const json&)>> setters;
  std::vector<std::string> sections, keys;
  visitFields(options, [&](const char* section, const char* key, auto& v) {
    const std::string name = std::string(section) + "." + key;
    setters[name] = [&v](const json& j) { fromJsonValue(j, v); };
    keys.push_back(name);
    if (std::find(sections.begin(), sections.end(), section) == sections.end())
      sections.push_back(section);
  });
  for (const auto& [section, body] : config.items()) {
    if (std::find(sections.begin(), sections.end(), section) == sections.end())
      throw InvalidOption("config key '" + section + "'",
                          "unknown; did you mean '" + nearestKey(section, sections) + "'?");
    if (!body.is_object())
      throw InvalidOption("config key '" + section + "'", "expected an object of options");
    for (const auto& [key, value] : body.items()) {
      const std::string name = section + "." + key;
      const auto it = setters.find(name);
      if (it == setters.end())
        throw InvalidOption("config key '" + name + "'",
                            "unknown; did you mean '" + nearestKey(name, keys) + "'?");
      try {
        it->second(value);
      } catch (const std::exception& e) {
        throw InvalidOption("config key '" + name + "'", std::string(e.what()) + ", got " + value.dump());
      }
    }
  }
}

std::string validate(const PhantomOptions& o) {
  if (std::string why = validate(o.model); !why.empty()) return why;
  if (std::string why = validate(o.image, TubeModel(o.model)); !why.empty()) return why;
  if (!(o.surfaces.axial_spacing_mm > 0) || o.surfaces.axial_spacing_mm > o.model.tube.length_mm)
    return "surfaces.axial_spacing_mm: must be in (0, tube length]";
  if (o.surfaces.nodes_around < 3 || o.surfaces.nodes_around > 4096)
    return "surfaces.nodes_around: must be in [3, 4096]";
  if (o.probes.count < 1 || o.probes.count > 1000) return "probes.count: must be in [1, 1000]";
  if (!(o.probes.spacing_mm >= 0) ||
      o.probes.spacing_mm * (o.probes.count - 1) > o.model.tube.length_mm + 1e-9)
    return "probes.spacing_mm: probes must fit within the tube length";
  if (!(o.probes.rate_hz > 0) || o.probes.rate_hz > 1e6) return "probes.rate_hz: must be in (0, 1e6]";
  return validate(o.pv_test);
}

std::vector<double> truthRingPositions_mm(const TubeModel& m, const TruthSurfaceOptions& o) {
  const int rings = std::max(2, static_cast<int>(std::lround(m.length_mm() / o.axial_spacing_mm)) + 1);
  std::vector<double> s(rings);
  for (int i = 0; i < rings; ++i) s[i] = m.length_mm() * i / (rings - 1);
  return s;
}

SurfaceSeries truthSurfaces(const TubeModel& m, const TruthSurfaceOptions& o,
                            const std::vector<double>& times) {
  const std::vector<double> rings = truthRingPositions_mm(m, o);
  const int na = o.nodes_around, nr = static_cast<int>(rings.size());
  SurfaceSeries series;
  series.time_s = times;
  for (int i = 0; i + 1 < nr; ++i)
    for (int j = 0; j < na; ++j) {
      const int a = i * na + j, b = i * na + (j + 1) % na, c = a + na, d = b + na;
      // (e1, e2, tangent) is right-handed, so (a, b, d) turns outwards.
      series.triangles.push_back({a, b, d});
      series.triangles.push_back({a, d, c});
    }
  for (double t : times) {
    std::vector<Vec3> pts;
    pts.reserve(static_cast<std::size_t>(nr) * na);
    for (double s : rings) {
      const Vec3 c = m.centreline(s), e1 = m.crossSectionAxis1(s), e2 = m.crossSectionAxis2(s);
      const double r = m.innerRadius_mm(s, t);
      for (int j = 0; j < na; ++j) {
        const double theta = 2 * std::numbers::pi * j / na;
        pts.push_back(c + r * (std::cos(theta) * e1 + std::sin(theta) * e2));
      }
    }
    series.points.push_back(std::move(pts));
  }
  return series;
}

std::vector<double> probePositions_mm(const TubeModel& m, const ProbeOptions& o) {
  std::vector<double> s(o.count);
  const double L = m.length_mm();
  for (int i = 0; i < o.count; ++i) {
    if (o.count == 1)
      s[i] = L / 2;
    else if (o.spacing_mm == 0)
      s[i] = L * i / (o.count - 1);
    else
      s[i] = L / 2 + (i - 0.5 * (o.count - 1)) * o.spacing_mm;
  }
  return s;
}

std::string pressureCsv(const TubeModel& m, const ProbeOptions& o, const std::vector<double>& times) {
  const std::vector<double> s = probePositions_mm(m, o);
  const double dt = times.size() > 1 ? times[1] - times[0] : m.options().waveform.period_s;
  const double end = times.back() + dt;
  std::ostringstream out;
  out << "time_s";
  for (double x : s) out << ",p_mmHg@s=" << fmtMm(x) << "mm";
  out << '\n';
  out.precision(10);
  const long rows = std::lround(std::floor(end * o.rate_hz + 1e-9));
  for (long i = 0; i <= rows; ++i) {
    const double t = static_cast<double>(i) / o.rate_hz;
    out << t;
    for (double x : s) out << ',' << m.pressure_mmHg(x, t);
    out << '\n';
  }
  return out.str();
}

std::string probesCsv(const TubeModel& m, const ProbeOptions& o) {
  std::ostringstream out;
  out.precision(10);
  out << "x,y,z,s_mm\n";
  for (double s : probePositions_mm(m, o)) {
    const Vec3 p = m.centreline(s);
    out << p.x() << ',' << p.y() << ',' << p.z() << ',' << s << '\n';
  }
  return out.str();
}

json truthJson(const TubeModel& m, const PhantomOptions& o, std::uint64_t seed) {
  json j;
  j["format"] = "arteria-phantom truth 1";
  j["seed"] = seed;
  j["options"] = toJson(o);
  j["wall_law"] =
      "R(s,t) = R_ref(s) / (1 - (1 - nu/2) R_ref(s) (p(s,t) - p_ref) / (E(s) h)); p in MPa "
      "(1 mmHg = 133.322387415e-6 MPa), R and h in mm, E in MPa";
  j["waveform_law"] =
      "p(s,t) = p_dia(s) + (p_sys(s) - p_dia(s)) w(tau), tau = (t - onset_s - s/c) mod period_s, "
      "w = (1 - cos(pi tau/T_peak))/2 for tau < T_peak else (1 + cos(pi (tau - T_peak)/(period_s "
      "- T_peak)))/2; p_dia, p_sys linear in s from inlet to outlet";
  j["reference_radius_law"] =
      "R_ref(s) = D/2 (1 - narrowing (1 + cos(2 pi (s - centre)/length))/2) within the collar, "
      "D/2 elsewhere";
  j["collar_centre_mm"] = m.collarCentre_mm();
  json regions = json::array();
  for (std::size_t k = 0; k < m.regions().size(); ++k) {
    const auto& r = m.regions()[k];
    regions.push_back({{"index", k}, {"start_mm", r.start_mm}, {"end_mm", r.end_mm},
                       {"core_start_mm", r.core_start_mm}, {"core_end_mm", r.core_end_mm},
                       {"E_MPa", r.E_MPa}, {"strapped", r.strapped}});
  }
  j["regions"] = regions;
  const ImageGeometry g = imageGeometry(m, o.image);
  const auto vec = [](const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); };
  json grid;
  grid["size"] = json::array({g.size[0], g.size[1], g.size[2]});
  grid["origin_lps_mm"] = vec(g.origin);
  grid["spacing_mm"] = vec(g.spacing);
  grid["direction_columns"] = json::array({vec(g.direction.col(0)), vec(g.direction.col(1)),
                                           vec(g.direction.col(2))});
  grid["slice_thickness_mm"] = sliceThickness_mm(o.image);
  grid["frame_times_s"] = frameTimes(m, o.image);
  grid["noise_sigma"] = noiseSigma(o.image);
  const BiasField b = biasField(g, o.image);
  grid["bias"] = {{"centre_lps_mm", vec(b.centre_mm)}, {"direction", vec(b.direction)},
                  {"half_range_mm", b.half_range_mm}, {"amplitude", b.amplitude},
                  {"law", "b(x) = 1 + amplitude (x - centre) . direction / half_range_mm"}};
  j["image"] = grid;
  const auto rings = truthRingPositions_mm(m, o.surfaces);
  j["surfaces"] = {{"rings", rings.size()},
                   {"nodes_around", o.surfaces.nodes_around},
                   {"ring_s_mm", rings},
                   {"node_order", "node = ring * nodes_around + j, angle 2 pi j / nodes_around"}};
  json probes = json::array();
  for (double s : probePositions_mm(m, o.probes))
    probes.push_back({{"s_mm", s}, {"lps_mm", vec(m.centreline(s))}});
  j["probes"] = probes;
  j["pv_test"] = {{"E_MPa", o.model.regions.E_MPa},
                  {"length_mm", o.pv_test.length_mm},
                  {"thickness_mm", o.model.tube.wall_mm},
                  {"poisson", o.model.tube.poisson},
                  {"volume_at_47mmHg_mL", pvTubeVolume_mL(m, o.pv_test, 47.0)}};
  return j;
}

}  // namespace arteria::phantom
