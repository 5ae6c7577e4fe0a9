// Exact signed distance from points to a triangle surface (physical LPS mm).
//
// A `SignedDistanceField` is built once per surface (topology analysis, pseudonormals,
// bounding-volume hierarchy) and then queried many times, concurrently; this is what the
// assimilation does for every wall node, every frame and every sigma point.
//
// Distance: exact Euclidean distance to the closest point of the closest triangle (no
// approximation; degenerate triangles — slivers, zero area, collinear — are handled
// as their edges). Sign (../shared/CONVENTIONS.md): negative inside a closed surface,
// positive outside; for an open surface positive on the side its normals point to.
//   - WindingNumber: inside iff the generalised winding number w(p) > 1/2 (Jacobson 2013).
//     Evaluated hierarchically (Barill et al. 2018: per-node dipole far field, exact solid
//     angles near p) and re-evaluated exactly when the approximation lands near 1/2. Robust
//     to small holes and self-intersections; the rule for closed surfaces.
//   - Pseudonormal: sign of (p - c)·n where c is the closest point and n the angle-weighted
//     pseudonormal of the closest feature (face, edge or vertex; Baerentzen & Aanaes 2005).
//     Exact for consistently oriented manifold surfaces, open or closed; the rule for open
//     surfaces (a tube without caps), where the winding number has no inside to find.
// Points on the surface get distance 0 and sign +.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "core/progress.hpp"

namespace arteria {

// What the topology of a surface is, after welding vertices at identical coordinates
// (duplicate vertices, as STL files have, are one vertex here).
struct SurfaceTopology {
  std::size_t vertices = 0;               // distinct positions
  std::size_t triangles = 0;
  std::size_t edges = 0;                  // undirected edges
  std::size_t boundary_edges = 0;         // used by one triangle
  std::size_t non_manifold_edges = 0;     // used by three or more triangles
  std::size_t inconsistent_edges = 0;     // two triangles traverse it in the same direction
  std::size_t degenerate_triangles = 0;   // zero area (or collinear) in double precision
  std::size_t components = 0;             // edge-connected components of triangles
  // Signed volume (divergence theorem, mm^3): positive for a closed outward-oriented
  // surface, negative for an inward-oriented one; meaningless for open surfaces.
  double enclosed_volume_mm3 = 0;
  bool closed() const { return triangles > 0 && boundary_edges == 0 && non_manifold_edges == 0; }
  bool manifold() const { return non_manifold_edges == 0; }
  bool consistentlyOriented() const { return inconsistent_edges == 0; }
  // One line, e.g. "12288 triangles, closed, manifold, consistently oriented".
  std::string brief() const;
};

SurfaceTopology analyseSurface(const TriangleMesh& mesh);

enum class SignRule {
  Auto,           // WindingNumber for closed surfaces, Pseudonormal for open ones
  WindingNumber,  // inside iff generalised winding number > 1/2
  Pseudonormal,   // angle-weighted pseudonormal of the closest feature
  Unsigned,       // no sign: distances >= 0
};
const char* toString(SignRule rule);
// Parses "auto", "winding", "pseudonormal", "unsigned"; throws InvalidOption otherwise.
SignRule parseSignRule(const std::string& name);

struct SignedDistanceOptions {
  SignRule sign = SignRule::Auto;
  // Reject surfaces with edges shared by 3+ triangles (InvalidInput): no sign rule is
  // meaningful on them. Inconsistent orientation is reported (topology) but not rejected
  // unless `require_consistent_orientation`.
  bool reject_non_manifold = true;
  bool require_consistent_orientation = false;
  // Far-field acceptance of the hierarchical winding number: a node is treated as one
  // dipole when |p - centre| > winding_beta * radius. 2 as in Barill et al.
  double winding_beta = 2.0;
  // Triangles per BVH leaf.
  int leaf_size = 4;
  // Name used in error messages, e.g. "mesh 'lumen.vtp'".
  std::string subject = "mesh";

  // Empty if valid, else why not.
  std::string validate() const;
};

// Which part of a triangle the closest point lies on.
enum class ClosestFeature : std::uint8_t { Face, Edge, Vertex };

struct DistanceQuery {
  double distance = 0;        // signed, mm
  Vec3 closest = Vec3::Zero();  // closest point on the surface, LPS mm
  int triangle = -1;          // index into mesh.cells
  ClosestFeature feature = ClosestFeature::Face;
  // Vertex index (feature Vertex) or the first vertex of the edge (feature Edge, the edge
  // running to the next vertex of `triangle` in cell order); -1 for Face.
  int feature_vertex = -1;
};

class SignedDistanceField {
 public:
  // Analyses and indexes `mesh` (copied; the field owns its data). Throws InvalidInput for
  // an empty mesh, invalid indices, non-finite coordinates, a non-manifold surface (unless
  // allowed), and InvalidOption for bad options.
  explicit SignedDistanceField(const TriangleMesh& mesh, const SignedDistanceOptions& options = {});
  ~SignedDistanceField();
  SignedDistanceField(SignedDistanceField&&) noexcept;
  SignedDistanceField& operator=(SignedDistanceField&&) noexcept;

  const SurfaceTopology& topology() const;
  // The rule actually used (Auto resolved).
  SignRule signRule() const;
  // Physical bounding box of the surface (min, max).
  std::pair<Vec3, Vec3> bounds() const;

  // Closest point and signed distance of one LPS point (mm). Thread-safe.
  DistanceQuery query(const Vec3& point_mm) const;
  // Unsigned distance only, optionally bounded: if the surface is farther than
  // `max_distance_mm`, returns a value > max_distance_mm (not necessarily exact).
  double unsignedDistance(const Vec3& point_mm, double max_distance_mm = INFINITY) const;
  // Generalised winding number at `point_mm` (1 inside a closed outward-oriented surface,
  // 0 outside, 1/2 on it).
  double windingNumber(const Vec3& point_mm) const;

  // Signed distances of many points, TBB-parallel; bit-identical at any thread count.
  // Throws InvalidInput for a non-finite point.
  std::vector<double> signedDistances(std::span<const Vec3> points_mm,
                                      const ProgressCallback& progress = {}) const;
  std::vector<DistanceQuery> queries(std::span<const Vec3> points_mm,
                                     const ProgressCallback& progress = {}) const;

  // Internals (BVH, pseudonormals), for the other distance/ sources.
  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Brute-force reference (every triangle, no BVH): closest point on triangle (a, b, c) to p
// with its feature. Exposed for tests and for callers with a handful of triangles.
struct TriangleClosest {
  Vec3 point;
  double squared_distance;
  ClosestFeature feature;
  int local = -1;  // vertex 0..2 (Vertex) or first vertex of edge 0..2 (Edge, edge k = k→k+1)
};
TriangleClosest closestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

}  // namespace arteria
