#include "fsi/tube_wall_model.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/shapes.hpp"
#include "distance/surface_distance.hpp"

namespace arteria::fsi {

namespace {
constexpr double kPaPerMmHg = 133.322387415;
}

Axis fitAxis(const std::vector<Vec3>& points_mm) {
  const PrincipalAxis fit = principalAxis(points_mm);
  Vec3 direction = fit.direction.normalized();
  Eigen::Index largest;
  direction.cwiseAbs().maxCoeff(&largest);
  if (direction[largest] < 0) direction = -direction;
  return {fit.centroid, direction};
}

std::string TubeWallOptions::validate() const {
  if (!(wall_thickness_mm > 0)) return "wall thickness must be > 0 mm";
  if (!(poisson >= 0 && poisson < 0.5)) return "Poisson ratio must be in [0, 0.5)";
  if (!(e0_pa > 0) || !std::isfinite(e0_pa)) return "E0 must be > 0 Pa";
  if (!(period_s >= 0)) return "period must be >= 0 s";
  return {};
}

std::vector<int> regionsByAxialExtent(const std::vector<Vec3>& points_mm, const Axis& axis,
                                      int regions) {
  if (regions < 1) throw InvalidOption("regions", "must be >= 1");
  double lo = INFINITY, hi = -INFINITY;
  for (const auto& p : points_mm) {
    lo = std::min(lo, axis.axial(p));
    hi = std::max(hi, axis.axial(p));
  }
  std::vector<int> region(points_mm.size());
  const double width = (hi - lo) / regions;
  for (std::size_t i = 0; i < points_mm.size(); ++i)
    region[i] = width > 0 ? std::clamp(static_cast<int>((axis.axial(points_mm[i]) - lo) / width),
                                       0, regions - 1)
                          : 0;
  return region;
}

std::shared_ptr<const TubeWallData> makeTubeWallData(TriangleMesh reference,
                                                     std::vector<int> vertex_region, int regions,
                                                     PressureTable pressure,
                                                     SurfaceSeries surfaces,
                                                     const TubeWallOptions& options,
                                                     const Axis* axis) {
  const std::string& who = options.subject;
  if (auto why = options.validate(); !why.empty()) throw InvalidOption(who, why);
  if (auto why = validateMesh(reference); !why.empty()) throw InvalidInput(who, why);
  if (reference.points.empty()) throw InvalidInput(who, "reference wall has no nodes");
  if (vertex_region.size() != reference.points.size())
    throw InvalidInput(who, "region labels (" + std::to_string(vertex_region.size()) +
                                ") do not match the wall nodes (" +
                                std::to_string(reference.points.size()) + ")");
  std::vector<int> count(regions > 0 ? regions : 0, 0);
  for (int r : vertex_region) {
    if (r == kNoRegion) continue;
    if (r < 0 || r >= regions)
      throw InvalidInput(who, "region label " + std::to_string(r) + " outside 0.." +
                                  std::to_string(regions - 1));
    ++count[r];
  }
  for (int r = 0; r < regions; ++r)
    if (count[r] == 0) throw InvalidInput(who, "region " + std::to_string(r + 1) + " has no wall nodes");
  if (auto why = pressure.validate(); !why.empty()) throw InvalidInput("pressure data", why);
  if (surfaces.frameCount() == 0) throw InvalidInput("surfaces", "no frames");
  if (surfaces.time_s.size() != surfaces.frameCount())
    throw InvalidInput("surfaces", "frame times do not match the frames");
  const double t_first = surfaces.time_s.front(), t_last = surfaces.time_s.back();
  if (t_last < pressure.time_s.front() - 1e-9 || t_first > pressure.time_s.back() + 1e-9)
    throw InvalidInput("surfaces", "frame times [" + std::to_string(t_first) + ", " +
                                       std::to_string(t_last) +
                                       "] s do not overlap the pressure data [" +
                                       std::to_string(pressure.time_s.front()) + ", " +
                                       std::to_string(pressure.time_s.back()) + "] s");

  auto data = std::make_shared<TubeWallData>();
  data->axis = axis ? *axis : fitAxis(reference.points);
  const auto areas = lumpedVertexAreas(reference);
  data->lumped_area_mm2 = Eigen::Map<const Eigen::VectorXd>(areas.data(), areas.size());
  // Areas are computed on the whole wall (a node's share does not depend on its neighbours'
  // labels); unassigned nodes then weigh nothing in the observation.
  for (std::size_t i = 0; i < vertex_region.size(); ++i)
    if (vertex_region[i] == kNoRegion) data->lumped_area_mm2[i] = 0.0;
  data->reference = std::move(reference);
  data->vertex_region = std::move(vertex_region);
  data->regions = regions;
  data->pressure = std::move(pressure);
  data->options = options;
  SignedDistanceOptions sdf;
  sdf.subject = "segmented surface";
  data->fields.resize(surfaces.frameCount());
  for (std::size_t f = 0; f < surfaces.frameCount(); ++f)
    data->fields[f] = std::make_shared<SignedDistanceField>(surfaces.frame(f), sdf);
  data->surfaces = std::move(surfaces);
  return data;
}

TriangleMesh fittedReferenceWall(const SurfaceSeries& surfaces, const PressureTable& pressure,
                                 const Axis& axis, double time_s) {
  TriangleMesh wall = surfaces.frame(0);
  const std::size_t frames = surfaces.frameCount();
  const double n = static_cast<double>(frames);
  for (std::size_t i = 0; i < wall.points.size(); ++i) {
    double axial = 0;
    Vec3 direction = Vec3::Zero();
    std::vector<double> inverse_radius(frames);
    for (std::size_t f = 0; f < frames; ++f) {
      const Vec3& x = surfaces.points[f][i];
      const Vec3 r = axis.radial(x);
      if (!(r.norm() > 0))
        throw InvalidInput("surfaces", "node " + std::to_string(i) + " lies on the axis in frame " +
                                           std::to_string(f));
      axial += axis.axial(x) / n;
      direction += r.normalized();
      inverse_radius[f] = 1.0 / r.norm();
    }
    const auto where = pressure.axialWeights(axial, axis.point, axis.direction);
    double p_mean = 0, y_mean = 0;
    std::vector<double> p(frames);
    for (std::size_t f = 0; f < frames; ++f) {
      p[f] = pressure.at(surfaces.time_s[f], where);
      p_mean += p[f] / n, y_mean += inverse_radius[f] / n;
    }
    double spp = 0, spy = 0;
    for (std::size_t f = 0; f < frames; ++f)
      spp += (p[f] - p_mean) * (p[f] - p_mean), spy += (p[f] - p_mean) * (inverse_radius[f] - y_mean);
    const double slope = spp > 0 ? spy / spp : 0.0;  // constant pressure: the mean
    const double radius = 1.0 / (y_mean + slope * (pressure.at(time_s, where) - p_mean));
    wall.points[i] = axis.point + axial * axis.direction + radius * direction.normalized();
  }
  return wall;
}

TubeWallModel::TubeWallModel(std::shared_ptr<const TubeWallData> data, Eigen::VectorXd theta0,
                             double gamma)
    : data_(std::move(data)), theta_(std::move(theta0)), time_(data_->options.reference_time_s) {
  if (theta_.size() != data_->regions)
    throw InvalidInput(data_->options.subject, "initial θ has " + std::to_string(theta_.size()) +
                                                   " values for " +
                                                   std::to_string(data_->regions) + " regions");
  if (!(gamma > 0)) throw InvalidOption("gamma", "must be > 0");
  const auto& ref = data_->reference;
  const std::size_t n = ref.points.size();
  direction_.resize(n);
  radius_.resize(n);
  probe_weights_.resize(n);
  reference_pressure_.resize(n);
  std::vector<Vec3> normal(n, Vec3::Zero());
  if (data_->options.direction == RadialDirection::SurfaceNormal)
    for (const auto& t : ref.cells) {
      // Area-weighted: the cross product's length is twice the triangle's area.
      const Vec3 c = (ref.points[t[1]] - ref.points[t[0]]).cross(ref.points[t[2]] - ref.points[t[0]]);
      for (int v : t) normal[v] += c;
    }
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 r = data_->axis.radial(ref.points[i]);
    radius_[i] = r.norm();
    probe_weights_[i] = data_->pressure.axialWeights(data_->axis.axial(ref.points[i]),
                                                     data_->axis.point, data_->axis.direction);
    reference_pressure_[i] = data_->pressure.at(data_->options.reference_time_s, probe_weights_[i]);
    const Vec3 d = data_->options.direction == RadialDirection::SurfaceNormal ? normal[i] : r;
    if (!(d.norm() > 0))
      throw InvalidInput(data_->options.subject,
                         "node " + std::to_string(i) + " has no radial direction (on the axis?)");
    direction_[i] = d.normalized();
  }
  weight_ = std::make_shared<assimilation::DiagonalWeight>(gamma * data_->lumped_area_mm2);
  position_ = positions(theta_, time_);
}

double TubeWallModel::phase(double time) const {
  const double period = data_->options.period_s;
  if (period <= 0) return time;
  const double t0 = data_->surfaces.time_s.front();
  double shifted = std::fmod(time - t0, period);
  if (shifted < 0) shifted += period;
  // Times a hair below a whole number of periods belong to the next cycle's start.
  if (period - shifted < 1e-9 * std::max(1.0, period)) shifted = 0;
  return t0 + shifted;
}

std::vector<Vec3> TubeWallModel::positions(const Eigen::VectorXd& theta, double time) const {
  const auto& o = data_->options;
  const double t = phase(time);
  const double c = (1.0 - 0.5 * o.poisson) / o.wall_thickness_mm;
  std::vector<Vec3> x(nodes());
  for (std::size_t i = 0; i < nodes(); ++i) {
    if (data_->vertex_region[i] == kNoRegion) {
      x[i] = data_->reference.points[i];
      continue;
    }
    const double dp_pa =
        kPaPerMmHg * (data_->pressure.at(t, probe_weights_[i]) - reference_pressure_[i]);
    const double e_pa = o.e0_pa * std::exp2(theta[data_->vertex_region[i]]);
    // dR/R = c R dp / E integrated from R0 at the reference pressure. A sigma point far
    // out in θ can make the wall so soft that the closed form diverges; the floor keeps
    // the particle finite (at 20 R0) so the filter can still weigh it.
    const double r0 = radius_[i];
    const double denominator = std::max(1.0 - c * r0 * dp_pa / e_pa, 0.05);
    x[i] = data_->reference.points[i] + (r0 / denominator - r0) * direction_[i];
  }
  return x;
}

void TubeWallModel::getState(std::span<double> x) const {
  const std::size_t n = nodes();
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) x[3 * i + c] = position_[i][c];
  for (int k = 0; k < data_->regions; ++k) x[3 * n + k] = theta_[k];
}

void TubeWallModel::setState(std::span<const double> x, double time) {
  const std::size_t n = nodes();
  for (std::size_t i = 0; i < n; ++i) position_[i] = Vec3(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
  for (int k = 0; k < data_->regions; ++k) theta_[k] = x[3 * n + k];
  time_ = time;
}

void TubeWallModel::advanceTo(double time) {
  // Quasi-static: the wall is where the current θ and pressure put it.
  position_ = positions(theta_, time);
  time_ = time;
}

int TubeWallModel::frameAt(double time) const {
  const double t = phase(time);
  const auto& times = data_->surfaces.time_s;
  for (std::size_t f = 0; f < times.size(); ++f)
    if (std::abs(times[f] - t) < 1e-7) return static_cast<int>(f);
  return -1;
}

bool TubeWallModel::hasData(double time) const { return frameAt(time) >= 0; }

void TubeWallModel::observe(std::span<double> z) const {
  int f = frameAt(time_);
  std::shared_ptr<const SignedDistanceField> field;
  if (f >= 0) {
    field = data_->fields[f];
  } else {
    // Between frames: the surface interpolated linearly in time (same topology).
    const auto& s = data_->surfaces;
    const double t = std::clamp(phase(time_), s.time_s.front(), s.time_s.back());
    const auto upper = std::upper_bound(s.time_s.begin(), s.time_s.end(), t);
    const std::size_t b = std::min<std::size_t>(upper - s.time_s.begin(), s.frameCount() - 1);
    const std::size_t a = b > 0 ? b - 1 : 0;
    const double w = b > a ? (t - s.time_s[a]) / (s.time_s[b] - s.time_s[a]) : 0.0;
    TriangleMesh m = s.frame(a);
    for (std::size_t i = 0; i < m.points.size(); ++i)
      m.points[i] = (1 - w) * s.points[a][i] + w * s.points[b][i];
    field = std::make_shared<SignedDistanceField>(m);
  }
  const auto d = field->signedDistances(position_);
  std::copy(d.begin(), d.end(), z.begin());
}

std::shared_ptr<const assimilation::ObservationWeight> TubeWallModel::weight(double) const {
  return weight_;
}

}  // namespace arteria::fsi
