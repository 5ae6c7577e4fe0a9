// Internals of SignedDistanceField shared by the distance/ sources (not a public API).
#pragma once

#include <array>
#include <limits>
#include <vector>

#include "distance/mesh_distance.hpp"

namespace arteria {

// Bounding-volume hierarchy node in depth-first order: an inner node's left child is the
// next node, its right child is `first`; a leaf holds triangles [first, first + count).
struct BvhNode {
  double lo[3], hi[3];
  int first = 0;
  int count = 0;  // > 0: leaf
};

// Triangles in leaf order with their vertices inline, for cache locality.
struct PackedTriangle {
  Vec3 a, b, c;
  int id;     // index into the mesh's cells
  bool thin;  // sliver or needle: closest point by the robust path
};

// Far-field data of a node for the hierarchical winding number.
struct WindingNode {
  Vec3 centre;       // area-weighted centroid, mm
  Vec3 area_normal;  // sum of (area * unit normal), mm^2
  double radius;     // bound on |vertex - centre| over the node, mm
};

struct ClosestHit {
  double squared_distance = std::numeric_limits<double>::infinity();
  int triangle = -1;  // mesh cell index, -1 if none within the bound
  TriangleClosest local{};
};

struct SignedDistanceField::Impl {
  SignedDistanceOptions options;
  SurfaceTopology topology;
  SignRule rule = SignRule::Pseudonormal;
  std::vector<Vec3> points;
  std::vector<std::array<int, 3>> cells;   // original indices
  std::vector<int> weld;                   // canonical point index per point
  std::vector<Vec3> face_normal;           // unit, or zero for degenerate triangles
  std::vector<std::array<Vec3, 3>> edge_normal;  // per triangle edge k (k -> k+1), unnormalised
  std::vector<Vec3> vertex_normal;         // per canonical point, angle-weighted, unnormalised
  std::vector<BvhNode> nodes;
  std::vector<PackedTriangle> packed;
  std::vector<WindingNode> winding_nodes;

  // Closest triangle with squared distance <= max_squared (ties: lowest cell index, so the
  // answer does not depend on traversal order or the hint). `hint` is a cell index to try
  // first (a good upper bound speeds up pruning), or -1.
  ClosestHit closest(const Vec3& p, double max_squared = std::numeric_limits<double>::infinity(),
                     int hint = -1) const;
  double winding(const Vec3& p) const;
  double windingExact(const Vec3& p) const;
  bool insideByWinding(const Vec3& p) const;
  // Sign of the hit at p under `rule` (true: negative side).
  bool negative(const Vec3& p, const ClosestHit& hit) const;
  DistanceQuery toQuery(const Vec3& p, const ClosestHit& hit) const;
};

}  // namespace arteria
