#include "phantom/mr_image.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "core/box_edge.hpp"
#include "core/error.hpp"

namespace arteria::phantom {

std::uint64_t splitMix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

Random::Random(std::uint64_t seed, std::uint64_t domain, std::uint64_t index)
    : engine_(splitMix64(splitMix64(seed) ^ splitMix64((domain << 40) ^ index))) {}

double Random::uniform() {
  return (static_cast<double>(engine_() >> 11) + 0.5) * 0x1.0p-53;
}

double Random::normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  const double radius = std::sqrt(-2.0 * std::log(uniform()));
  const double angle = 2.0 * std::numbers::pi * uniform();
  spare_ = radius * std::sin(angle);
  has_spare_ = true;
  return radius * std::cos(angle);
}

double sliceThickness_mm(const MrImageOptions& o) {
  return o.slice_thickness_mm > 0 ? o.slice_thickness_mm : o.spacing_mm.z();
}

double noiseSigma(const MrImageOptions& o) { return o.snr > 0 ? o.lumen / o.snr : 0.0; }

namespace {

Mat3 rotation(const Vec3& deg) {
  const Vec3 a = deg * std::numbers::pi / 180.0;
  const Eigen::AngleAxisd rx(a.x(), Vec3::UnitX()), ry(a.y(), Vec3::UnitY()),
      rz(a.z(), Vec3::UnitZ());
  return (rz * ry * rx).toRotationMatrix();
}

double outerLayer_mm(const TubeModel& m, double s) {
  if (m.underCollar(s)) return m.options().collar.thickness_mm;
  if (m.strapped(s)) return m.options().strap.thickness_mm;
  return 0.0;
}

// Inner radius and lumen signal tabulated along s for one frame: rendering evaluates
// them at ~10^8 points, and both are smooth, so linear interpolation on a 0.05 mm grid
// is exact to ~1e-5 mm.
struct FrameTable {
  double step = 0.05;
  std::vector<double> radius, lumen;
  double max_slope = 0;  // max |dR/ds|

  FrameTable(const TubeModel& m, const MrImageOptions& o, double t) {
    const int n = static_cast<int>(std::ceil(m.length_mm() / step)) + 1;
    step = m.length_mm() / (n - 1);
    radius.resize(n);
    lumen.resize(n);
    for (int i = 0; i < n; ++i) {
      const double s = i * step;
      radius[i] = m.innerRadius_mm(s, t);
      lumen[i] = o.lumen * (1.0 + o.flow_contrast * m.flowPhase(s, t));
      if (i > 0) max_slope = std::max(max_slope, std::abs(radius[i] - radius[i - 1]) / step);
    }
  }
  void at(double s, double& r, double& l) const {
    const double x = std::clamp(s / step, 0.0, static_cast<double>(radius.size() - 1));
    const std::size_t i = std::min(static_cast<std::size_t>(x), radius.size() - 2);
    const double f = x - i;
    r = radius[i] + f * (radius[i + 1] - radius[i]);
    l = lumen[i] + f * (lumen[i + 1] - lumen[i]);
  }
};

// Signal at distance r from the axis, seen through a sub-sample cell whose box response to
// a radial interface is `cell` (null: a point). Each radial interface (lumen | wall | layer |
// bath | air) is a step, and a cell straddling it takes the share of its box beyond the
// step (exact for a planar step; the interfaces' curvature over a sub-millimetre cell is
// negligible). Why: point sub-samples make a voxel's value a staircase of the interface
// radius — with 4×4 of them at 1.5 mm an interface along a grid axis moves the image only
// every 0.375 mm, more than the wall's whole pulsation in a stiff region; and a linear ramp
// across the cell's extent (the box response along a grid axis only) was off by up to 1/8
// of the contrast at diagonal interfaces, enough at the seed protocol's 3×3 cells of
// 1.8 × 2.5 mm pixels to bias the segmented radius by 0.05–0.1 mm.
double signalAt(const TubeModel& m, const MrImageOptions& o, double s, double r, double inner,
                double lumen, const BoxEdge* cell = nullptr) {
  const double wall_out = inner + m.wall_mm();
  const double layer_out = wall_out + outerLayer_mm(m, s);
  if (!cell) {
    if (r < inner) return lumen;
    if (r < wall_out) return o.wall;
    if (r < layer_out) return o.layer;
    return r < o.bath_radius_mm ? o.bath : o.air;
  }
  const auto beyond = [&](double edge) { return (*cell)(r - edge); };
  return lumen + (o.wall - lumen) * beyond(inner) + (o.layer - o.wall) * beyond(wall_out) +
         (o.bath - o.layer) * beyond(layer_out) + (o.air - o.bath) * beyond(o.bath_radius_mm);
}

// Box response of a cell with edge vectors `cell` to an interface normal to the radial
// direction `radial` (any length r > 0).
BoxEdge radialResponse(const std::array<Vec3, 3>& cell, const Vec3& radial, double r) {
  std::array<double, 3> w{};
  if (r > 0)
    for (int a = 0; a < 3; ++a) w[a] = std::abs(cell[a].dot(radial)) / r;
  return BoxEdge(w);
}

}  // namespace

std::string validate(const MrImageOptions& o, const TubeModel& m) {
  for (int a = 0; a < 3; ++a)
    if (o.size[a] < 1) return "image.size: must be positive";
  if (!o.spacing_mm.allFinite() || o.spacing_mm.minCoeff() <= 0)
    return "image.spacing_mm: must be positive";
  if (!std::isfinite(o.slice_thickness_mm) || o.slice_thickness_mm < 0)
    return "image.slice_thickness_mm: must be >= 0";
  if (!o.rotation_deg.allFinite()) return "image.rotation_deg: must be finite";
  if (!o.shift_mm.allFinite()) return "image.shift_mm: must be finite";
  if (o.frames < 1) return "image.frames: must be positive";
  if (!std::isfinite(o.frame_interval_s) || o.frame_interval_s < 0)
    return "image.frame_interval_s: must be >= 0";
  if (o.in_plane_supersampling < 1 || o.in_plane_supersampling > 16)
    return "image.in_plane_supersampling: must be in [1, 16]";
  if (!std::isfinite(o.through_plane_step_mm) || o.through_plane_step_mm <= 0)
    return "image.through_plane_step_mm: must be positive";
  if (!std::isfinite(o.snr) || o.snr < 0) return "image.snr: must be >= 0 (0 = no noise)";
  if (!std::isfinite(o.bias_amplitude) || o.bias_amplitude < 0 || o.bias_amplitude >= 1)
    return "image.bias_amplitude: must be in [0, 1)";
  if (!o.bias_direction.allFinite() || o.bias_direction.norm() == 0)
    return "image.bias_direction: must be a non-zero vector";
  if (!std::isfinite(o.flow_contrast) || std::abs(o.flow_contrast) >= 1)
    return "image.flow_contrast: must be in (-1, 1)";
  for (double v : {o.lumen, o.bath, o.wall, o.layer, o.air})
    if (!std::isfinite(v) || v < 0) return "image.lumen: signal levels must be >= 0";
  const double rc = m.options().tube.curvature_radius_mm;
  if (rc > 0 && o.bath_radius_mm >= rc / 2)
    return "image.bath_radius_mm: must be below half the tube's curvature radius";
  // The largest outer surface over a cycle must stay inside the bath.
  const auto& w = m.options().waveform;
  double outer = 0;
  for (int i = 0; i <= 200; ++i) {
    const double s = m.length_mm() * i / 200;
    for (int j = 0; j < 40; ++j)
      outer = std::max(outer, m.innerRadius_mm(s, w.period_s * j / 40) + m.wall_mm() +
                                  std::max(m.options().collar.thickness_mm,
                                           m.options().strap.thickness_mm));
  }
  if (!std::isfinite(o.bath_radius_mm) || o.bath_radius_mm <= outer + 1.0)
    return "image.bath_radius_mm: must exceed the tube's outer radius plus 1 mm (" +
           fmt::format("{:.4g}", outer + 1.0) + " mm)";
  return {};
}

ImageGeometry imageGeometry(const TubeModel& m, const MrImageOptions& o) {
  ImageGeometry g;
  g.size = o.size;
  g.spacing = o.spacing_mm;
  g.direction = rotation(o.rotation_deg);
  g.dimension = 3;
  // Centre of the centreline's extent (the midpoint of a bent tube is off its chord).
  const Vec3 centre = 0.25 * (m.centreline(0) + m.centreline(m.length_mm())) +
                      0.5 * m.centreline(m.length_mm() / 2);
  const Vec3 half_extent(0.5 * (o.size[0] - 1), 0.5 * (o.size[1] - 1), 0.5 * (o.size[2] - 1));
  g.origin = centre + o.shift_mm - g.indexToPhysicalMatrix() * half_extent;
  return g;
}

std::vector<double> frameTimes(const TubeModel& m, const MrImageOptions& o) {
  const double dt =
      o.frame_interval_s > 0 ? o.frame_interval_s : m.options().waveform.period_s / o.frames;
  std::vector<double> t(o.frames);
  for (int f = 0; f < o.frames; ++f) t[f] = f * dt;
  return t;
}

BiasField biasField(const ImageGeometry& g, const MrImageOptions& o) {
  BiasField b;
  b.centre_mm = g.indexToPhysical(
      Vec3(0.5 * (g.size[0] - 1), 0.5 * (g.size[1] - 1), 0.5 * (g.size[2] - 1)));
  b.direction = o.bias_direction.normalized();
  b.amplitude = o.bias_amplitude;
  double rho = 0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner((c & 1) ? g.size[0] - 1 : 0, (c & 2) ? g.size[1] - 1 : 0,
                      (c & 4) ? g.size[2] - 1 : 0);
    rho = std::max(rho, std::abs((g.indexToPhysical(corner) - b.centre_mm).dot(b.direction)));
  }
  b.half_range_mm = rho > 0 ? rho : 1.0;
  return b;
}

double tissueSignal(const TubeModel& m, const MrImageOptions& o, const Vec3& p, double t) {
  return tissueSignal(m, o, p, t, {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()});
}

double tissueSignal(const TubeModel& m, const MrImageOptions& o, const Vec3& p, double t,
                    const std::array<Vec3, 3>& cell) {
  const TubeCoordinates c = m.tubeCoordinates(p);
  const double lumen = o.lumen * (1.0 + o.flow_contrast * m.flowPhase(c.s_mm, t));
  const bool point = cell[0].isZero() && cell[1].isZero() && cell[2].isZero();
  const BoxEdge response = radialResponse(cell, p - m.centreline(c.s_mm), c.r_mm);
  return signalAt(m, o, c.s_mm, c.r_mm, m.innerRadius_mm(c.s_mm, t), lumen, point ? nullptr : &response);
}

ImageSeries renderCine(const TubeModel& m, const MrImageOptions& o, std::uint64_t seed,
                       const ProgressCallback& progress) {
  throwIfInvalid(validate(o, m));
  const ImageGeometry g = imageGeometry(m, o);
  const BiasField bias = biasField(g, o);
  const double sigma = noiseSigma(o);
  const double thickness = sliceThickness_mm(o);
  const int n_in = o.in_plane_supersampling;
  const int n_through = std::max(1, static_cast<int>(std::ceil(thickness / o.through_plane_step_mm)));
  const Mat3 to_mm = g.indexToPhysicalMatrix();
  const Vec3 slice_normal = g.direction.col(2);
  // A sub-sample's cell: its edge vectors (mm).
  const std::array<Vec3, 3> cell = {to_mm.col(0) / n_in, to_mm.col(1) / n_in,
                                    slice_normal * (thickness / n_through)};
  // Sub-samples of a voxel, as physical offsets from its centre.
  std::vector<Vec3> offsets;
  for (int c = 0; c < n_through; ++c)
    for (int b = 0; b < n_in; ++b)
      for (int a = 0; a < n_in; ++a)
        offsets.push_back(to_mm * Vec3((a + 0.5) / n_in - 0.5, (b + 0.5) / n_in - 0.5, 0) +
                          slice_normal * (((c + 0.5) / n_through - 0.5) * thickness));
  // A voxel whose support lies within one material is evaluated once, at its centre.
  // r (distance to the axis) is 1-Lipschitz; s is too for a straight tube, and grows at
  // most by rc / (rc - r) around a bend of radius rc (r < bath radius < rc / 2).
  const double rc = m.options().tube.curvature_radius_mm;
  const double half_diagonal = 0.5 * std::hypot(o.spacing_mm.x(), o.spacing_mm.y(), thickness) + 1e-9;
  const double half_diagonal_s = rc > 0 ? half_diagonal * rc / (rc - o.bath_radius_mm) : half_diagonal;
  const double collar_c = m.collarCentre_mm(), collar_half = m.options().collar.length_mm / 2;
  const double strap_start =
      m.length_mm() * (m.options().regions.count - m.options().strap.regions) /
      m.options().regions.count;

  ImageSeries series;
  series.time_s = frameTimes(m, o);
  const int frames = o.frames, nk = g.size[2];
  for (int f = 0; f < frames; ++f) {
    const double t = series.time_s[f];
    const FrameTable table(m, o, t);
    ImageF frame(g);
    tbb::parallel_for(0, nk, [&](int k) {
      Random rng(seed, 1, static_cast<std::uint64_t>(f) * nk + k);
      for (int j = 0; j < g.size[1]; ++j)
        for (int i = 0; i < g.size[0]; ++i) {
          const Vec3 centre = g.origin + to_mm * Vec3(i, j, k);
          const TubeCoordinates c = m.tubeCoordinates(centre);
          double inner, lumen;
          table.at(c.s_mm, inner, lumen);
          const double layer = outerLayer_mm(m, c.s_mm);
          const double reach = half_diagonal + half_diagonal_s * table.max_slope;
          const bool near_edge =
              std::abs(std::abs(c.s_mm - collar_c) - collar_half) < half_diagonal_s ||
              std::abs(c.s_mm - strap_start) < half_diagonal_s;
          const double gap = std::min(
              {std::abs(c.r_mm - inner), std::abs(c.r_mm - inner - m.wall_mm()),
               std::abs(c.r_mm - inner - m.wall_mm() - layer), std::abs(c.r_mm - o.bath_radius_mm)});
          double value;
          if (!near_edge && gap > reach) {
            value = signalAt(m, o, c.s_mm, c.r_mm, inner, lumen);
          } else {
            double sum = 0;
            for (const Vec3& d : offsets) {
              const Vec3 p = centre + d;
              const TubeCoordinates cs = m.tubeCoordinates(p);
              double r_in, l_in;
              table.at(cs.s_mm, r_in, l_in);
              const BoxEdge response = radialResponse(cell, p - m.centreline(cs.s_mm), cs.r_mm);
              sum += signalAt(m, o, cs.s_mm, cs.r_mm, r_in, l_in, &response);
            }
            value = sum / static_cast<double>(offsets.size());
          }
          value *= bias(centre);
          if (sigma > 0) {
            const double re = value + sigma * rng.normal();
            const double im = sigma * rng.normal();
            value = std::sqrt(re * re + im * im);
          }
          frame.at(i, j, k) = static_cast<float>(value);
        }
    });
    series.frames.push_back(std::move(frame));
    reportProgress(progress, static_cast<double>(f + 1) / frames, "rendering frames");
  }
  return series;
}

}  // namespace arteria::phantom
