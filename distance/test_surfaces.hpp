// Analytic test surfaces (LPS mm) for the distance tests and benchmarks: triangulated
// spheres, tubes (open or capped) and tori, outward-oriented (counter-clockwise seen from
// outside), with the deviation of the triangulation from the smooth shape known.
#pragma once

#include <cmath>
#include <numbers>

#include "core/mesh.hpp"

namespace arteria::test_surfaces {

// Latitude-longitude sphere: `rings` latitude bands, `segments` around; poles are single
// vertices. Closed, outward.
inline TriangleMesh sphere(double radius, int rings, int segments, const Vec3& centre = Vec3::Zero()) {
  TriangleMesh m;
  const double pi = std::numbers::pi;
  m.points.push_back(centre + Vec3(0, 0, radius));
  for (int r = 1; r < rings; ++r) {
    const double theta = pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * pi * s / segments;
      m.points.push_back(centre + radius * Vec3(std::sin(theta) * std::cos(phi),
                                                std::sin(theta) * std::sin(phi), std::cos(theta)));
    }
  }
  m.points.push_back(centre + Vec3(0, 0, -radius));
  const int south = static_cast<int>(m.points.size()) - 1;
  auto at = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) m.cells.push_back({0, at(1, s), at(1, s + 1)});
  for (int r = 1; r + 1 < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({at(r, s), at(r + 1, s), at(r + 1, s + 1)});
      m.cells.push_back({at(r, s), at(r + 1, s + 1), at(r, s + 1)});
    }
  for (int s = 0; s < segments; ++s) m.cells.push_back({south, at(rings - 1, s + 1), at(rings - 1, s)});
  return m;
}

// Tube around the z axis from z = 0 to z = length, `segments` around, `rows` along. Open
// (no caps) unless `capped`; normals point away from the axis.
inline TriangleMesh tube(double radius, double length, int segments, int rows, bool capped = false) {
  TriangleMesh m;
  const double pi = std::numbers::pi;
  for (int r = 0; r <= rows; ++r)
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * pi * s / segments;
      m.points.push_back(Vec3(radius * std::cos(phi), radius * std::sin(phi), length * r / rows));
    }
  auto at = [&](int r, int s) { return r * segments + (s % segments); };
  for (int r = 0; r < rows; ++r)
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({at(r, s), at(r, s + 1), at(r + 1, s + 1)});
      m.cells.push_back({at(r, s), at(r + 1, s + 1), at(r + 1, s)});
    }
  if (capped) {
    const int bottom = static_cast<int>(m.points.size());
    m.points.push_back(Vec3(0, 0, 0));
    m.points.push_back(Vec3(0, 0, length));
    for (int s = 0; s < segments; ++s) {
      m.cells.push_back({bottom, at(0, s + 1), at(0, s)});
      m.cells.push_back({bottom + 1, at(rows, s), at(rows, s + 1)});
    }
  }
  return m;
}

// Torus around the z axis: major radius R, minor radius r. Closed, outward.
inline TriangleMesh torus(double R, double r, int major_segments, int minor_segments) {
  TriangleMesh m;
  const double pi = std::numbers::pi;
  for (int i = 0; i < major_segments; ++i)
    for (int j = 0; j < minor_segments; ++j) {
      const double u = 2 * pi * i / major_segments, v = 2 * pi * j / minor_segments;
      m.points.push_back(Vec3((R + r * std::cos(v)) * std::cos(u), (R + r * std::cos(v)) * std::sin(u),
                              r * std::sin(v)));
    }
  auto at = [&](int i, int j) { return (i % major_segments) * minor_segments + (j % minor_segments); };
  for (int i = 0; i < major_segments; ++i)
    for (int j = 0; j < minor_segments; ++j) {
      m.cells.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      m.cells.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  return m;
}

inline TriangleMesh flipped(TriangleMesh m) {
  for (auto& c : m.cells) std::swap(c[1], c[2]);
  return m;
}

// Largest distance between a chord of `segments` around a circle of `radius` and the circle.
inline double sagitta(double radius, int segments) {
  return radius * (1 - std::cos(std::numbers::pi / segments));
}

}  // namespace arteria::test_surfaces
