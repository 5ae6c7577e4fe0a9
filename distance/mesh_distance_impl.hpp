// Internals of SignedDistanceField shared by the distance/ sources (not a public API).
#pragma once

#include <array>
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
  std::pair<Vec3, Vec3> bounds;             // exact bounding box of the surface (min, max), mm
  std::vector<WindingNode> winding_nodes;

  const BvhNode& node(int i) const { return pairs[static_cast<std::size_t>(i) >> 1].node[i & 1]; }
  int nodeCount() const { return static_cast<int>(2 * pairs.size()); }

  // Closest triangle with squared distance <= max_squared (ties: lowest cell index, so the
  // answer does not depend on traversal order or the hint). `hint` is a cell index to try
  // first (a good upper bound speeds up pruning), or -1.
  ClosestHit closest(const Vec3& p, double max_squared = std::numeric_limits<double>::infinity(),
                     int hint = -1) const;
  // The same answer as closest(p, max_squared) computed from a superset of the leaves that can
  // hold it (gathered by gatherLeaves / filterLeaves for a block of voxels): the tree is
  // descended once per block instead of once per voxel. With `near` (a leaf list sorted by
  // lower bound from a point within `slack` of p) the search stops at the first leaf whose
  // bound minus `slack` exceeds the best distance found.
  ClosestHit closestAmong(const Vec3& p, std::span<const int> leaves, double max_squared,
                          int hint = -1) const;
  struct NearLeaf {
    double bound;  // lower bound on the distance (mm) from the filtering point
    int node;
  };
  ClosestHit closestAmongNear(const Vec3& p, std::span<const NearLeaf> near, double slack,
                              double max_squared, int hint = -1) const;
  // Every leaf whose box comes within `radius` (mm) of p, in tree order.
  void gatherLeaves(const Vec3& p, double radius, std::vector<int>& leaves) const;
  // The leaves of `from` within `radius` of p, nearest first (a sub-block's share of a block's).
  void filterLeaves(const Vec3& p, double radius, std::span<const int> from,
                    std::vector<NearLeaf>& near) const;
  double winding(const Vec3& p) const;
  double windingExact(const Vec3& p) const;
  bool insideByWinding(const Vec3& p) const;
  // Sign of the hit at p under `rule` (true: negative side).
  bool negative(const Vec3& p, const ClosestHit& hit) const;
  DistanceQuery toQuery(const Vec3& p, const ClosestHit& hit) const;
};

}  // namespace arteria
