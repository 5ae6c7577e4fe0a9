#include "distance/surface_distance.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "core/error.hpp"

namespace arteria {

std::vector<double> lumpedVertexAreas(const TriangleMesh& mesh) {
  std::vector<double> area(mesh.points.size(), 0.0);
  for (const auto& c : mesh.cells) {
    const Vec3 &a = mesh.points[c[0]], &b = mesh.points[c[1]], &p = mesh.points[c[2]];
    const double third = (b - a).cross(p - a).norm() / 6.0;
    for (int k = 0; k < 3; ++k) area[c[k]] += third;
  }
  return area;
}

SurfaceDistances surfaceDistances(const TriangleMesh& a, const SignedDistanceField& target) {
  if (const std::string why = validateMesh(a); !why.empty()) throw InvalidInput("surface A", why);
  SurfaceDistances r;
  r.sign = target.signRule();
  r.distance = target.signedDistances(a.points);
  r.area = lumpedVertexAreas(a);
  double total = 0, sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < r.distance.size(); ++i) {
    total += r.area[i];
    sum += r.area[i] * r.distance[i];
    sum2 += r.area[i] * r.distance[i] * r.distance[i];
    r.max_abs_mm = std::max(r.max_abs_mm, std::abs(r.distance[i]));
  }
  if (total > 0) {
    r.mean_mm = sum / total;
    r.rms_mm = std::sqrt(sum2 / total);
  }
  return r;
}

std::vector<double> sampleDistanceVolume(const ImageF& volume, std::span<const Vec3> points) {
  const ImageSampler sampler(volume, Interpolation::Linear, std::numeric_limits<float>::quiet_NaN());
  std::vector<double> out(points.size());
  tbb::parallel_for(std::size_t{0}, points.size(), [&](std::size_t i) { out[i] = sampler.value(points[i]); });
  return out;
}

}  // namespace arteria
