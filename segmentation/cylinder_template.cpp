#include "segmentation/cylinder_template.hpp"

#include <Eigen/Geometry>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include "core/error.hpp"

namespace arteria::segmentation {

namespace {

// A unit vector perpendicular to `a`, chosen from the coordinate axis least aligned with it.
Vec3 perpendicular(const Vec3& a) {
  Eigen::Index least = 0;
  a.cwiseAbs().minCoeff(&least);
  return a.cross(Vec3::Unit(least)).normalized();
}

double median(std::vector<double>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  if (v.size() % 2) return *mid;
  return 0.5 * (*mid + *std::max_element(v.begin(), mid));
}

// Fractions of a voxel's box in lumen, wall and bath, from n³ point samples.
struct Fractions {
  double lumen = 0, wall = 0, bath = 0;
};

class PartialVolume {
 public:
  PartialVolume(const ImageGeometry& g, const Cylinder& c, double wall_mm, int n)
      : g_(g), c_(c), axis_(c.axis()), wall_mm_(wall_mm), n_(n),
        m_(g.indexToPhysicalMatrix()) {
    // A 2D image has no extent along its third axis: sample its plane only.
    nk_ = g.size[2] == 1 && g.dimension == 2 ? 1 : n;
  }

  Fractions at(int i, int j, int k) const {
    Fractions f;
    const Vec3 centre = g_.indexToPhysical(Vec3(i, j, k));
    for (int a = 0; a < n_; ++a)
      for (int b = 0; b < n_; ++b)
        for (int s = 0; s < nk_; ++s) {
          const Vec3 offset((a + 0.5) / n_ - 0.5, (b + 0.5) / n_ - 0.5,
                            nk_ == 1 ? 0.0 : (s + 0.5) / nk_ - 0.5);
          const double r = radial(centre + m_ * offset);
          (r < c_.radius_mm ? f.lumen : r < c_.radius_mm + wall_mm_ ? f.wall : f.bath) += 1;
        }
    const double total = double(n_) * n_ * nk_;
    f.lumen /= total;
    f.wall /= total;
    f.bath /= total;
    return f;
  }

  double radial(const Vec3& p) const {
    const Vec3 d = p - c_.start_mm;
    return (d - d.dot(axis_) * axis_).norm();
  }
  double axial(const Vec3& p) const { return (p - c_.start_mm).dot(axis_); }
  // Half the extent of voxel (i,j,k)'s box along the radial direction at its centre: a
  // voxel with |r - edge| above this lies entirely on one side of the edge.
  double radialHalfExtent(const Vec3& centre) const {
    const Vec3 d = centre - c_.start_mm;
    Vec3 e = d - d.dot(axis_) * axis_;
    if (e.norm() < 1e-12) return 0.5 * g_.spacing.maxCoeff();
    e.normalize();
    return 0.5 * (m_.transpose() * e).cwiseAbs().sum();
  }

 private:
  const ImageGeometry& g_;
  const Cylinder& c_;
  Vec3 axis_;
  double wall_mm_;
  int n_, nk_;
  Mat3 m_;
};

}  // namespace

double Cylinder::radial_mm(const Vec3& p) const {
  const Vec3 a = axis();
  const Vec3 d = p - start_mm;
  return (d - d.dot(a) * a).norm();
}

Cylinder Cylinder::parse(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw InvalidOption("--cylinder", "'" + item + "' is not a number (expected x0,y0,z0,x1,y1,z1,r)");
    }
  }
  if (v.size() != 7)
    throw InvalidOption("--cylinder", "expected 7 numbers x0,y0,z0,x1,y1,z1,r (LPS mm), got " +
                                          std::to_string(v.size()));
  Cylinder c{Vec3(v[0], v[1], v[2]), Vec3(v[3], v[4], v[5]), v[6]};
  if (auto problem = c.validate(); !problem.empty()) throw InvalidOption("--cylinder", problem);
  return c;
}

std::string Cylinder::validate() const {
  if (!start_mm.allFinite() || !end_mm.allFinite() || !std::isfinite(radius_mm))
    return "non-finite value";
  if (radius_mm <= 0) return "radius must be positive";
  if (length_mm() < 1e-6) return "axis end points coincide";
  return {};
}

void requireCylinderInside(const Cylinder& cylinder, const ImageGeometry& geometry,
                           const std::string& subject) {
  const Vec3 e1 = perpendicular(cylinder.axis());
  const Vec3 e2 = cylinder.axis().cross(e1);
  for (const Vec3& end : {cylinder.start_mm, cylinder.end_mm})
    for (int q = -1; q < 4; ++q) {
      const double angle = q * std::numbers::pi / 2;
      const Vec3 p = q < 0 ? end : end + cylinder.radius_mm * (std::cos(angle) * e1 + std::sin(angle) * e2);
      const Vec3 index = geometry.physicalToIndex(p);
      for (int a = 0; a < geometry.dimension; ++a)
        if (index[a] < -0.5 || index[a] > geometry.size[a] - 0.5) {
          std::ostringstream msg;
          const Eigen::IOFormat csv(Eigen::StreamPrecision, Eigen::DontAlignCols, ",", ",");
          msg << "cylinder (" << cylinder.start_mm.format(csv) << ") to ("
              << cylinder.end_mm.format(csv) << ") radius " << cylinder.radius_mm 
              << " mm lies outside the image (point (" << p.format(csv)
              << ") mm is at voxel index (" << index.format(csv) << "))";
          throw InvalidInput(subject, msg.str());
        }
    }
}

std::string TemplateOptions::validate() const {
  if (!(wall_mm > 0)) return "wall_mm must be positive";
  if (!(bath_shell_mm > 0)) return "bath_shell_mm must be positive";
  if (supersampling < 1 || supersampling > 16) return "supersampling must be in 1..16";
  return {};
}

std::string CylinderMeshOptions::validate() const {
  if (!(edge_mm > 0)) return "edge_mm must be positive";
  return {};
}

TissueIntensities estimateTissueIntensities(const ImageF& image, const Cylinder& cylinder,
                                            const TemplateOptions& options) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("template", p);
  const ImageGeometry& g = image.geometry;
  const PartialVolume pv(g, cylinder, options.wall_mm, options.supersampling);
  const double R = cylinder.radius_mm, outer = R + options.wall_mm, L = cylinder.length_mm();
  // Voxels near the lumen edge are classified by partial volume; their positions are
  // gathered first so that the wall estimate can use the lumen and bath medians.
  std::vector<double> lumen, bath;
  std::vector<std::array<int, 3>> edge;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.indexToPhysical(Vec3(i, j, k));
        const double t = pv.axial(p);
        if (t < 0 || t > L) continue;
        const double r = pv.radial(p), half = pv.radialHalfExtent(p);
        const double value = image.at(i, j, k);
        if (!std::isfinite(value)) continue;
        if (r + half < R)
          lumen.push_back(value);
        else if (r - half > outer && r < outer + options.bath_shell_mm)
          bath.push_back(value);
        else if (r - half < outer && r + half > R)
          edge.push_back({i, j, k});
      }
  TissueIntensities out;
  out.lumen_voxels = lumen.size();
  out.bath_voxels = bath.size();
  if (!lumen.empty()) out.lumen = median(lumen);
  if (!bath.empty()) out.bath = median(bath);
  std::vector<double> wall;
  for (const auto& [i, j, k] : edge) {
    const Fractions f = pv.at(i, j, k);
    if (f.wall < 0.25) continue;
    wall.push_back((image.at(i, j, k) - f.lumen * out.lumen - f.bath * out.bath) / f.wall);
  }
  out.wall_voxels = wall.size();
  if (!wall.empty()) out.wall = median(wall);
  return out;
}

ImageF makeCylinderImage(const ImageGeometry& geometry, const Cylinder& cylinder,
                         const TissueIntensities& intensities, const TemplateOptions& options) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("template", p);
  if (auto p = cylinder.validate(); !p.empty()) throw InvalidInput("cylinder", p);
  ImageF out(geometry);
  const PartialVolume pv(geometry, cylinder, options.wall_mm, options.supersampling);
  const double R = cylinder.radius_mm, outer = R + options.wall_mm;
  tbb::parallel_for(tbb::blocked_range<int>(0, geometry.size[2]), [&](const auto& range) {
    for (int k = range.begin(); k < range.end(); ++k)
      for (int j = 0; j < geometry.size[1]; ++j)
        for (int i = 0; i < geometry.size[0]; ++i) {
          const Vec3 p = geometry.indexToPhysical(Vec3(i, j, k));
          const double r = pv.radial(p), half = pv.radialHalfExtent(p);
          Fractions f;
          if (r + half < R)
            f.lumen = 1;
          else if (r - half > outer)
            f.bath = 1;
          else
            f = pv.at(i, j, k);
          out.at(i, j, k) = static_cast<float>(f.lumen * intensities.lumen +
                                               f.wall * intensities.wall +
                                               f.bath * intensities.bath);
        }
  });
  return out;
}

TriangleMesh makeCylinderMesh(const Cylinder& cylinder, const CylinderMeshOptions& options) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("mesh", p);
  if (auto p = cylinder.validate(); !p.empty()) throw InvalidInput("cylinder", p);
  const Vec3 a = cylinder.axis(), e1 = perpendicular(a), e2 = a.cross(e1);
  const double R = cylinder.radius_mm, L = cylinder.length_mm();
  const int around = std::max(8, static_cast<int>(std::lround(2 * std::numbers::pi * R / options.edge_mm)));
  const int segments = std::max(1, static_cast<int>(std::lround(L / options.edge_mm)));
  TriangleMesh mesh;
  DataArray ring;
  ring.integer = true;
  for (int j = 0; j <= segments; ++j)
    for (int i = 0; i < around; ++i) {
      const double theta = 2 * std::numbers::pi * i / around;
      mesh.points.push_back(cylinder.start_mm + (L * j / segments) * a +
                            R * (std::cos(theta) * e1 + std::sin(theta) * e2));
      ring.values.push_back(j);
    }
  auto node = [around](int j, int i) { return j * around + (i % around); };
  // (e_r, e_theta, a) is right-handed, so (ring j: i, i+1; ring j+1: i) is counter-clockwise
  // seen from outside.
  for (int j = 0; j < segments; ++j)
    for (int i = 0; i < around; ++i) {
      mesh.cells.push_back({node(j, i), node(j, i + 1), node(j + 1, i)});
      mesh.cells.push_back({node(j, i + 1), node(j + 1, i + 1), node(j + 1, i)});
    }
  if (options.capped) {
    const int first = static_cast<int>(mesh.points.size());
    mesh.points.push_back(cylinder.start_mm);
    mesh.points.push_back(cylinder.end_mm);
    ring.values.insert(ring.values.end(), {-1, -1});
    for (int i = 0; i < around; ++i) {
      mesh.cells.push_back({first, node(0, i + 1), node(0, i)});
      mesh.cells.push_back({first + 1, node(segments, i), node(segments, i + 1)});
    }
  }
  mesh.point_data["ring"] = std::move(ring);
  return mesh;
}

}  // namespace arteria::segmentation
