#include "distance/mesh_distance.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <random>

#include "core/error.hpp"
#include "distance/mesh_distance_impl.hpp"
#include "distance/test_surfaces.hpp"

namespace arteria {
namespace {

using namespace test_surfaces;

// Exhaustive reference: every triangle.
double bruteForceDistance(const TriangleMesh& m, const Vec3& p) {
  double best = INFINITY;
  for (const auto& c : m.cells)
    best = std::min(
        best,
        closestPointOnTriangle(p, m.points[c[0]], m.points[c[1]], m.points[c[2]]).squared_distance);
  return std::sqrt(best);
}

Vec3 randomPoint(std::mt19937& rng, const Vec3& lo, const Vec3& hi) {
  std::uniform_real_distribution<double> u(0, 1);
  return lo + (hi - lo).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
}

TEST(ClosestPointOnTriangle, MatchesDenseSamplingAndClassifiesFeatures) {
  std::mt19937 rng(1);
  const Vec3 a(0, 0, 0), b(2, 0.1, 0), c(0.3, 1.5, 0.2);
  for (int n = 0; n < 200; ++n) {
    const Vec3 p = randomPoint(rng, Vec3(-2, -2, -2), Vec3(4, 4, 2));
    const TriangleClosest r = closestPointOnTriangle(p, a, b, c);
    double sampled = INFINITY;
    for (int i = 0; i <= 100; ++i)
      for (int j = 0; i + j <= 100; ++j)
        sampled = std::min(sampled, (p - (a + (b - a) * i / 100.0 + (c - a) * j / 100.0)).norm());
    EXPECT_LE(std::sqrt(r.squared_distance), sampled + 1e-12);
    EXPECT_GT(std::sqrt(r.squared_distance), sampled - 0.05);
  }
  const Vec3 n = (b - a).cross(c - a).normalized();
  EXPECT_EQ(closestPointOnTriangle(a + 0.3 * (b - a) + 0.2 * (c - a) + n, a, b, c).feature,
            ClosestFeature::Face);
  const TriangleClosest on_vertex = closestPointOnTriangle(b, a, b, c);
  EXPECT_EQ(on_vertex.feature, ClosestFeature::Vertex);
  EXPECT_EQ(on_vertex.local, 1);
  EXPECT_EQ(on_vertex.squared_distance, 0.0);
  const TriangleClosest beyond_edge =
      closestPointOnTriangle(0.5 * (b + c) + (c - b).cross(n), a, b, c);
  EXPECT_EQ(beyond_edge.feature, ClosestFeature::Edge);
  EXPECT_EQ(beyond_edge.local, 1);
  // Zero-area triangle: its edges.
  const TriangleClosest flat =
      closestPointOnTriangle(Vec3(0.5, 1, 0), Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0));
  EXPECT_NEAR(flat.squared_distance, 1.0, 1e-15);
  EXPECT_EQ(flat.feature, ClosestFeature::Edge);
  const TriangleClosest point =
      closestPointOnTriangle(Vec3(0, 3, 4), Vec3(0, 0, 0), Vec3(0, 0, 0), Vec3(0, 0, 0));
  EXPECT_EQ(point.squared_distance, 25.0);
}

TEST(SurfaceTopology, ClassifiesClosedOpenAndBroken) {
  const SurfaceTopology sphere_topo = analyseSurface(sphere(10, 16, 32));
  EXPECT_TRUE(sphere_topo.closed());
  EXPECT_TRUE(sphere_topo.consistentlyOriented());
  EXPECT_EQ(sphere_topo.components, 1u);
  EXPECT_GT(sphere_topo.enclosed_volume_mm3, 0.9 * 4.0 / 3.0 * std::numbers::pi * 1000);
  EXPECT_LT(analyseSurface(flipped(sphere(10, 16, 32))).enclosed_volume_mm3, 0);

  const SurfaceTopology open = analyseSurface(tube(5, 20, 24, 10));
  EXPECT_FALSE(open.closed());
  EXPECT_EQ(open.boundary_edges, 48u);
  EXPECT_TRUE(analyseSurface(tube(5, 20, 24, 10, true)).closed());

  TriangleMesh bad = sphere(10, 8, 12);
  std::swap(bad.cells[5][1], bad.cells[5][2]);
  EXPECT_EQ(analyseSurface(bad).inconsistent_edges, 3u);

  // Triangle soup with every vertex duplicated (as STL stores it) welds back to closed.
  const TriangleMesh s = sphere(10, 8, 12);
  TriangleMesh soup;
  for (const auto& c : s.cells) {
    const int base = static_cast<int>(soup.points.size());
    for (int k = 0; k < 3; ++k) soup.points.push_back(s.points[c[k]]);
    soup.cells.push_back({base, base + 1, base + 2});
  }
  const SurfaceTopology welded = analyseSurface(soup);
  EXPECT_TRUE(welded.closed());
  EXPECT_EQ(welded.vertices, s.points.size());
}

TEST(SignedDistanceField, RejectsBadInput) {
  EXPECT_THROW(SignedDistanceField(TriangleMesh{}), InvalidInput);
  TriangleMesh nan = sphere(1, 4, 6);
  nan.points[3].x() = NAN;
  EXPECT_THROW(SignedDistanceField{nan}, InvalidInput);
  TriangleMesh fin = tube(1, 1, 6, 1);
  fin.points.push_back(Vec3(3, 0, 0.5));
  fin.cells.push_back(
      {0, 6, static_cast<int>(fin.points.size()) - 1});  // third triangle on edge 0-6
  try {
    SignedDistanceField f(fin);
    FAIL() << "non-manifold surface accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("not manifold"), std::string::npos);
  }
  SignedDistanceOptions allow;
  allow.reject_non_manifold = false;
  EXPECT_EQ(SignedDistanceField(fin, allow).topology().non_manifold_edges, 1u);
  TriangleMesh inconsistent = sphere(1, 6, 8);
  std::swap(inconsistent.cells[0][1], inconsistent.cells[0][2]);
  SignedDistanceOptions strict;
  strict.require_consistent_orientation = true;
  EXPECT_THROW(SignedDistanceField(inconsistent, strict), InvalidInput);
  SignedDistanceField f(sphere(1, 6, 8));
  const std::vector<Vec3> pts{Vec3(0, 0, 0), Vec3(NAN, 0, 0)};
  EXPECT_THROW(f.signedDistances(pts), InvalidInput);
  SignedDistanceOptions beta;
  beta.winding_beta = 0.5;
  EXPECT_THROW(SignedDistanceField(sphere(1, 6, 8), beta), InvalidOption);
  EXPECT_THROW(parseSignRule("parity"), InvalidOption);
  EXPECT_EQ(parseSignRule("winding"), SignRule::WindingNumber);
}

TEST(SignedDistanceField, SphereMatchesAnalyticWithBothSignRules) {
  const double R = 10;
  const int rings = 64, segments = 128;
  const TriangleMesh mesh = sphere(R, rings, segments);
  // Every point of the inscribed polyhedron is within this of the sphere.
  const double tol =
      R * (1 - std::cos(std::numbers::pi / rings) * std::cos(std::numbers::pi / segments)) + 1e-12;
  SignedDistanceField winding(mesh);
  EXPECT_EQ(winding.signRule(), SignRule::WindingNumber);
  SignedDistanceOptions po;
  po.sign = SignRule::Pseudonormal;
  SignedDistanceField pseudo(mesh, po);
  std::mt19937 rng(2);
  for (int n = 0; n < 3000; ++n) {
    const Vec3 p = randomPoint(rng, Vec3::Constant(-15), Vec3::Constant(15));
    const double exact = p.norm() - R;
    const DistanceQuery q = winding.query(p);
    EXPECT_NEAR(q.distance, exact, tol) << p.transpose();
    EXPECT_NEAR((q.closest - p).norm(), std::abs(q.distance), 1e-12);
    if (std::abs(exact) > tol) {
      EXPECT_EQ(q.distance < 0, exact < 0) << p.transpose();
      EXPECT_EQ(pseudo.query(p).distance, q.distance) << p.transpose();
    }
  }
  // The dipole far field is approximate; a larger beta makes it more accurate.
  EXPECT_NEAR(winding.windingNumber(Vec3(1, 2, 3)), 1.0, 0.05);
  EXPECT_NEAR(winding.windingNumber(Vec3(40, 2, 3)), 0.0, 0.05);
  SignedDistanceOptions precise;
  precise.winding_beta = 20;
  EXPECT_NEAR(SignedDistanceField(mesh, precise).windingNumber(Vec3(1, 2, 3)), 1.0, 1e-3);
  // An inward-oriented sphere still has a negative inside under the winding rule ...
  SignedDistanceField inverted(flipped(mesh));
  EXPECT_LT(inverted.query(Vec3(1, 2, 3)).distance, 0);
  EXPECT_GT(inverted.query(Vec3(12, 2, 3)).distance, 0);
  // ... and follows its normals under the pseudonormal rule.
  SignedDistanceField inverted_pseudo(flipped(mesh), po);
  EXPECT_GT(inverted_pseudo.query(Vec3(1, 2, 3)).distance, 0);
  EXPECT_LT(inverted_pseudo.query(Vec3(12, 2, 3)).distance, 0);
}

TEST(SignedDistanceField, SignExactlyAtVerticesAndEdges) {
  const TriangleMesh mesh = sphere(10, 12, 24);
  SignedDistanceOptions po;
  po.sign = SignRule::Pseudonormal;
  for (const SignRule rule : {SignRule::WindingNumber, SignRule::Pseudonormal}) {
    po.sign = rule;
    SignedDistanceField f(mesh, po);
    for (std::size_t v = 0; v < mesh.points.size(); ++v) {
      const Vec3& x = mesh.points[v];
      EXPECT_EQ(f.query(x).distance, 0.0);
      // Along the radius, just off the vertex: the vertex pseudonormal decides.
      EXPECT_LT(f.query(x * (1 - 1e-6)).distance, 0) << v;
      EXPECT_GT(f.query(x * (1 + 1e-6)).distance, 0) << v;
    }
    for (const auto& c : mesh.cells) {
      const Vec3 mid = 0.5 * (mesh.points[c[0]] + mesh.points[c[1]]);
      EXPECT_LE(std::abs(f.query(mid).distance), 1e-12);
      EXPECT_LT(f.query(mid * (1 - 1e-6)).distance, 0);
      EXPECT_GT(f.query(mid * (1 + 1e-6)).distance, 0);
    }
  }
}

TEST(SignedDistanceField, OpenTubeSignFollowsOrientation) {
  const double R = 5, L = 40;
  const int segments = 96;
  const double tol = sagitta(R, segments) + 1e-12;
  const TriangleMesh outward = tube(R, L, segments, 20);
  SignedDistanceField out_field(outward);
  SignedDistanceField in_field(flipped(outward));
  EXPECT_EQ(out_field.signRule(), SignRule::Pseudonormal);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int n = 0; n < 2000; ++n) {
    const double rho = 9 * u(rng), phi = 2 * std::numbers::pi * u(rng), z = 5 + 30 * u(rng);
    const Vec3 p(rho * std::cos(phi), rho * std::sin(phi), z);
    const double exact = rho - R;  // nearer to the wall than to either rim
    EXPECT_NEAR(out_field.query(p).distance, exact, tol);
    if (std::abs(exact) > tol) {
      EXPECT_EQ(out_field.query(p).distance > 0, rho > R);
      EXPECT_NEAR(in_field.query(p).distance, -out_field.query(p).distance, 1e-12);
    }
  }
  // Beyond the ends the distance is to the rim circle.
  for (double rho : {0.0, 2.0, 7.0}) {
    const Vec3 p(rho, 0, L + 3);
    EXPECT_NEAR(std::abs(out_field.query(p).distance), std::hypot(rho - R, 3.0), tol);
  }
}

TEST(SignedDistanceField, CappedCylinderAndTorusMatchAnalytic) {
  const double R = 5, L = 20;
  const int segments = 128;
  SignedDistanceField cylinder(tube(R, L, segments, 8, true));
  EXPECT_EQ(cylinder.signRule(), SignRule::WindingNumber);
  std::mt19937 rng(4);
  const double tol = sagitta(R, segments) + 1e-12;
  for (int n = 0; n < 2000; ++n) {
    const Vec3 p = randomPoint(rng, Vec3(-8, -8, -4), Vec3(8, 8, 24));
    const double rho = std::hypot(p.x(), p.y());
    double exact;
    if (rho <= R && p.z() >= 0 && p.z() <= L) {
      exact = -std::min({R - rho, p.z(), L - p.z()});
    } else {
      const double dr = std::max(rho - R, 0.0), dz = std::max({-p.z(), p.z() - L, 0.0});
      exact = std::hypot(dr, dz);
    }
    EXPECT_NEAR(cylinder.query(p).distance, exact, tol) << p.transpose();
  }
  const double Rt = 10, rt = 3;
  SignedDistanceField torus_field(torus(Rt, rt, 192, 64));
  EXPECT_TRUE(torus_field.topology().closed());
  const double ttol = sagitta(Rt + rt, 192) + sagitta(rt, 64) + 1e-12;
  for (int n = 0; n < 2000; ++n) {
    const Vec3 p = randomPoint(rng, Vec3(-15, -15, -6), Vec3(15, 15, 6));
    const double exact = std::hypot(std::hypot(p.x(), p.y()) - Rt, p.z()) - rt;
    EXPECT_NEAR(torus_field.query(p).distance, exact, ttol) << p.transpose();
    if (std::abs(exact) > ttol) {
      EXPECT_EQ(torus_field.query(p).distance < 0, exact < 0);
    }
  }
}

TEST(SignedDistanceField, MatchesBruteForceOnRandomAndDegenerateMeshes) {
  std::mt19937 rng(5);
  TriangleMesh soup;
  for (int t = 0; t < 300; ++t) {
    const Vec3 c = randomPoint(rng, Vec3::Constant(-10), Vec3::Constant(10));
    const int base = static_cast<int>(soup.points.size());
    for (int k = 0; k < 3; ++k)
      soup.points.push_back(c + randomPoint(rng, Vec3::Constant(-2), Vec3::Constant(2)));
    soup.cells.push_back({base, base + 1, base + 2});
  }
  // Slivers, zero-area and collinear triangles, duplicate vertices.
  for (int t = 0; t < 100; ++t) {
    const Vec3 a = randomPoint(rng, Vec3::Constant(-10), Vec3::Constant(10));
    const Vec3 b = a + randomPoint(rng, Vec3::Constant(-3), Vec3::Constant(3));
    const int base = static_cast<int>(soup.points.size());
    soup.points.push_back(a);
    soup.points.push_back(b);
    const double kind = t % 4;
    if (kind == 0) soup.points.push_back(a + 0.37 * (b - a));                        // collinear
    if (kind == 1) soup.points.push_back(a + 0.5 * (b - a) + Vec3(1e-9, -1e-9, 0));  // sliver
    if (kind == 2) soup.points.push_back(b);                      // repeated position
    if (kind == 3) soup.points.push_back(a + Vec3(1e-13, 0, 0));  // near-duplicate
    soup.cells.push_back({base, base + 1, base + 2});
  }
  SignedDistanceOptions options;
  options.reject_non_manifold = false;
  options.sign = SignRule::Unsigned;
  for (int leaf : {1, 4, 16}) {
    options.leaf_size = leaf;
    SignedDistanceField f(soup, options);
    for (int n = 0; n < 1000; ++n) {
      const Vec3 p = randomPoint(rng, Vec3::Constant(-14), Vec3::Constant(14));
      EXPECT_NEAR(f.query(p).distance, bruteForceDistance(soup, p), 1e-12);
    }
    // Points exactly on vertices and on edges.
    for (std::size_t c = 0; c < soup.cells.size(); c += 7) {
      const Vec3& a = soup.points[soup.cells[c][0]];
      const Vec3& b = soup.points[soup.cells[c][1]];
      EXPECT_EQ(f.query(a).distance, 0.0);
      EXPECT_LE(f.query(0.5 * (a + b)).distance, 1e-12);
      const DistanceQuery q = f.query(a + Vec3(0, 0, 5));
      EXPECT_NEAR(q.distance, bruteForceDistance(soup, a + Vec3(0, 0, 5)), 1e-12);
      EXPECT_NEAR((q.closest - (a + Vec3(0, 0, 5))).norm(), q.distance, 1e-12);
    }
  }
}

// A torus and 200 random triangles beside it, every other one a sliver (a vertex 1e-9 off the
// middle of the opposite edge).
TriangleMesh sliverSoup(std::mt19937& rng) {
  TriangleMesh soup = torus(6, 2, 24, 10);
  for (int t = 0; t < 200; ++t) {
    const Vec3 a = randomPoint(rng, Vec3::Constant(-9), Vec3::Constant(9));
    const Vec3 b = a + randomPoint(rng, Vec3::Constant(-2), Vec3::Constant(2));
    const int base = static_cast<int>(soup.points.size());
    soup.points.push_back(a);
    soup.points.push_back(b);
    soup.points.push_back(t % 2
                              ? Vec3(a + 0.5 * (b - a) + Vec3(1e-9, -1e-9, 0))
                              : Vec3(a + randomPoint(rng, Vec3::Constant(-1), Vec3::Constant(1))));
    soup.cells.push_back({base, base + 1, base + 2});
  }
  return soup;
}

// Squared distance and closest triangle over every triangle (ties: the lowest index).
std::pair<double, int> bruteForceClosest(const TriangleMesh& m, const Vec3& p) {
  double best = INFINITY;
  int triangle = -1;
  for (std::size_t c = 0; c < m.cells.size(); ++c) {
    const auto& t = m.cells[c];
    const double d2 =
        closestPointOnTriangle(p, m.points[t[0]], m.points[t[1]], m.points[t[2]]).squared_distance;
    if (d2 < best) best = d2, triangle = static_cast<int>(c);
  }
  return {best, triangle};
}

// Random points around a soup, on its vertices, on its edges, above its vertices, and on the
// torus axis (equidistant from a ring of triangles: ties).
std::vector<Vec3> probePoints(const TriangleMesh& soup, std::mt19937& rng) {
  std::vector<Vec3> pts;
  for (int n = 0; n < 6000; ++n)
    pts.push_back(randomPoint(rng, Vec3::Constant(-11), Vec3::Constant(11)));
  for (std::size_t c = 0; c < soup.cells.size(); ++c) {
    const Vec3& a = soup.points[soup.cells[c][0]];
    const Vec3& b = soup.points[soup.cells[c][1]];
    pts.push_back(a);
    pts.push_back(0.5 * (a + b));
    pts.push_back(a + Vec3(0, 0, 3));
  }
  for (int n = 0; n < 200; ++n)
    pts.push_back(Vec3(0, 0, 0.25 * n - 25));  // on the torus axis: ties
  return pts;
}

// Batch queries run in a space-filling-curve order, each hinted with its predecessor's
// triangle, and prune triangles with bounding cylinders: none of that may change an answer.
// Against brute force over every triangle, bit for bit (same arithmetic per triangle; ties to
// the lowest cell index), on a soup of slivers and repeated vertices, with points on vertices
// and edges and many points at equal distance from several triangles.
TEST(SignedDistanceField, BatchQueriesEqualBruteForceBitForBit) {
  std::mt19937 rng(11);
  const TriangleMesh soup = sliverSoup(rng);
  const std::vector<Vec3> pts = probePoints(soup, rng);
  SignedDistanceOptions options;
  options.reject_non_manifold = false;
  options.sign = SignRule::Unsigned;
  for (int leaf : {1, 4, 8}) {
    options.leaf_size = leaf;
    const SignedDistanceField f(soup, options);
    const std::vector<DistanceQuery> batch = f.queries(pts);
    const std::vector<double> distances = f.signedDistances(pts);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const auto [best, triangle] = bruteForceClosest(soup, pts[i]);
      ASSERT_EQ(batch[i].distance, std::sqrt(best)) << i;
      ASSERT_EQ(batch[i].triangle, triangle) << i;
      ASSERT_EQ(distances[i], batch[i].distance) << i;
      const DistanceQuery single = f.query(pts[i]);
      ASSERT_EQ(single.triangle, batch[i].triangle) << i;
      ASSERT_EQ(single.closest, batch[i].closest) << i;
      ASSERT_EQ(single.feature, batch[i].feature) << i;
    }
  }
}

// The SIMD lanes of the distance volume (eight points at once against a list of triangles)
// against brute force with closestPointOnTriangle, bit for bit: squared distance and triangle
// (ties to the lowest cell index), on slivers, zero-area and repeated triangles, with points on
// vertices, on edges and equidistant from several triangles.
TEST(SignedDistanceField, LanesEqualBruteForceBitForBit) {
  std::mt19937 rng(12);
  TriangleMesh soup = sliverSoup(rng);
  const std::vector<Vec3> pts = probePoints(soup, rng);
  const int n = static_cast<int>(soup.points.size());
  soup.points.push_back(0.5 * (soup.points[n - 1] + soup.points[n - 2]));
  soup.cells.push_back({n - 2, n - 1, n});      // zero area
  soup.cells.push_back(soup.cells[n / 3 - 2]);  // repeated: ties
  SignedDistanceOptions options;
  options.reject_non_manifold = false;
  options.sign = SignRule::Unsigned;
  const SignedDistanceField f(soup, options);
  const auto& impl = f.impl();
  std::vector<int> all(impl.packed.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  constexpr int kLanes = SignedDistanceField::Impl::kLanes;
  for (std::size_t first = 0; first < pts.size(); first += kLanes) {
    std::array<Vec3, kLanes> p;
    for (int l = 0; l < kLanes; ++l) p[l] = pts[std::min(first + l, pts.size() - 1)];
    SignedDistanceField::Impl::LaneClosest best;
    best.squared_distance.fill(INFINITY);
    best.packed.fill(-1);
    impl.closestOfLanes(p, all, best);
    for (int l = 0; l < kLanes; ++l) {
      const auto [expected, triangle] = bruteForceClosest(soup, p[l]);
      ASSERT_EQ(best.squared_distance[l], expected) << first + l;
      ASSERT_GE(best.packed[l], 0) << first + l;
      ASSERT_EQ(impl.packed[best.packed[l]].id, triangle) << first + l;
    }
  }
}

TEST(SignedDistanceField, BitIdenticalAtAnyThreadCount) {
  SignedDistanceField f(torus(10, 3, 64, 24));
  std::mt19937 rng(6);
  std::vector<Vec3> pts(20000);
  for (auto& p : pts) p = randomPoint(rng, Vec3(-15, -15, -6), Vec3(15, 15, 6));
  std::vector<double> one, all;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = f.signedDistances(pts);
  }
  all = f.signedDistances(pts);
  EXPECT_EQ(one, all);
  const auto qs = f.queries(pts);
  for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_EQ(qs[i].distance, all[i]);
}

}  // namespace
}  // namespace arteria
