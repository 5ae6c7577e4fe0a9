// Synthetic registration problems with known answers, shared by the unit tests and the
// benchmark pair generator. Objects are analytic functions of the LPS position, so a
// "pulled back" reference R(x) = f(x + u(x)) is exact (no interpolation error) and the
// true transform is T(x) = x + u(x).
#pragma once

#include <cmath>
#include <functional>
#include <random>

#include "core/image.hpp"

namespace arteria::testing {

using Field = std::function<Vec3(const Vec3&)>;
using Object = std::function<double(const Vec3&)>;

inline double smoothStep(double signed_distance_mm, double width_mm) {
  return 0.5 * (1 + std::tanh(signed_distance_mm / width_mm));
}

// Bright ellipsoidal blobs of different sizes and intensities inside a dim body.
inline Object blobPhantom(const Vec3& centre, double radius_mm, double edge_mm = 1.0) {
  return [=](const Vec3& p) -> double {
    const Vec3 d = p - centre;
    double v = 0.3 * smoothStep(radius_mm - d.norm(), edge_mm);
    const Vec3 c[4] = {{0.35, 0.1, 0.0}, {-0.3, 0.25, 0.2}, {0.0, -0.35, -0.15}, {-0.1, -0.05, 0.4}};
    const double r[4] = {0.22, 0.18, 0.25, 0.15}, a[4] = {0.7, 0.5, 0.6, 0.4};
    for (int i = 0; i < 4; ++i) {
      const Vec3 q = (d - c[i] * radius_mm).cwiseQuotient(Vec3(1.0, 0.8, 1.2));
      v += a[i] * smoothStep(r[i] * radius_mm - q.norm(), edge_mm);
    }
    return v;
  };
}

// A vessel-like tube along the third axis: bright lumen, brighter 1.5 mm wall, dim tissue.
inline Object tubePhantom(const Vec3& centre, double lumen_radius_mm, double edge_mm = 1.0) {
  return [=](const Vec3& p) -> double {
    const Vec3 d = p - centre;
    const double r = std::hypot(d[0], d[1] * 1.1);
    const double wall = smoothStep(lumen_radius_mm + 1.5 - r, edge_mm);
    const double lumen = smoothStep(lumen_radius_mm - r, edge_mm);
    return 0.15 + 0.6 * lumen + 0.4 * (wall - lumen) + 0.1 * std::sin(d[2] * 0.3);
  };
}

// A smooth field with peak magnitude about `amplitude_mm` over a box of size `extent_mm`.
inline Field smoothField(const Vec3& centre, double extent_mm, double amplitude_mm) {
  return [=](const Vec3& p) -> Vec3 {
    const Vec3 q = (p - centre) * (M_PI / extent_mm);
    return Vec3(std::sin(q[0] + 0.3) * std::cos(q[1]) * std::cos(0.5 * q[2]),
                0.8 * std::cos(q[0] - 0.2) * std::sin(q[1] + 0.4) * std::cos(0.7 * q[2]),
                0.6 * std::cos(0.6 * q[0]) * std::cos(q[1]) * std::sin(q[2] + 0.2)) *
           amplitude_mm;
  };
}

// ±`amplitude` smooth multiplicative bias: 1 + amplitude·b(p), |b| ≤ 1.
inline std::function<double(const Vec3&)> smoothBias(const Vec3& centre, double extent_mm,
                                                     double amplitude) {
  return [=](const Vec3& p) -> double {
    const Vec3 q = (p - centre) / extent_mm;
    return 1 + amplitude * std::sin(2.2 * q[0] + 0.5) * std::cos(1.7 * q[1] - 0.3) *
                   std::cos(1.3 * q[2] + 0.2);
  };
}

inline ImageF sampleObject(const ImageGeometry& g, const std::function<double(const Vec3&)>& f) {
  ImageF out(g);
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i)
        out.at(i, j, k) = static_cast<float>(f(g.indexToPhysical(Vec3(i, j, k))));
  return out;
}

// Rician noise of standard deviation `sigma` per channel (magnitude MR).
inline void addRicianNoise(ImageF& image, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, sigma);
  for (float& v : image.data) {
    const double a = v + n(rng), b = n(rng);
    v = static_cast<float>(std::sqrt(a * a + b * b));
  }
}

inline ImageGeometry cubeGeometry(int n, double spacing_mm) {
  ImageGeometry g;
  g.size = {n, n, n};
  g.spacing = Vec3::Constant(spacing_mm);
  g.origin = Vec3::Constant(-(n - 1) * spacing_mm / 2);
  return g;
}

}  // namespace arteria::testing
