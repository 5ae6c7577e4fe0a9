// Conversion between arteria's TriangleMesh and CGAL's Surface_mesh, for the stages that
// hand surfaces to CGAL's polygon mesh processing (meshing, segmentation). Header-only so
// that core itself does not depend on CGAL: include it only from targets linking
// CGAL::CGAL. Points are LPS mm both ways; vertex i of one is vertex i of the other.
#pragma once

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/border.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh.h>

#include <boost/iterator/function_output_iterator.hpp>
#include <stdexcept>
#include <vector>

#include "core/mesh.hpp"

namespace arteria::cgal {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;

// Throws std::logic_error if the triangles do not form an oriented manifold (callers check
// their input first; reaching this is a bug).
inline SurfaceMesh toCgal(const TriangleMesh& m) {
  SurfaceMesh sm;
  for (const auto& p : m.points) sm.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z()));
  for (const auto& c : m.cells) {
    using V = SurfaceMesh::Vertex_index;
    if (sm.add_face(V(c[0]), V(c[1]), V(c[2])) == SurfaceMesh::null_face())
      throw std::logic_error("toCgal: surface is not an oriented manifold");
  }
  return sm;
}

// Collects the garbage of `sm` (removed elements) first, so indices are contiguous.
inline TriangleMesh fromCgal(SurfaceMesh& sm) {
  sm.collect_garbage();
  TriangleMesh m;
  m.points.reserve(sm.number_of_vertices());
  for (auto v : sm.vertices()) {
    const auto& p = sm.point(v);
    m.points.emplace_back(p.x(), p.y(), p.z());
  }
  for (auto f : sm.faces()) {
    std::array<int, 3> c{};
    int k = 0;
    for (auto v : vertices_around_face(sm.halfedge(f), sm)) c[k++] = static_cast<int>(v.idx());
    m.cells.push_back(c);
  }
  return m;
}

// CGAL isotropic remeshing of `m` to `edge_mm` (`iterations`, each with tangential
// relaxation). Border edges are constrained: split to the edge length and collapsed along
// the border, never smoothed inward, so open ends keep their shape (a clipped plane, the
// border of an image). `m` must be an oriented manifold.
inline TriangleMesh remeshKeepingBorder(const TriangleMesh& m, double edge_mm, int iterations) {
  namespace PMP = CGAL::Polygon_mesh_processing;
  SurfaceMesh sm = toCgal(m);
  std::vector<SurfaceMesh::Edge_index> border;
  PMP::border_halfedges(faces(sm), sm, boost::make_function_output_iterator([&](auto h) {
                          border.push_back(sm.edge(h));
                        }));
  auto constrained = sm.add_property_map<SurfaceMesh::Edge_index, bool>("e:constrained", false).first;
  for (auto e : border) constrained[e] = true;
  PMP::split_long_edges(border, edge_mm, sm, PMP::parameters::edge_is_constrained_map(constrained));
  PMP::isotropic_remeshing(faces(sm), edge_mm, sm,
                           PMP::parameters::number_of_iterations(iterations).edge_is_constrained_map(constrained));
  return fromCgal(sm);
}

}  // namespace arteria::cgal
