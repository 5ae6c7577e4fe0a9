#include "core/shapes.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "core/error.hpp"

namespace arteria {

namespace {

// Two unit vectors completing `axis` to a right-handed orthonormal frame.
std::pair<Vec3, Vec3> perpendicularFrame(const Vec3& axis) {
  const Vec3 helper = std::abs(axis.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 u = axis.cross(helper).normalized();
  return {u, axis.cross(u)};
}

}  // namespace

TriangleMesh makeTube(const Vec3& p0, const Vec3& p1, double radius_mm, int segments, int rows,
                      bool capped) {
  if (segments < 3 || rows < 1) throw InvalidOption("tube", "needs >= 3 segments and >= 1 row");
  if (!(radius_mm > 0)) throw InvalidOption("tube", "radius must be > 0 mm");
  const Vec3 axis = (p1 - p0).normalized();
  if (!axis.allFinite()) throw InvalidOption("tube", "axis end points coincide");
  const auto [u, v] = perpendicularFrame(axis);
  TriangleMesh m;
  for (int r = 0; r <= rows; ++r) {
    const Vec3 c = p0 + (p1 - p0) * (static_cast<double>(r) / rows);
    for (int s = 0; s < segments; ++s) {
      const double phi = 2.0 * std::numbers::pi * s / segments;
      m.points.push_back(c + radius_mm * (std::cos(phi) * u + std::sin(phi) * v));
    }
  }
  auto node = [&](int r, int s) { return r * segments + (s % segments); };
  // (u, v, axis) is right-handed, so (s, s+1, ring above) runs counter-clockwise seen from
  // outside: the normal points away from the axis.
  for (int r = 0; r < rows; ++r)
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({node(r, s), node(r, s + 1), node(r + 1, s + 1)});
      m.cells.push_back({node(r, s), node(r + 1, s + 1), node(r + 1, s)});
    }
  if (capped) {
    const int c0 = static_cast<int>(m.points.size());
    m.points.push_back(p0);
    m.points.push_back(p1);
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({c0, node(0, s + 1), node(0, s)});                  // faces −axis
      m.cells.push_back({c0 + 1, node(rows, s), node(rows, s + 1)});        // faces +axis
    }
  }
  return m;
}

TriangleMesh makeSphere(const Vec3& centre, double radius_mm, int rings, int segments) {
  if (rings < 2 || segments < 3) throw InvalidOption("sphere", "needs >= 2 rings, >= 3 segments");
  TriangleMesh m;
  m.points.push_back(centre + Vec3(0, 0, radius_mm));
  for (int r = 1; r < rings; ++r) {
    const double theta = std::numbers::pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2.0 * std::numbers::pi * s / segments;
      m.points.push_back(centre + radius_mm * Vec3(std::sin(theta) * std::cos(phi),
                                                   std::sin(theta) * std::sin(phi),
                                                   std::cos(theta)));
    }
  }
  m.points.push_back(centre - Vec3(0, 0, radius_mm));
  const int south = static_cast<int>(m.points.size()) - 1;
  auto node = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) m.cells.push_back({0, node(1, s), node(1, s + 1)});
  for (int r = 1; r < rings - 1; ++r)
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({node(r, s), node(r + 1, s), node(r + 1, s + 1)});
      m.cells.push_back({node(r, s), node(r + 1, s + 1), node(r, s + 1)});
    }
  for (int s = 0; s < segments; ++s)
    m.cells.push_back({south, node(rings - 1, s + 1), node(rings - 1, s)});
  return m;
}

PrincipalAxis principalAxis(const std::vector<Vec3>& points_mm) {
  if (points_mm.size() < 3) throw InvalidInput("axis", "needs at least 3 points");
  Vec3 centroid = Vec3::Zero();
  for (const auto& p : points_mm) centroid += p;
  centroid /= static_cast<double>(points_mm.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points_mm) scatter += (p - centroid) * (p - centroid).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  return {centroid, eig.eigenvectors().col(2)};
}

}  // namespace arteria
