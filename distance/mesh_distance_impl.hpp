// Internals of SignedDistanceField shared by the distance/ sources (not a public API).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <span>
#include <utility>
#include <vector>

#include "distance/mesh_distance.hpp"

namespace arteria {

// Bounding-volume hierarchy node, 32 bytes. Siblings are stored side by side in one 64-byte
// pair, so the two boxes tested at an inner node arrive in one cache line. The boxes are
// floats rounded outward (one float step beyond the double box): half the memory of double
// boxes, and still a conservative bound, since the float step dwarfs the rounding of the box
// distance computed in double.
struct BvhNode {
  float lo[3], hi[3];
  int first = 0;  // inner: left child (right child: first + 1); leaf: first packed triangle
  int count = 0;  // > 0: leaf of `count` triangles
};
struct alignas(64) BvhNodePair {
  BvhNode node[2];
};

// Triangles in leaf order with their vertices inline, for cache locality.
struct PackedTriangle {
  Vec3 a, b, c;
  int id;     // index into the mesh's cells
  bool thin;  // sliver or needle: closest point by the robust path
};

// Bounding cylinder of packed triangle i (the in-plane circle about its centroid, zero
// thickness): d^2 >= h^2 + (e - radius)^2 with h the height over the plane and e the in-plane
// distance to the centre. Near a surface most triangles of the leaves visited lie beside the
// closest one, at about the same height; the cylinder rejects them without the Voronoi-region
// tests, where an AABB cannot (a tilted triangle's box reaches towards the point). One cache
// line, apart from the vertices, which rejected triangles never touch.
struct alignas(64) TriangleBound {
  Vec3 centre;    // centroid
  Vec3 normal;    // unit; zero for thin triangles (never rejected)
  double radius;  // max |vertex - centre|; infinite for thin triangles
  double scale;   // max |coordinate| of the vertices: sizes the rounding margin of the bound
};

// Bounding disc of a node (all its vertices): points x with |n.(x - centre)| <= thickness and
// in-plane distance to the centre <= radius, so d^2 >= (h - thickness)^2 + (e - radius)^2.
// A leaf is a nearly flat patch (thickness ~ its width^2 / curvature radius) whose box, once
// the patch is tilted, reaches far towards points above its neighbours; the disc does not, so
// the leaves and small subtrees beside the closest one are pruned. Used as max(box, disc).
struct alignas(64) NodeDisc {
  Vec3 centre;
  Vec3 normal;  // unit (mean of the area normals), or zero: then a bounding sphere
  double radius;
  double thickness;
  double scale;  // max |coordinate| of the vertices: sizes the rounding margin
};

// Far-field data of a node for the hierarchical winding number.
struct WindingNode {
  Vec3 centre;       // area-weighted centroid, mm
  Vec3 area_normal;  // sum of (area * unit normal), mm^2
  double radius;     // bound on |vertex - centre| over the node, mm
};

// Lower bounds of the bounding cylinder of a triangle at a point p (pc = p - centre, h_raw =
// normal . pc): the height above its plane and the in-plane distance beyond its circle. The
// margins (1e-12 on the height, 1e-7 on the in-plane distance, whose square root amplifies the
// cancellation in |pc|^2 - h^2) exceed the rounding of the bound and of the exact distance by
// orders of magnitude, so a triangle at the best distance (a tie) is never rejected.
inline double cylinderHeight(const TriangleBound& b, double h_raw, double p_scale) {
  return std::max(std::abs(h_raw) - 1e-12 * (p_scale + b.scale), 0.0);
}
inline double cylinderOffset(const TriangleBound& b, const Vec3& pc, double h_raw,
                             double p_scale) {
  return std::max(std::sqrt(std::max(pc.squaredNorm() - h_raw * h_raw, 0.0)) - b.radius -
                      1e-7 * (p_scale + b.scale),
                  0.0);
}
inline double cylinderDistanceSquared(const TriangleBound& b, const Vec3& p, double p_scale) {
  const Vec3 pc = p - b.centre;
  const double h_raw = b.normal.dot(pc);
  const double h = cylinderHeight(b, h_raw, p_scale), e = cylinderOffset(b, pc, h_raw, p_scale);
  return h * h + e * e;
}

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
  std::vector<std::array<int, 3>> cells;         // original indices
  std::vector<int> weld;                         // canonical point index per point
  std::vector<Vec3> face_normal;                 // unit, or zero for degenerate triangles
  std::vector<std::array<Vec3, 3>> edge_normal;  // per triangle edge k (k -> k+1), unnormalised
  std::vector<Vec3> vertex_normal;  // per canonical point, angle-weighted, unnormalised
  // Node i is pairs[i / 2].node[i % 2]; the root is node 0 (its pair partner is unused).
  std::vector<BvhNodePair> pairs;
  std::vector<PackedTriangle> packed;
  std::vector<TriangleBound> packed_bound;  // per packed triangle
  std::vector<NodeDisc> discs;              // per node
  std::vector<int> packed_index;            // position in `packed` per mesh cell (hints)
  std::vector<int> leaf_of;                 // leaf node per packed triangle (hints)
  std::vector<int> pair_parent;             // parent node of each pair's two nodes
  std::pair<Vec3, Vec3> bounds;             // exact bounding box of the surface (min, max), mm
  std::vector<WindingNode> winding_nodes;

  const BvhNode& node(int i) const { return pairs[static_cast<std::size_t>(i) >> 1].node[i & 1]; }
  // The sibling of node i is i ^ 1 (the other node of its pair).
  int parent(int i) const { return pair_parent[static_cast<std::size_t>(i) >> 1]; }
  int nodeCount() const { return static_cast<int>(2 * pairs.size()); }

  // Closest triangle with squared distance <= max_squared (ties: lowest cell index, so the
  // answer does not depend on traversal order or the hint). `hint` is a cell index to try
  // first, or -1: a good upper bound speeds up pruning, and a nearby one also lets the search
  // start at its leaf and climb to the root instead of descending from it.
  ClosestHit closest(const Vec3& p, double max_squared = std::numeric_limits<double>::infinity(),
                     int hint = -1) const;
  // Every leaf whose box and disc come within `radius` (mm) of p, in tree order.
  void gatherLeaves(const Vec3& p, double radius, std::vector<int>& leaves) const;
  // Closest triangles of kLanes points at once among the packed triangles `candidates`, one
  // SIMD lane per point: per lane the triangle of least squared distance, ties to the lowest
  // cell index, kept only if it beats what `best` holds (initialise it with the bound, e.g.
  // max_squared and packed -1). The squared distances are those of closestPointOnTriangle bit
  // for bit (the same operations in the same order), so when the candidates include every
  // triangle that can be closest, the answer is closest()'s.
  static constexpr int kLanes = 8;
  struct LaneClosest {
    std::array<double, kLanes> squared_distance;
    std::array<int, kLanes> packed;  // packed triangle, -1 if none within the bound
  };
  void closestOfLanes(const std::array<Vec3, kLanes>& p, std::span<const int> candidates,
                      LaneClosest& best) const;
  // Bounding cylinders of a list of packed triangles side by side (structure of arrays), for
  // selecting among them many times: near(p, r) lists those whose cylinder comes within r (mm)
  // of p (cylinderDistanceSquared <= r^2), in list order, kLanes at a time.
  struct CandidateBounds {
    std::vector<double> cx, cy, cz, nx, ny, nz, radius, scale;
    std::vector<int> index;
    const std::vector<TriangleBound>* bounds = nullptr;
    void assign(const Impl& f, std::span<const int> from);
    void near(const Vec3& p, double radius_mm, std::vector<int>& out) const;
  };
  // The hit of p on packed triangle i: closest point and feature, as closest() reports it.
  ClosestHit hitOn(const Vec3& p, int packed_triangle) const;
  double winding(const Vec3& p) const;
  double windingExact(const Vec3& p) const;
  bool insideByWinding(const Vec3& p) const;
  // Sign of the hit at p under `rule` (true: negative side).
  bool negative(const Vec3& p, const ClosestHit& hit) const;
  DistanceQuery toQuery(const Vec3& p, const ClosestHit& hit) const;
};

}  // namespace arteria
