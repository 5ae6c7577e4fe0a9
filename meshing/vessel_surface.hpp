// Preparing a segmented vessel surface for volume meshing: a centreline, cuts by planes
// normal to it, cleaning, isotropic remeshing, outward orientation, and the checks that
// reject surfaces a wall cannot be built on (holes, self-intersections, non-manifold
// edges, a wall thicker than the surface curvature allows).
// Everything is in physical LPS millimetres. Errors: InvalidInput naming the problem and
// where it is (a coordinate, a vertex or triangle index of the input), InvalidOption.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "core/mesh.hpp"

namespace arteria {

// A polyline through the lumen of an unbranched vessel, from its inlet end to its outlet
// end (LPS mm). Built from the centroids of iso-lines of the geodesic distance to the
// inlet end, so it follows curved vessels.
struct Centreline {
  std::vector<Vec3> points;
  std::vector<double> arc_length_mm;  // cumulative along points, starts at 0
  std::vector<double> radius_mm;      // mean distance of the lumen contour from points[i]

  double length() const { return arc_length_mm.empty() ? 0.0 : arc_length_mm.back(); }
  Vec3 pointAt(double s_mm) const;
  // Unit tangent at arc length s, averaged over about one local radius so that the
  // wiggles of a segmented surface do not tilt cutting planes.
  Vec3 tangentAt(double s_mm) const;
  double radiusAt(double s_mm) const;
  // Arc length (mm) of the point of the polyline nearest to x.
  double arcLengthOf(const Vec3& x) const;
};

struct Plane {
  Vec3 point;
  Vec3 normal;  // unit; for inlet and outlet planes it points out of the lumen
  double signedDistance(const Vec3& x) const { return (x - point).dot(normal); }
};

struct SurfacePreparationOptions {
  // Target edge length of the remeshed surface (mm). It is the size of the wall elements
  // along the surface and of the fluid elements at the wall.
  double edge_length_mm = 1.0;
  // Iterations of CGAL isotropic remeshing; 0 keeps the (cleaned, clipped) triangles.
  int remesh_iterations = 5;
  // Arc lengths along the centreline, in mm from the inlet end, where planes normal to
  // the centreline cut the inlet and the outlet. NaN keeps an open end as it is (it must
  // then be planar); a closed end must be cut.
  double clip_inlet_mm = std::numeric_limits<double>::quiet_NaN();
  double clip_outlet_mm = std::numeric_limits<double>::quiet_NaN();
  // A kept open end may deviate from its best-fit plane by this fraction of the edge
  // length; caps are planar.
  double end_planarity_tolerance = 0.05;

  // Throws InvalidOption naming the first bad field.
  void validate() const;
};

// An open tube, ready for gmsh: manifold, without self-intersections, oriented with
// normals pointing out of the lumen, two boundary loops lying exactly on the inlet and
// outlet planes.
struct PreparedSurface {
  TriangleMesh surface;
  Centreline centreline;  // of the input surface; arc lengths count from its inlet end
  Plane inlet, outlet;
  double inlet_arc_length_mm = 0.0;   // where the inlet plane meets the centreline
  double outlet_arc_length_mm = 0.0;
  std::vector<int> inlet_loop, outlet_loop;  // vertex indices of `surface`
};

// The whole preparation. The inlet end is the open end (or, for a closed surface, the
// extreme point) with the smaller coordinate along the principal axis of the surface,
// the axis sign chosen so that its largest component is positive. `subject` names the
// input in error messages.
PreparedSurface prepareVesselSurface(const TriangleMesh& input,
                                     const SurfacePreparationOptions& options,
                                     const std::string& subject = "surface");

// Merges coincident points, drops degenerate and repeated triangles and unused points,
// checks for non-manifold edges and vertices, makes the orientation consistent and
// rejects self-intersections. `input_triangle` (if given) receives, per kept triangle,
// its index in the input, so later errors can point into the user's file.
TriangleMesh cleanSurface(const TriangleMesh& input, const std::string& subject,
                          std::vector<int>* input_triangle = nullptr);

// Throws InvalidInput if two non-adjacent triangles intersect, naming the first pair
// (indices of `mesh`, or of the input through `input_triangle`) and a point of it.
void checkSelfIntersections(const TriangleMesh& mesh, const std::string& subject,
                            const std::vector<int>* input_triangle = nullptr);

// Boundary loops of a consistently oriented manifold surface, each as vertex indices in
// boundary order; sorted by decreasing length.
std::vector<std::vector<int>> boundaryLoops(const TriangleMesh& mesh);

// Area-weighted vertex normals (unit).
std::vector<Vec3> vertexNormals(const TriangleMesh& mesh);

// How far a wall can be extruded along the normals before neighbouring normals cross:
// the smallest radius of curvature (mm) over the vertices where the surface is concave
// seen from the side the normals point to, and the vertex where it occurs. Infinite
// (vertex -1) for a surface that is nowhere concave.
struct ExtrusionLimit {
  double radius_mm = std::numeric_limits<double>::infinity();
  int vertex = -1;
};
ExtrusionLimit extrusionLimit(const TriangleMesh& mesh);

}  // namespace arteria
