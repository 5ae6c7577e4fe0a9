// Triangle meshes of simple shapes (physical LPS mm), for templates, phantoms and tests.
#pragma once

#include "core/mesh.hpp"

namespace arteria {

// The lateral surface of a cylinder from axis point `p0` to `p1` (LPS mm) with `radius`
// (mm): `segments` nodes around, `rows` + 1 rings along the axis. Normals point away from
// the axis. Open ends unless `capped` (then each end gets a centre node and a fan, normals
// pointing outward, so the surface is closed).
TriangleMesh makeTube(const Vec3& p0, const Vec3& p1, double radius_mm, int segments, int rows,
                      bool capped = false);

// A UV sphere of `radius_mm` about `centre` with outward normals: `rings` latitude bands,
// `segments` longitudes.
TriangleMesh makeSphere(const Vec3& centre, double radius_mm, int rings, int segments);

// The centroid and the unit direction of largest spread (PCA) of a point cloud (LPS mm):
// the best-fit straight axis of a tube-like cloud. The direction's sign is Eigen's; callers
// that need a canonical sign choose it. Throws InvalidInput for fewer than 3 points.
struct PrincipalAxis {
  Vec3 centroid = Vec3::Zero();
  Vec3 direction = Vec3::UnitZ();
};
PrincipalAxis principalAxis(const std::vector<Vec3>& points_mm);

}  // namespace arteria
