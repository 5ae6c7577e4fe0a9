// Analytic test surfaces (LPS mm) for the distance tests and benchmarks: triangulated
// spheres and tubes (open or capped; both from core/shapes) and tori, outward-oriented
// (counter-clockwise seen from outside), with the deviation of the triangulation from the
// smooth shape known.
#pragma once

#include <cmath>
#include <numbers>

#include "core/mesh.hpp"
#include "core/shapes.hpp"

namespace arteria::test_surfaces {

// Latitude-longitude sphere: `rings` latitude bands, `segments` around; poles are single
// vertices. Closed, outward. core's makeSphere, in the argument order of these tests.
inline TriangleMesh sphere(double radius, int rings, int segments, const Vec3& centre = Vec3::Zero()) {
  return makeSphere(centre, radius, rings, segments);
}

// Tube around the z axis from z = 0 to z = length, `segments` around, `rows` along. Open
// (no caps) unless `capped`; normals point away from the axis. core's makeTube.
inline TriangleMesh tube(double radius, double length, int segments, int rows, bool capped = false) {
  return makeTube(Vec3::Zero(), Vec3(0, 0, length), radius, segments, rows, capped);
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
