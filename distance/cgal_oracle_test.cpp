// CGAL as an independent oracle: its AABB tree for closest points, and its ray-shooting
// Side_of_triangle_mesh for inside/outside.
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>
#include <gtest/gtest.h>

#include <random>

#include "distance/mesh_distance.hpp"
#include "distance/test_surfaces.hpp"

namespace arteria {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalMesh = CGAL::Surface_mesh<K::Point_3>;
using Primitive = CGAL::AABB_face_graph_triangle_primitive<CgalMesh>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

CgalMesh toCgal(const TriangleMesh& m) {
  CgalMesh out;
  std::vector<CgalMesh::Vertex_index> v;
  for (const Vec3& p : m.points) v.push_back(out.add_vertex(K::Point_3(p.x(), p.y(), p.z())));
  for (const auto& c : m.cells) out.add_face(v[c[0]], v[c[1]], v[c[2]]);
  return out;
}

void compareWithCgal(const TriangleMesh& mesh, const Vec3& lo, const Vec3& hi, unsigned seed) {
  const CgalMesh cm = toCgal(mesh);
  Tree tree(faces(cm).first, faces(cm).second, cm);
  tree.accelerate_distance_queries();
  CGAL::Side_of_triangle_mesh<CgalMesh, K> side(cm);
  SignedDistanceOptions po;
  po.sign = SignRule::Pseudonormal;
  SignedDistanceField winding(mesh), pseudo(mesh, po);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  int checked_inside = 0;
  for (int n = 0; n < 3000; ++n) {
    const Vec3 p = lo + (hi - lo).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    const K::Point_3 q(p.x(), p.y(), p.z());
    const double cgal_distance = std::sqrt(CGAL::to_double(tree.squared_distance(q)));
    const DistanceQuery w = winding.query(p);
    EXPECT_NEAR(std::abs(w.distance), cgal_distance, 1e-9) << p.transpose();
    const CGAL::Bounded_side s = side(q);
    if (s == CGAL::ON_BOUNDARY) continue;
    const bool inside = s == CGAL::ON_BOUNDED_SIDE;
    EXPECT_EQ(w.distance < 0, inside) << p.transpose();
    EXPECT_EQ(pseudo.query(p).distance < 0, inside) << p.transpose();
    checked_inside += inside;
  }
  EXPECT_GT(checked_inside, 100);
}

TEST(CgalOracle, TorusDistancesAndSides) {
  compareWithCgal(test_surfaces::torus(10, 3, 48, 16), Vec3(-15, -15, -5), Vec3(15, 15, 5), 11);
}

TEST(CgalOracle, CoarseCappedCylinderDistancesAndSides) {
  // Coarse: sharp rims and large flat caps stress the edge and vertex pseudonormals.
  compareWithCgal(test_surfaces::tube(4, 10, 7, 2, true), Vec3(-6, -6, -2), Vec3(6, 6, 12), 12);
}

}  // namespace
}  // namespace arteria
