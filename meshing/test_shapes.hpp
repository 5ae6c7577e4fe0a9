// Analytic vessel surfaces for the meshing tests (LPS mm).
#pragma once

#include <cmath>

#include "core/mesh.hpp"

namespace arteria::testing {

// Open tube along +z from z = 0 to `length`, normals pointing away from the axis.
// `bend_radius_mm` > 0 bends the axis into an arc of that radius in the x-z plane
// (the same arc length), turning through length / bend_radius radians.
inline TriangleMesh makeVessel(double radius, double length, int segments, int rows,
                               double bend_radius_mm = 0) {
  TriangleMesh m;
  for (int k = 0; k <= rows; ++k) {
    const double s = length * k / rows;
    for (int i = 0; i < segments; ++i) {
      const double a = 2 * M_PI * i / segments;
      const double x = radius * std::cos(a), y = radius * std::sin(a);
      if (bend_radius_mm <= 0) {
        m.points.emplace_back(x, y, s);
      } else {
        const double phi = s / bend_radius_mm;  // axis point (R - R cos φ, 0, R sin φ)
        const double r = bend_radius_mm - x;    // distance from the bend centre
        m.points.emplace_back(bend_radius_mm - r * std::cos(phi), y, r * std::sin(phi));
      }
    }
  }
  auto id = [&](int k, int i) { return k * segments + (i % segments); };
  for (int k = 0; k < rows; ++k)
    for (int i = 0; i < segments; ++i) {
      m.cells.push_back({id(k, i), id(k, i + 1), id(k + 1, i + 1)});
      m.cells.push_back({id(k, i), id(k + 1, i + 1), id(k + 1, i)});
    }
  return m;
}

}  // namespace arteria::testing
