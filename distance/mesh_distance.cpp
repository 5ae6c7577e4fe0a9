#include "distance/mesh_distance.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <immintrin.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numbers>
#include <numeric>
#include <utility>

#include "core/error.hpp"
#include "distance/mesh_distance_impl.hpp"

namespace arteria {

namespace {

// A triangle is degenerate when its thinness (below) is under this: its height is below
// ~1e-14 of its longest edge, so its face region cannot be resolved in doubles.
constexpr double kDegenerate = 1e-28;
// Below this (height under ~1e-3 of the longest edge) the robust path is taken.
constexpr double kSliver = 1e-6;

// |ab x ac|^2 / (longest edge)^4: ~ (2 area / longest^2)^2, small for slivers and needles.
double thinness(const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a;
  const double longest = std::max({ab.squaredNorm(), ac.squaredNorm(), (c - b).squaredNorm()});
  const double n2 = ab.cross(ac).squaredNorm();
  return n2 > 0 ? n2 / (longest * longest) : 0.0;
}

bool degenerate(const Vec3& a, const Vec3& b, const Vec3& c) {
  return thinness(a, b, c) <= kDegenerate;
}

TriangleClosest closestOnSegment(const Vec3& p, const Vec3& a, const Vec3& b, int edge) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  double t = len2 > 0 ? (p - a).dot(ab) / len2 : 0.0;
  TriangleClosest r;
  if (t <= 0) {
    r.point = a, r.feature = ClosestFeature::Vertex, r.local = edge;
  } else if (t >= 1) {
    r.point = b, r.feature = ClosestFeature::Vertex, r.local = (edge + 1) % 3;
  } else {
    r.point = a + t * ab, r.feature = ClosestFeature::Edge, r.local = edge;
  }
  r.squared_distance = (p - r.point).squaredNorm();
  return r;
}

}  // namespace

namespace {
// Slivers: the Voronoi-region products of closestPoint cancel catastrophically, so take the
// nearest of the three edges and, if it lands inside, the projection on the plane.
[[gnu::noinline]] TriangleClosest closestPointThin(const Vec3& p, const Vec3& a, const Vec3& b,
                                                   const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a;
  const double thin = thinness(a, b, c);
  TriangleClosest best = closestOnSegment(p, a, b, 0);
  for (int e = 1; e < 3; ++e) {
    const TriangleClosest r = e == 1 ? closestOnSegment(p, b, c, 1) : closestOnSegment(p, c, a, 2);
    if (r.squared_distance < best.squared_distance) best = r;
  }
  if (thin > kDegenerate) {
    const Vec3 normal = ab.cross(ac);
    const double n2 = normal.squaredNorm();
    const Vec3 q = p - normal * (normal.dot(p - a) / n2);
    if (normal.dot(ab.cross(q - a)) > 0 && normal.dot((c - b).cross(q - b)) > 0 &&
        normal.dot((a - c).cross(q - c)) > 0 && (p - q).squaredNorm() < best.squared_distance) {
      best.point = q, best.feature = ClosestFeature::Face, best.local = -1;
      best.squared_distance = (p - q).squaredNorm();
    }
  }
  return best;
}

// `thin_triangle`: thinness(a, b, c) <= kSliver (precomputed for the BVH's triangles).
// Inlined into the tree's leaf loop (it is most of a query's work), with one exit so that the
// compiler keeps the region tests as plain branches.
[[gnu::always_inline]] inline TriangleClosest closestPoint(const Vec3& p, const Vec3& a,
                                                           const Vec3& b, const Vec3& c,
                                                           bool thin_triangle) {
  if (thin_triangle) [[unlikely]]
    return closestPointThin(p, a, b, c);
  // Voronoi regions of the triangle (Ericson, Real-Time Collision Detection, 5.1.5).
  TriangleClosest r;
  const Vec3 ab = b - a, ac = c - a;
  const Vec3 ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    r.point = a, r.feature = ClosestFeature::Vertex, r.local = 0;
  } else {
    const Vec3 bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    const double vc = d1 * d4 - d3 * d2;
    if (d3 >= 0 && d4 <= d3) {
      r.point = b, r.feature = ClosestFeature::Vertex, r.local = 1;
    } else if (vc <= 0 && d1 >= 0 && d3 <= 0) {
      if (d1 == 0)
        r.point = a, r.feature = ClosestFeature::Vertex, r.local = 0;
      else
        r.point = a + (d1 / (d1 - d3)) * ab, r.feature = ClosestFeature::Edge, r.local = 0;
    } else {
      const Vec3 cp = p - c;
      const double d5 = ab.dot(cp), d6 = ac.dot(cp);
      const double vb = d5 * d2 - d1 * d6;
      const double va = d3 * d6 - d5 * d4;
      if (d6 >= 0 && d5 <= d6) {
        r.point = c, r.feature = ClosestFeature::Vertex, r.local = 2;
      } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        if (d2 == 0)
          r.point = a, r.feature = ClosestFeature::Vertex, r.local = 0;
        else
          r.point = c + (1.0 - d2 / (d2 - d6)) * Vec3(a - c), r.feature = ClosestFeature::Edge,
          r.local = 2;
      } else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        if (t == 0)
          r.point = b, r.feature = ClosestFeature::Vertex, r.local = 1;
        else
          r.point = b + t * Vec3(c - b), r.feature = ClosestFeature::Edge, r.local = 1;
      } else {
        const double denom = 1.0 / (va + vb + vc);
        const double v = vb * denom, w = vc * denom;
        r.point = a + ab * v + ac * w, r.feature = ClosestFeature::Face, r.local = -1;
      }
    }
  }
  r.squared_distance = (p - r.point).squaredNorm();
  return r;
}
}  // namespace

TriangleClosest closestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  return closestPoint(p, a, b, c, thinness(a, b, c) <= kSliver);
}

std::string SurfaceTopology::brief() const {
  std::string s = std::to_string(triangles) + " triangles, " + std::to_string(vertices) +
                  " vertices, " + std::to_string(components) + " component(s), ";
  s += closed() ? "closed" : std::to_string(boundary_edges) + " boundary edges (open)";
  s += non_manifold_edges ? ", " + std::to_string(non_manifold_edges) + " non-manifold edges"
                          : ", manifold";
  s += inconsistent_edges
           ? ", " + std::to_string(inconsistent_edges) + " inconsistently oriented edges"
           : ", consistently oriented";
  if (degenerate_triangles)
    s += ", " + std::to_string(degenerate_triangles) + " degenerate triangles";
  return s;
}

namespace {

// Canonical index per point: the lowest index with bit-identical coordinates.
std::vector<int> weldIdentical(const std::vector<Vec3>& points) {
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](int i, int j) {
    const Vec3 &a = points[i], &b = points[j];
    if (a.x() != b.x()) return a.x() < b.x();
    if (a.y() != b.y()) return a.y() < b.y();
    if (a.z() != b.z()) return a.z() < b.z();
    return i < j;
  };
  std::sort(order.begin(), order.end(), less);
  std::vector<int> weld(points.size());
  for (std::size_t k = 0; k < order.size(); ++k)
    weld[order[k]] =
        (k > 0 && points[order[k]] == points[order[k - 1]]) ? weld[order[k - 1]] : order[k];
  return weld;
}

struct EdgeUse {
  std::uint64_t key;  // (min, max) canonical vertex pair
  int triangle;
  int local;     // edge k = vertex k -> k+1 of the triangle
  bool forward;  // min -> max in the triangle's order
};

int findRoot(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

// Topology, pseudonormals; fills impl.topology, weld, normals.
void analyse(SignedDistanceField::Impl& impl) {
  const auto& pts = impl.points;
  const auto& cells = impl.cells;
  impl.weld = weldIdentical(pts);
  SurfaceTopology& topo = impl.topology;
  topo = {};
  topo.triangles = cells.size();
  for (std::size_t i = 0; i < pts.size(); ++i) topo.vertices += impl.weld[i] == static_cast<int>(i);

  const std::size_t nt = cells.size();
  impl.face_normal.assign(nt, Vec3::Zero());
  impl.vertex_normal.assign(pts.size(), Vec3::Zero());
  impl.edge_normal.assign(nt, {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()});
  double volume6 = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const Vec3 &a = pts[cells[t][0]], &b = pts[cells[t][1]], &c = pts[cells[t][2]];
    volume6 += a.dot(b.cross(c));
    if (degenerate(a, b, c)) {
      ++topo.degenerate_triangles;
      continue;
    }
    const Vec3 n = (b - a).cross(c - a).normalized();
    impl.face_normal[t] = n;
    for (int k = 0; k < 3; ++k) {
      const Vec3& v = pts[cells[t][k]];
      const Vec3 e1 = pts[cells[t][(k + 1) % 3]] - v, e2 = pts[cells[t][(k + 2) % 3]] - v;
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      impl.vertex_normal[impl.weld[cells[t][k]]] += angle * n;
    }
  }
  topo.enclosed_volume_mm3 = volume6 / 6.0;

  std::vector<EdgeUse> uses;
  uses.reserve(3 * nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const auto u = static_cast<std::uint32_t>(impl.weld[cells[t][k]]);
      const auto v = static_cast<std::uint32_t>(impl.weld[cells[t][(k + 1) % 3]]);
      const std::uint64_t key = (std::uint64_t{std::min(u, v)} << 32) | std::max(u, v);
      uses.push_back({key, static_cast<int>(t), k, u < v});
    }
  std::sort(uses.begin(), uses.end(), [](const EdgeUse& x, const EdgeUse& y) {
    return x.key != y.key ? x.key < y.key : x.triangle < y.triangle;
  });
  std::vector<int> parent(nt);
  std::iota(parent.begin(), parent.end(), 0);
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i;
    Vec3 n = Vec3::Zero();
    while (j < uses.size() && uses[j].key == uses[i].key) n += impl.face_normal[uses[j++].triangle];
    ++topo.edges;
    const std::size_t count = j - i;
    if (count == 1) ++topo.boundary_edges;
    if (count >= 3) ++topo.non_manifold_edges;
    if (count == 2 && uses[i].forward == uses[i + 1].forward) ++topo.inconsistent_edges;
    for (std::size_t u = i; u < j; ++u) {
      impl.edge_normal[uses[u].triangle][uses[u].local] = n;
      parent[findRoot(parent, uses[u].triangle)] = findRoot(parent, uses[i].triangle);
    }
    i = j;
  }
  for (std::size_t t = 0; t < nt; ++t)
    topo.components += findRoot(parent, static_cast<int>(t)) == static_cast<int>(t);
}

// Lower bound on the squared distance from p to the vertices' hull under a node's disc; the
// margin (1e-10 of the coordinates' size) is far above the rounding of the bound and of the
// exact distances, so a triangle at the best distance is never pruned.
[[gnu::always_inline]] inline double discDistanceSquared(const NodeDisc& d, const Vec3& p,
                                                         double p_scale) {
  const Vec3 pc = p - d.centre;
  const double h_raw = d.normal.dot(pc);
  const double margin = 1e-10 * (p_scale + d.scale);
  const double h = std::max(std::abs(h_raw) - d.thickness - margin, 0.0);
  const double e = std::max((pc - h_raw * d.normal).norm() - d.radius - margin, 0.0);
  return h * h + e * e;
}

double boxDistanceSquared(const BvhNode& n, const Vec3& p) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double d = std::max(std::max(n.lo[a] - p[a], 0.0), p[a] - n.hi[a]);
    d2 += d * d;
  }
  return d2;
}

// Float bounds one float step beyond x (below / above), so a float box contains its double box
// with a margin far larger than the rounding of distances computed in double.
float floatBelow(double x) {
  float f = static_cast<float>(x);
  if (f > x) f = std::nextafter(f, -INFINITY);
  return std::nextafter(f, -INFINITY);
}
float floatAbove(double x) {
  float f = static_cast<float>(x);
  if (f < x) f = std::nextafter(f, INFINITY);
  return std::nextafter(f, INFINITY);
}

void buildBvh(SignedDistanceField::Impl& impl) {
  const auto& pts = impl.points;
  const auto& cells = impl.cells;
  const int nt = static_cast<int>(cells.size());
  std::vector<Vec3> centroid(nt);
  for (int t = 0; t < nt; ++t)
    centroid[t] = (pts[cells[t][0]] + pts[cells[t][1]] + pts[cells[t][2]]) / 3.0;
  std::vector<int> order(nt);
  std::iota(order.begin(), order.end(), 0);
  const int leaf = std::max(1, impl.options.leaf_size);

  std::vector<std::array<Vec3, 2>> box(nt);
  for (int t = 0; t < nt; ++t) {
    box[t] = {pts[cells[t][0]], pts[cells[t][0]]};
    for (int k = 1; k < 3; ++k) {
      box[t][0] = box[t][0].cwiseMin(pts[cells[t][k]]);
      box[t][1] = box[t][1].cwiseMax(pts[cells[t][k]]);
    }
  }
  // Surface-area heuristic over 16 centroid bins per axis (fewer overlapping boxes than a
  // median split, so fewer nodes visited per query); median split when binning cannot
  // separate. Deterministic: a pure function of the input order.
  auto splitPosition = [&](int begin, int end, const Vec3& clo, const Vec3& chi, int depth) {
    constexpr int kBins = 16;
    // Below this depth only median splits: the tree stays within the traversal stacks.
    constexpr int kMaxSahDepth = 40;
    auto area = [](const Vec3& lo, const Vec3& hi) {
      const Vec3 d = (hi - lo).cwiseMax(0.0);
      return d.x() * d.y() + d.y() * d.z() + d.z() * d.x();
    };
    double best_cost = INFINITY;
    int best_axis = -1, best_bin = 0;
    for (int axis = 0; axis < 3 && depth < kMaxSahDepth; ++axis) {
      const double extent = chi[axis] - clo[axis];
      if (!(extent > 0)) continue;
      std::array<int, kBins> count{};
      std::array<Vec3, kBins> blo, bhi;
      blo.fill(Vec3::Constant(INFINITY));
      bhi.fill(Vec3::Constant(-INFINITY));
      for (int i = begin; i < end; ++i) {
        const int t = order[i];
        const int b =
            std::min(kBins - 1, static_cast<int>(kBins * (centroid[t][axis] - clo[axis]) / extent));
        ++count[b];
        blo[b] = blo[b].cwiseMin(box[t][0]);
        bhi[b] = bhi[b].cwiseMax(box[t][1]);
      }
      std::array<double, kBins> right_cost{};
      Vec3 lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY);
      int n = 0;
      for (int b = kBins - 1; b > 0; --b) {
        lo = lo.cwiseMin(blo[b]), hi = hi.cwiseMax(bhi[b]), n += count[b];
        right_cost[b] = n ? n * area(lo, hi) : 0.0;
      }
      lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY), n = 0;
      for (int b = 0; b + 1 < kBins; ++b) {
        lo = lo.cwiseMin(blo[b]), hi = hi.cwiseMax(bhi[b]), n += count[b];
        if (n == 0 || n == end - begin) continue;
        const double cost = n * area(lo, hi) + right_cost[b + 1];
        if (cost < best_cost) best_cost = cost, best_axis = axis, best_bin = b;
      }
    }
    if (best_axis >= 0) {
      const double extent = chi[best_axis] - clo[best_axis];
      auto left = [&](int t) {
        return std::min(kBins - 1,
                        static_cast<int>(kBins * (centroid[t][best_axis] - clo[best_axis]) /
                                         extent)) <= best_bin;
      };
      const int mid = static_cast<int>(
          std::partition(order.begin() + begin, order.begin() + end, left) - order.begin());
      if (mid > begin && mid < end) return mid;
    }
    int axis;
    (chi - clo).maxCoeff(&axis);
    const int mid = begin + (end - begin) / 2;
    std::nth_element(
        order.begin() + begin, order.begin() + mid, order.begin() + end, [&](int x, int y) {
          return centroid[x][axis] != centroid[y][axis] ? centroid[x][axis] < centroid[y][axis]
                                                        : x < y;
        });
    return mid;
  };
  impl.pairs.clear();
  impl.pairs.reserve(nt / leaf + 2);
  impl.pairs.emplace_back();                      // the root and an unused partner
  impl.pair_parent.assign(1, -1);
  impl.leaf_of.resize(nt);
  std::vector<std::array<Vec3, 2>> node_box(2);   // double boxes, for the winding radii
  std::vector<std::array<int, 2>> node_range(2);  // packed triangles under each node
  auto build = [&](auto&& self, int index, int begin, int end, int depth) -> void {
    Vec3 lo = Vec3::Constant(INFINITY), hi = Vec3::Constant(-INFINITY);
    Vec3 clo = lo, chi = hi;
    for (int i = begin; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        lo = lo.cwiseMin(pts[cells[order[i]][k]]);
        hi = hi.cwiseMax(pts[cells[order[i]][k]]);
      }
      clo = clo.cwiseMin(centroid[order[i]]);
      chi = chi.cwiseMax(centroid[order[i]]);
    }
    node_box[index] = {lo, hi};
    node_range[index] = {begin, end};
    auto node = [&]() -> BvhNode& { return impl.pairs[index >> 1].node[index & 1]; };
    for (int a = 0; a < 3; ++a) node().lo[a] = floatBelow(lo[a]), node().hi[a] = floatAbove(hi[a]);
    if (end - begin <= leaf) {
      node().first = begin;
      node().count = end - begin;
      std::fill(impl.leaf_of.begin() + begin, impl.leaf_of.begin() + end, index);
      return;
    }
    const int mid = splitPosition(begin, end, clo, chi, depth);
    const int child = 2 * static_cast<int>(impl.pairs.size());
    impl.pairs.emplace_back();
    impl.pair_parent.push_back(index);
    node_box.resize(child + 2);
    node_range.resize(child + 2);
    node().first = child;
    self(self, child, begin, mid, depth + 1);
    self(self, child + 1, mid, end, depth + 1);
  };
  build(build, 0, 0, nt, 0);
  impl.bounds = {node_box[0][0], node_box[0][1]};
  impl.packed.resize(nt);
  impl.packed_index.resize(nt);
  impl.packed_bound.resize(nt);
  for (int i = 0; i < nt; ++i) {
    const auto& c = cells[order[i]];
    PackedTriangle& t = impl.packed[i];
    t.a = pts[c[0]], t.b = pts[c[1]], t.c = pts[c[2]];
    t.id = order[i];
    t.thin = thinness(t.a, t.b, t.c) <= kSliver;
    TriangleBound& bound = impl.packed_bound[i];
    bound.centre = (t.a + t.b + t.c) / 3.0;
    bound.normal = t.thin ? Vec3::Zero() : Vec3((t.b - t.a).cross(t.c - t.a).normalized());
    bound.radius = t.thin ? INFINITY
                          : std::sqrt(std::max({(t.a - bound.centre).squaredNorm(),
                                                (t.b - bound.centre).squaredNorm(),
                                                (t.c - bound.centre).squaredNorm()}));
    bound.scale = std::max({t.a.lpNorm<Eigen::Infinity>(), t.b.lpNorm<Eigen::Infinity>(),
                            t.c.lpNorm<Eigen::Infinity>()});
    impl.packed_index[order[i]] = i;
  }

  // Winding-number far field, children before parents (children have higher indices).
  const int count = impl.nodeCount();
  impl.winding_nodes.assign(count, {Vec3::Zero(), Vec3::Zero(), 0.0});
  std::vector<double> area(count, 0.0);
  for (int n = count - 1; n >= 0; --n) {
    if (n == 1) continue;  // the root's unused partner
    const BvhNode& node = impl.node(n);
    WindingNode& w = impl.winding_nodes[n];
    Vec3 weighted = Vec3::Zero();
    if (node.count > 0) {
      for (int i = node.first; i < node.first + node.count; ++i) {
        const PackedTriangle& t = impl.packed[i];
        const Vec3 an = 0.5 * (t.b - t.a).cross(t.c - t.a);
        w.area_normal += an;
        area[n] += an.norm();
        weighted += an.norm() * (t.a + t.b + t.c) / 3.0;
      }
    } else {
      for (int child : {node.first, node.first + 1}) {
        w.area_normal += impl.winding_nodes[child].area_normal;
        area[n] += area[child];
        weighted += area[child] * impl.winding_nodes[child].centre;
      }
    }
    const auto& [lo, hi] = node_box[n];
    w.centre = area[n] > 0 ? Vec3(weighted / area[n]) : Vec3(0.5 * (lo + hi));
    // The box corner farthest from the centre bounds every vertex in the node.
    double r2 = 0;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3 q((corner & 1) ? hi[0] : lo[0], (corner & 2) ? hi[1] : lo[1],
                   (corner & 4) ? hi[2] : lo[2]);
      r2 = std::max(r2, (q - w.centre).squaredNorm());
    }
    w.radius = std::sqrt(r2);
  }

  impl.discs.assign(count, NodeDisc{Vec3::Zero(), Vec3::Zero(), INFINITY, 0.0, 0.0});
  for (int n = 0; n < count; ++n) {
    if (n == 1) continue;
    NodeDisc& d = impl.discs[n];
    const auto [begin, end] = node_range[n];
    const Vec3& an = impl.winding_nodes[n].area_normal;
    // A folded node (the normals cancel) gets no preferred plane: a sphere.
    d.normal = an.norm() > 0.5 * area[n] && area[n] > 0 ? Vec3(an.normalized()) : Vec3::Zero();
    Vec3 sum = Vec3::Zero();
    for (int i = begin; i < end; ++i) sum += impl.packed[i].a + impl.packed[i].b + impl.packed[i].c;
    d.centre = sum / (3.0 * (end - begin));
    d.radius = 0, d.thickness = 0, d.scale = 0;
    for (int i = begin; i < end; ++i)
      for (const Vec3* v : {&impl.packed[i].a, &impl.packed[i].b, &impl.packed[i].c}) {
        const Vec3 vc = *v - d.centre;
        const double h = d.normal.dot(vc);
        d.thickness = std::max(d.thickness, std::abs(h));
        d.radius = std::max(d.radius, (vc - h * d.normal).norm());
        d.scale = std::max(d.scale, v->lpNorm<Eigen::Infinity>());
      }
  }
}

// Signed solid angle of triangle (a, b, c) seen from the origin (Van Oosterom & Strackee);
// positive when the triangle's normal points away from the origin.
double solidAngle(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = a.norm(), lb = b.norm(), lc = c.norm();
  const double det = a.dot(b.cross(c));
  const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
  return 2.0 * std::atan2(det, den);
}

}  // namespace

namespace {
// The closest triangle found so far for one point, and the test of one more candidate.
struct ClosestSearch {
  const SignedDistanceField::Impl& f;
  const Vec3& p;
  const double p_scale;
  ClosestHit best;
  ClosestSearch(const SignedDistanceField::Impl& field, const Vec3& point, double max_squared)
      : f(field), p(point), p_scale(point.lpNorm<Eigen::Infinity>()) {
    best.squared_distance = max_squared;
  }
  // Packed triangle i; ties go to the lowest cell index, so the order of candidates never
  // matters.
  void consider(int i) {
    // Bounding-cylinder rejection, the height alone first.
    const TriangleBound& bound = f.packed_bound[i];
    const Vec3 pc = p - bound.centre;
    const double h_raw = bound.normal.dot(pc);
    const double h = cylinderHeight(bound, h_raw, p_scale);
    if (h * h > best.squared_distance) return;
    const double e = cylinderOffset(bound, pc, h_raw, p_scale);
    if (h * h + e * e > best.squared_distance) return;
    const PackedTriangle& t = f.packed[i];
    const TriangleClosest r = closestPoint(p, t.a, t.b, t.c, t.thin);
    if (r.squared_distance < best.squared_distance ||
        (r.squared_distance == best.squared_distance &&
         (best.triangle < 0 || t.id < best.triangle))) {
      best.squared_distance = r.squared_distance;
      best.triangle = t.id;
      best.local = r;
    }
  }
  // The subtree under node `start`: nearest child first; the farther one waits on the stack
  // with its lower bound, and is dropped when popped if the bound has shrunk below it
  // meanwhile.
  void descend(int start) {
    const BvhNode& s = f.node(start);
    if (boxDistanceSquared(s, p) > best.squared_distance) return;
    if (s.count > 0 && discDistanceSquared(f.discs[start], p, p_scale) > best.squared_distance)
      return;
    struct Pending {
      int node;
      double d2;
    };
    Pending stack[128];
    int top = 0;
    int current = start;
    for (;;) {
      const BvhNode& n = f.node(current);
      if (n.count > 0) {
        for (int i = n.first; i < n.first + n.count; ++i) consider(i);
      } else {
        const BvhNodePair& children = f.pairs[static_cast<std::size_t>(n.first) >> 1];
        double dl = boxDistanceSquared(children.node[0], p),
               dr = boxDistanceSquared(children.node[1], p);
        // The disc only where the box did not prune already.
        if (dl <= best.squared_distance && children.node[0].count > 0)
          dl = std::max(dl, discDistanceSquared(f.discs[n.first], p, p_scale));
        if (dr <= best.squared_distance && children.node[1].count > 0)
          dr = std::max(dr, discDistanceSquared(f.discs[n.first + 1], p, p_scale));
        const bool left_first = dl <= dr;
        const double dn = left_first ? dl : dr, df = left_first ? dr : dl;
        if (dn <= best.squared_distance) {
          if (df <= best.squared_distance) stack[top++] = {left_first ? n.first + 1 : n.first, df};
          current = left_first ? n.first : n.first + 1;
          continue;
        }
      }
      while (top > 0 && stack[top - 1].d2 > best.squared_distance) --top;
      if (top == 0) break;
      current = stack[--top].node;
    }
  }
};
}  // namespace

void SignedDistanceField::Impl::gatherLeaves(const Vec3& p, double radius,
                                             std::vector<int>& leaves) const {
  leaves.clear();
  const double r2 = radius * radius;
  const double p_scale = p.lpNorm<Eigen::Infinity>();
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const int n = stack[--top];
    const BvhNode& bn = node(n);
    if (boxDistanceSquared(bn, p) > r2 || discDistanceSquared(discs[n], p, p_scale) > r2) continue;
    if (bn.count > 0) {
      leaves.push_back(n);
    } else {
      stack[top++] = bn.first + 1;
      stack[top++] = bn.first;
    }
  }
}

namespace {
// Eight doubles, one per point (or candidate), and their masks, in two AVX2 registers: plain
// IEEE operations lane by lane, so each lane computes exactly what the scalar code computes
// (no fused multiply-adds: -ffp-contract=off). Intrinsics rather than GCC's vector extensions,
// which GCC 12 lowers lane by lane in scalar code under a target attribute.
constexpr int kLanes = SignedDistanceField::Impl::kLanes;
static_assert(kLanes == 8);
#pragma GCC push_options
#pragma GCC target("avx2")
struct Lanes {
  __m256d h[2];
};
struct Mask {
  __m256d h[2];
};
inline Lanes broadcast(double x) { return {_mm256_set1_pd(x), _mm256_set1_pd(x)}; }
inline Lanes load(const double* x) { return {_mm256_loadu_pd(x), _mm256_loadu_pd(x + 4)}; }
inline void store(const Lanes& a, double* x) {
  _mm256_storeu_pd(x, a.h[0]), _mm256_storeu_pd(x + 4, a.h[1]);
}
#define ARTERIA_LANES_BINARY(op, intrinsic)                                            \
  inline Lanes operator op(const Lanes& a, const Lanes& b) {                           \
    return {intrinsic(a.h[0], b.h[0]), intrinsic(a.h[1], b.h[1])};                     \
  }                                                                                    \
  inline Lanes operator op(const Lanes& a, double b) { return a op broadcast(b); }     \
  inline Lanes operator op(double a, const Lanes& b) { return broadcast(a) op b; }
ARTERIA_LANES_BINARY(+, _mm256_add_pd)
ARTERIA_LANES_BINARY(-, _mm256_sub_pd)
ARTERIA_LANES_BINARY(*, _mm256_mul_pd)
ARTERIA_LANES_BINARY(/, _mm256_div_pd)
#undef ARTERIA_LANES_BINARY
#define ARTERIA_LANES_COMPARE(op, predicate)                                       \
  inline Mask operator op(const Lanes& a, const Lanes& b) {                        \
    return {_mm256_cmp_pd(a.h[0], b.h[0], predicate),                              \
            _mm256_cmp_pd(a.h[1], b.h[1], predicate)};                             \
  }                                                                                \
  inline Mask operator op(const Lanes& a, double b) { return a op broadcast(b); }
ARTERIA_LANES_COMPARE(<, _CMP_LT_OQ)
ARTERIA_LANES_COMPARE(<=, _CMP_LE_OQ)
ARTERIA_LANES_COMPARE(>, _CMP_GT_OQ)
ARTERIA_LANES_COMPARE(>=, _CMP_GE_OQ)
ARTERIA_LANES_COMPARE(==, _CMP_EQ_OQ)
#undef ARTERIA_LANES_COMPARE
inline Mask operator&(const Mask& a, const Mask& b) {
  return {_mm256_and_pd(a.h[0], b.h[0]), _mm256_and_pd(a.h[1], b.h[1])};
}
inline Mask operator|(const Mask& a, const Mask& b) {
  return {_mm256_or_pd(a.h[0], b.h[0]), _mm256_or_pd(a.h[1], b.h[1])};
}
// a & ~b
inline Mask andNot(const Mask& a, const Mask& b) {
  return {_mm256_andnot_pd(b.h[0], a.h[0]), _mm256_andnot_pd(b.h[1], a.h[1])};
}
// m ? a : b
inline Lanes select(const Mask& m, const Lanes& a, const Lanes& b) {
  return {_mm256_blendv_pd(b.h[0], a.h[0], m.h[0]), _mm256_blendv_pd(b.h[1], a.h[1], m.h[1])};
}
inline Lanes max0(const Lanes& a) { return select(a > 0.0, a, broadcast(0.0)); }
inline Lanes abs(const Lanes& a) {
  const __m256d sign = _mm256_set1_pd(-0.0);
  return {_mm256_andnot_pd(sign, a.h[0]), _mm256_andnot_pd(sign, a.h[1])};
}
inline Lanes sqrt(const Lanes& a) { return {_mm256_sqrt_pd(a.h[0]), _mm256_sqrt_pd(a.h[1])}; }
inline int bits(const Mask& m) {
  return _mm256_movemask_pd(m.h[0]) | _mm256_movemask_pd(m.h[1]) << 4;
}

// closestPoint(p, a, b, c, false).squared_distance for eight points, the same operations in
// the same order (Eigen's 3-vector dot products and norms sum x, y, then z), every Voronoi
// region evaluated and each point's own selected. Cell indices and packed indices are held as
// doubles (exact below 2^53).
void closestLanesAvx2(const PackedTriangle* packed, const int* candidates, std::size_t count,
                      const double* px, const double* py, const double* pz, double* best_squared,
                      int* best_packed) {
  const Lanes x = load(px), y = load(py), z = load(pz);
  Lanes best = load(best_squared);
  double ids[kLanes], indices[kLanes];
  for (int l = 0; l < kLanes; ++l) {
    indices[l] = best_packed[l];
    ids[l] = best_packed[l] >= 0 ? packed[best_packed[l]].id : INFINITY;
  }
  Lanes best_id = load(ids), best_index = load(indices);
  for (std::size_t n = 0; n < count; ++n) {
    const int index = candidates[n];
    const PackedTriangle& t = packed[index];
    Lanes squared;
    if (t.thin) [[unlikely]] {
      double s[kLanes];
      for (int l = 0; l < kLanes; ++l)
        s[l] = closestPointThin(Vec3(px[l], py[l], pz[l]), t.a, t.b, t.c).squared_distance;
      squared = load(s);
    } else {
      const double ax = t.a.x(), ay = t.a.y(), az = t.a.z();
      const double bx = t.b.x(), by = t.b.y(), bz = t.b.z();
      const double cx = t.c.x(), cy = t.c.y(), cz = t.c.z();
      const double abx = bx - ax, aby = by - ay, abz = bz - az;
      const double acx = cx - ax, acy = cy - ay, acz = cz - az;
      const Lanes apx = x - ax, apy = y - ay, apz = z - az;
      const Lanes d1 = (abx * apx + aby * apy) + abz * apz;
      const Lanes d2 = (acx * apx + acy * apy) + acz * apz;
      const Lanes bpx = x - bx, bpy = y - by, bpz = z - bz;
      const Lanes d3 = (abx * bpx + aby * bpy) + abz * bpz;
      const Lanes d4 = (acx * bpx + acy * bpy) + acz * bpz;
      const Lanes vc = d1 * d4 - d3 * d2;
      const Lanes cpx = x - cx, cpy = y - cy, cpz = z - cz;
      const Lanes d5 = (abx * cpx + aby * cpy) + abz * cpz;
      const Lanes d6 = (acx * cpx + acy * cpy) + acz * cpz;
      const Lanes vb = d5 * d2 - d1 * d6;
      const Lanes va = d3 * d6 - d5 * d4;
      // The regions in closestPoint's order: the first that holds is the point's.
      const Mask at_a = (d1 <= 0.0) & (d2 <= 0.0);
      const Mask at_b = andNot((d3 >= 0.0) & (d4 <= d3), at_a);
      Mask taken = at_a | at_b;
      const Mask on_ab = andNot((vc <= 0.0) & (d1 >= 0.0) & (d3 <= 0.0), taken);
      taken = taken | on_ab;
      const Mask at_c = andNot((d6 >= 0.0) & (d5 <= d6), taken);
      taken = taken | at_c;
      const Mask on_ca = andNot((vb <= 0.0) & (d2 >= 0.0) & (d6 <= 0.0), taken);
      taken = taken | on_ca;
      const Lanes e43 = d4 - d3, e56 = d5 - d6;
      const Mask on_bc = andNot((va <= 0.0) & (e43 >= 0.0) & (e56 >= 0.0), taken);
      // Face (the remaining lanes): a + ab v + ac w.
      const Lanes denom = 1.0 / ((va + vb) + vc);
      const Lanes v = vb * denom, w = vc * denom;
      Lanes qx = (ax + abx * v) + acx * w, qy = (ay + aby * v) + acy * w,
            qz = (az + abz * v) + acz * w;
      // Edge bc: b + t (c - b), or b itself when t == 0.
      const Lanes tbc = e43 / (e43 + e56);
      qx = select(on_bc, bx + tbc * (cx - bx), qx);
      qy = select(on_bc, by + tbc * (cy - by), qy);
      qz = select(on_bc, bz + tbc * (cz - bz), qz);
      // Edge ca: c + (1 - d2 / (d2 - d6)) (a - c).
      const Lanes sca = 1.0 - d2 / (d2 - d6);
      qx = select(on_ca, cx + sca * (ax - cx), qx);
      qy = select(on_ca, cy + sca * (ay - cy), qy);
      qz = select(on_ca, cz + sca * (az - cz), qz);
      // Edge ab: a + (d1 / (d1 - d3)) ab.
      const Lanes tab = d1 / (d1 - d3);
      qx = select(on_ab, ax + tab * abx, qx);
      qy = select(on_ab, ay + tab * aby, qy);
      qz = select(on_ab, az + tab * abz, qz);
      // Vertices, including the edge cases that closestPoint sends to a vertex.
      const Mask to_a = at_a | (on_ab & (d1 == 0.0)) | (on_ca & (d2 == 0.0));
      const Mask to_b = at_b | (on_bc & (tbc == 0.0));
      qx = select(to_a, broadcast(ax), select(to_b, broadcast(bx), select(at_c, broadcast(cx), qx)));
      qy = select(to_a, broadcast(ay), select(to_b, broadcast(by), select(at_c, broadcast(cy), qy)));
      qz = select(to_a, broadcast(az), select(to_b, broadcast(bz), select(at_c, broadcast(cz), qz)));
      const Lanes dx = x - qx, dy = y - qy, dz = z - qz;
      squared = (dx * dx + dy * dy) + dz * dz;
    }
    const Lanes id = broadcast(t.id);
    const Mask better = (squared < best) | ((squared == best) & (id < best_id));
    if (!bits(better)) continue;
    best = select(better, squared, best);
    best_id = select(better, id, best_id);
    best_index = select(better, broadcast(index), best_index);
  }
  store(best, best_squared);
  store(best_index, indices);
  for (int l = 0; l < kLanes; ++l) best_packed[l] = static_cast<int>(indices[l]);
}

// cylinderDistanceSquared of eight candidates at a time, the same operations lane by lane; the
// indices of those within `limit` (squared mm) go to `out`, which returns their count.
std::size_t nearLanesAvx2(const double* cx, const double* cy, const double* cz,
                          const double* nx, const double* ny, const double* nz,
                          const double* radius, const double* scale, const int* index,
                          std::size_t count, double px, double py, double pz, double p_scale,
                          double limit, int* out) {
  std::size_t kept = 0;
  for (std::size_t t = 0; t < count; t += kLanes) {
    const Lanes s = load(scale + t);
    const Lanes pcx = px - load(cx + t), pcy = py - load(cy + t), pcz = pz - load(cz + t);
    const Lanes h_raw = (load(nx + t) * pcx + load(ny + t) * pcy) + load(nz + t) * pcz;
    const Lanes h = max0(abs(h_raw) - 1e-12 * (p_scale + s));
    const Lanes q = max0(((pcx * pcx + pcy * pcy) + pcz * pcz) - h_raw * h_raw);
    const Lanes e = max0((sqrt(q) - load(radius + t)) - 1e-7 * (p_scale + s));
    int pass = bits((h * h + e * e) <= limit);
    // Without branches: which candidates pass is unpredictable.
    for (int l = 0; l < kLanes; ++l) {
      out[kept] = index[std::min(t + l, count - 1)];
      kept += (pass >> l & 1) && t + l < count;
    }
  }
  return kept;
}
#pragma GCC pop_options

const bool kHaveAvx2 = __builtin_cpu_supports("avx2");
}  // namespace

void SignedDistanceField::Impl::closestOfLanes(const std::array<Vec3, kLanes>& p,
                                               std::span<const int> candidates,
                                               LaneClosest& best) const {
  if (kHaveAvx2) {
    double px[kLanes], py[kLanes], pz[kLanes];
    for (int l = 0; l < kLanes; ++l) px[l] = p[l].x(), py[l] = p[l].y(), pz[l] = p[l].z();
    closestLanesAvx2(packed.data(), candidates.data(), candidates.size(), px, py, pz,
                     best.squared_distance.data(), best.packed.data());
    return;
  }
  // Without AVX2, the scalar code itself (the reference the lanes reproduce).
  for (int l = 0; l < kLanes; ++l)
    for (const int i : candidates) {
      const PackedTriangle& t = packed[i];
      const double d2 = closestPoint(p[l], t.a, t.b, t.c, t.thin).squared_distance;
      const int b = best.packed[l];
      if (d2 < best.squared_distance[l] ||
          (d2 == best.squared_distance[l] && (b < 0 || t.id < packed[b].id)))
        best.squared_distance[l] = d2, best.packed[l] = i;
    }
}

void SignedDistanceField::Impl::CandidateBounds::assign(const Impl& f, std::span<const int> from) {
  const std::size_t n = from.size();
  // Padded to whole SIMD groups with copies of the last candidate.
  const std::size_t padded = (n + kLanes - 1) / kLanes * kLanes;
  for (auto* v : {&cx, &cy, &cz, &nx, &ny, &nz, &radius, &scale}) v->resize(padded);
  index.assign(from.begin(), from.end());
  for (std::size_t t = 0; t < padded; ++t) {
    const TriangleBound& b = f.packed_bound[from[std::min(t, n - 1)]];
    cx[t] = b.centre.x(), cy[t] = b.centre.y(), cz[t] = b.centre.z();
    nx[t] = b.normal.x(), ny[t] = b.normal.y(), nz[t] = b.normal.z();
    radius[t] = b.radius, scale[t] = b.scale;
  }
  bounds = &f.packed_bound;
}

void SignedDistanceField::Impl::CandidateBounds::near(const Vec3& p, double radius_mm,
                                                      std::vector<int>& out) const {
  const double limit = radius_mm * radius_mm;
  const double p_scale = p.lpNorm<Eigen::Infinity>();
  if (kHaveAvx2) {
    out.resize(index.size() + kLanes);
    out.resize(nearLanesAvx2(cx.data(), cy.data(), cz.data(), nx.data(), ny.data(), nz.data(),
                             radius.data(), scale.data(), index.data(), index.size(), p.x(),
                             p.y(), p.z(), p_scale, limit, out.data()));
    return;
  }
  out.clear();
  for (const int i : index)
    if (cylinderDistanceSquared((*bounds)[i], p, p_scale) <= limit) out.push_back(i);
}

ClosestHit SignedDistanceField::Impl::hitOn(const Vec3& p, int i) const {
  const PackedTriangle& t = packed[i];
  ClosestHit hit;
  hit.local = closestPoint(p, t.a, t.b, t.c, t.thin);
  hit.squared_distance = hit.local.squared_distance;
  hit.triangle = t.id;
  return hit;
}

ClosestHit SignedDistanceField::Impl::closest(const Vec3& p, double max_squared, int hint) const {
  ClosestSearch search(*this, p, max_squared);
  if (hint < 0) {
    search.descend(0);
    return search.best;
  }
  // From the hint's leaf up to the root, searching each sibling subtree on the way: together
  // with the leaf they are the whole tree, so the answer is the same as from the root. A
  // nearby hint (the previous query's answer) makes this far cheaper than descending from the
  // root: the leaf and its neighbouring subtrees hold the answer, and the bound it gives
  // prunes each higher sibling with one box test.
  const int start = packed_index[hint];
  search.consider(start);
  int n = leaf_of[start];
  const BvhNode& leaf = node(n);
  for (int i = leaf.first; i < leaf.first + leaf.count; ++i)
    if (i != start) search.consider(i);
  for (; n != 0; n = parent(n)) search.descend(n ^ 1);
  return search.best;
}

double SignedDistanceField::Impl::windingExact(const Vec3& p) const {
  double sum = 0;
  for (const PackedTriangle& t : packed) sum += solidAngle(t.a - p, t.b - p, t.c - p);
  return sum / (4.0 * std::numbers::pi);
}

double SignedDistanceField::Impl::winding(const Vec3& p) const {
  const double beta2 = options.winding_beta * options.winding_beta;
  double sum = 0;
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const int n = stack[--top];
    const WindingNode& w = winding_nodes[n];
    const Vec3 r = w.centre - p;
    const double r2 = r.squaredNorm();
    if (r2 > beta2 * w.radius * w.radius) {
      sum += r.dot(w.area_normal) / (r2 * std::sqrt(r2));
      continue;
    }
    const BvhNode& bn = node(n);
    if (bn.count > 0) {
      for (int i = bn.first; i < bn.first + bn.count; ++i) {
        const PackedTriangle& t = packed[i];
        sum += solidAngle(t.a - p, t.b - p, t.c - p);
      }
      continue;
    }
    stack[top++] = bn.first + 1;  // left child summed first
    stack[top++] = bn.first;
  }
  return sum / (4.0 * std::numbers::pi);
}

bool SignedDistanceField::Impl::insideByWinding(const Vec3& p) const {
  // |w| so that a closed surface oriented inward still has its inside negative.
  double w = std::abs(winding(p));
  // The dipole far field is accurate to a few percent; near 1/2 decide exactly.
  if (std::abs(w - 0.5) < 0.2) w = std::abs(windingExact(p));
  return w > 0.5;
}

bool SignedDistanceField::Impl::negative(const Vec3& p, const ClosestHit& hit) const {
  if (hit.triangle < 0 || hit.squared_distance == 0) return false;
  switch (rule) {
    case SignRule::WindingNumber:
      return insideByWinding(p);
    case SignRule::Pseudonormal: {
      const auto& cell = cells[hit.triangle];
      const Vec3* n = &face_normal[hit.triangle];
      if (hit.local.feature == ClosestFeature::Edge)
        n = &edge_normal[hit.triangle][hit.local.local];
      if (hit.local.feature == ClosestFeature::Vertex)
        n = &vertex_normal[weld[cell[hit.local.local]]];
      return (p - hit.local.point).dot(*n) < 0;
    }
    default:
      return false;
  }
}

DistanceQuery SignedDistanceField::Impl::toQuery(const Vec3& p, const ClosestHit& hit) const {
  DistanceQuery q;
  const double d = std::sqrt(hit.squared_distance);
  q.distance = negative(p, hit) ? -d : d;
  q.closest = hit.local.point;
  q.triangle = hit.triangle;
  q.feature = hit.local.feature;
  q.feature_vertex =
      hit.local.feature == ClosestFeature::Face ? -1 : cells[hit.triangle][hit.local.local];
  return q;
}

SurfaceTopology analyseSurface(const TriangleMesh& mesh) {
  if (const std::string why = validateMesh(mesh); !why.empty()) throw InvalidInput("mesh", why);
  SignedDistanceField::Impl impl;
  impl.points = mesh.points;
  impl.cells = mesh.cells;
  analyse(impl);
  return impl.topology;
}

const char* toString(SignRule rule) {
  switch (rule) {
    case SignRule::Auto:
      return "auto";
    case SignRule::WindingNumber:
      return "winding";
    case SignRule::Pseudonormal:
      return "pseudonormal";
    case SignRule::Unsigned:
      return "unsigned";
  }
  return "?";
}

SignRule parseSignRule(const std::string& name) {
  for (SignRule r :
       {SignRule::Auto, SignRule::WindingNumber, SignRule::Pseudonormal, SignRule::Unsigned})
    if (name == toString(r)) return r;
  throw InvalidOption("--sign",
                      "'" + name + "' is not one of auto, winding, pseudonormal, unsigned");
}

std::string SignedDistanceOptions::validate() const {
  if (!(winding_beta >= 1.0 && std::isfinite(winding_beta)))
    return "winding_beta must be >= 1 (got " + std::to_string(winding_beta) + ")";
  if (leaf_size < 1 || leaf_size > 64) return "leaf_size must be in 1..64";
  return {};
}

SignedDistanceField::SignedDistanceField(const TriangleMesh& mesh,
                                         const SignedDistanceOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (const std::string why = options.validate(); !why.empty())
    throw InvalidOption("SignedDistanceOptions", why);
  if (mesh.cells.empty()) throw InvalidInput(options.subject, "has no triangles");
  if (const std::string why = validateMesh(mesh); !why.empty())
    throw InvalidInput(options.subject, why);
  impl_->options = options;
  impl_->points = mesh.points;
  impl_->cells = mesh.cells;
  analyse(*impl_);
  const SurfaceTopology& topo = impl_->topology;
  if (options.reject_non_manifold && !topo.manifold())
    throw InvalidInput(options.subject,
                       "is not manifold: " + std::to_string(topo.non_manifold_edges) +
                           " edges are shared by three or more triangles");
  if (options.require_consistent_orientation && !topo.consistentlyOriented())
    throw InvalidInput(options.subject,
                       "is not consistently oriented: " + std::to_string(topo.inconsistent_edges) +
                           " edges are traversed twice in the same direction");
  impl_->rule = options.sign;
  if (impl_->rule == SignRule::Auto)
    impl_->rule = topo.closed() ? SignRule::WindingNumber : SignRule::Pseudonormal;
  buildBvh(*impl_);
}

SignedDistanceField::~SignedDistanceField() = default;
SignedDistanceField::SignedDistanceField(SignedDistanceField&&) noexcept = default;
SignedDistanceField& SignedDistanceField::operator=(SignedDistanceField&&) noexcept = default;

const SurfaceTopology& SignedDistanceField::topology() const { return impl_->topology; }
SignRule SignedDistanceField::signRule() const { return impl_->rule; }

std::pair<Vec3, Vec3> SignedDistanceField::bounds() const {
  const auto& [lo, hi] = impl_->bounds;
  return {lo, hi};
}

DistanceQuery SignedDistanceField::query(const Vec3& p) const {
  return impl_->toQuery(p, impl_->closest(p));
}

double SignedDistanceField::unsignedDistance(const Vec3& p, double max_distance_mm) const {
  const ClosestHit hit = impl_->closest(p, max_distance_mm * max_distance_mm);
  return hit.triangle < 0 ? INFINITY : std::sqrt(hit.squared_distance);
}

double SignedDistanceField::windingNumber(const Vec3& p) const { return impl_->winding(p); }

namespace {
void requireFinite(std::span<const Vec3> points) {
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite())
      throw InvalidInput("points", "point " + std::to_string(i) + " has a non-finite coordinate");
}

// Spreads the low 10 bits of v to every third bit (Morton interleave).
std::uint32_t spreadBits(std::uint32_t v) {
  v &= 0x3ff;
  v = (v | (v << 16)) & 0x030000ff;
  v = (v | (v << 8)) & 0x0300f00f;
  v = (v | (v << 4)) & 0x030c30c3;
  v = (v | (v << 2)) & 0x09249249;
  return v;
}

// Indices of `points` in Morton (Z-curve) order of their positions on a 1024^3 lattice over
// their bounding box, ties in input order. Queries taken in this order are near their
// predecessors: the tree's paths stay in cache and each closest triangle is a tight first bound
// for the next query. Only the speed depends on the order, never the results.
std::vector<std::size_t> spatialOrder(std::span<const Vec3> points) {
  const std::size_t n = points.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  if (n < 4096) return order;
  Vec3 lo = points[0], hi = points[0];
  for (const Vec3& p : points) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const Vec3 scale = (1023.0 / (hi - lo).cwiseMax(1e-300).array()).matrix();
  std::vector<std::uint32_t> key(n), next_key(n);
  std::vector<std::size_t> next_order(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const Vec3 q = (points[i] - lo).cwiseProduct(scale);
                        key[i] = spreadBits(static_cast<std::uint32_t>(q.x())) |
                                 spreadBits(static_cast<std::uint32_t>(q.y())) << 1 |
                                 spreadBits(static_cast<std::uint32_t>(q.z())) << 2;
                      }
                    });
  // Least-significant-digit radix sort, two stable passes of 15 bits.
  for (int shift : {0, 15}) {
    std::vector<std::size_t> start(1 << 15, 0);
    for (std::size_t i = 0; i < n; ++i) ++start[(key[i] >> shift) & 0x7fff];
    std::size_t sum = 0;
    for (std::size_t& s : start) sum += std::exchange(s, sum);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t to = start[(key[i] >> shift) & 0x7fff]++;
      next_key[to] = key[i];
      next_order[to] = order[i];
    }
    key.swap(next_key);
    order.swap(next_order);
  }
  return order;
}

// In curve order the points and outputs are read and written at random places; fetching them
// a few queries ahead hides that latency, which otherwise costs as much as the search.
template <class Out>
void prefetchAhead(std::span<const Vec3> points, const std::vector<Out>& out,
                   const std::vector<std::size_t>& order, std::size_t k, std::size_t end) {
  constexpr std::size_t kAhead = 16;
  if (k + kAhead < end) {
    __builtin_prefetch(&points[order[k + kAhead]]);
    __builtin_prefetch(&out[order[k + kAhead]], 1);
  }
}

// Runs body(order_begin, order_end) over consecutive ranges of [0, n), TBB-parallel, with
// progress reported between chunks.
template <class F>
void forChunks(std::size_t n, const ProgressCallback& progress, std::string_view stage, F&& body) {
  // Progress granularity; results do not depend on it. Large, because each chunk ends by
  // waiting for its slowest thread.
  constexpr std::size_t kChunk = 1 << 18;
  for (std::size_t begin = 0; begin < n; begin += kChunk) {
    reportProgress(progress, static_cast<double>(begin) / std::max<std::size_t>(n, 1), stage);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(begin, std::min(n, begin + kChunk), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
  }
  reportProgress(progress, 1.0, stage);
}
}  // namespace

std::vector<double> SignedDistanceField::signedDistances(std::span<const Vec3> points,
                                                         const ProgressCallback& progress) const {
  requireFinite(points);
  std::vector<double> out(points.size());
  const std::vector<std::size_t> order = spatialOrder(points);
  forChunks(points.size(), progress, "distances", [&](std::size_t begin, std::size_t end) {
    int hint = -1;  // the previous query's triangle: only a first bound, never the answer
    for (std::size_t k = begin; k != end; ++k) {
      prefetchAhead(points, out, order, k, end);
      const Vec3& p = points[order[k]];
      const ClosestHit hit = impl_->closest(p, INFINITY, hint);
      hint = hit.triangle;
      const double d = std::sqrt(hit.squared_distance);
      out[order[k]] = impl_->negative(p, hit) ? -d : d;
    }
  });
  return out;
}

std::vector<DistanceQuery> SignedDistanceField::queries(std::span<const Vec3> points,
                                                        const ProgressCallback& progress) const {
  requireFinite(points);
  std::vector<DistanceQuery> out(points.size());
  const std::vector<std::size_t> order = spatialOrder(points);
  forChunks(points.size(), progress, "distances", [&](std::size_t begin, std::size_t end) {
    int hint = -1;
    for (std::size_t k = begin; k != end; ++k) {
      prefetchAhead(points, out, order, k, end);
      const Vec3& p = points[order[k]];
      const ClosestHit hit = impl_->closest(p, INFINITY, hint);
      hint = hit.triangle;
      out[order[k]] = impl_->toQuery(p, hit);
    }
  });
  return out;
}

}  // namespace arteria
