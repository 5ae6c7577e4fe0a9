#include "meshing/vessel_surface.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/border.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <boost/iterator/function_output_iterator.hpp>
#include <cmath>
#include <fmt/format.h>
#include <map>
#include <numeric>
#include <queue>
#include <unordered_map>

#include "core/cgal_surface_mesh.hpp"
#include "core/error.hpp"

namespace arteria {
namespace {

using cgal::Kernel;
using cgal::SurfaceMesh;
using cgal::toCgal;
namespace PMP = CGAL::Polygon_mesh_processing;

std::string at(const Vec3& p) { return fmt::format("({:.3f}, {:.3f}, {:.3f}) mm", p.x(), p.y(), p.z()); }

Vec3 centroid(const std::vector<Vec3>& points, const std::vector<int>& ids) {
  Vec3 c = Vec3::Zero();
  for (int i : ids) c += points[i];
  return c / static_cast<double>(std::max<std::size_t>(ids.size(), 1));
}

Vec3 triangleCentroid(const TriangleMesh& m, int t) {
  const auto& c = m.cells[t];
  return (m.points[c[0]] + m.points[c[1]] + m.points[c[2]]) / 3.0;
}

std::uint64_t edgeKey(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
}

// Triangles around each undirected edge, in triangle order (deterministic).
std::unordered_map<std::uint64_t, std::vector<int>> edgeTriangles(const TriangleMesh& m) {
  std::unordered_map<std::uint64_t, std::vector<int>> edges;
  edges.reserve(m.cells.size() * 2);
  for (std::size_t t = 0; t < m.cells.size(); ++t)
    for (int k = 0; k < 3; ++k)
      edges[edgeKey(m.cells[t][k], m.cells[t][(k + 1) % 3])].push_back(static_cast<int>(t));
  return edges;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(int a, int b) {
    a = find(a), b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

bool hasDirectedEdge(const std::array<int, 3>& c, int a, int b) {
  for (int k = 0; k < 3; ++k)
    if (c[k] == a && c[(k + 1) % 3] == b) return true;
  return false;
}

double meanEdgeLength(const TriangleMesh& m) {
  double sum = 0;
  for (const auto& c : m.cells)
    for (int k = 0; k < 3; ++k) sum += (m.points[c[k]] - m.points[c[(k + 1) % 3]]).norm();
  return m.cells.empty() ? 0.0 : sum / (3.0 * static_cast<double>(m.cells.size()));
}

// Dijkstra over mesh edges from `sources` (mm).
std::vector<double> geodesicDistance(const TriangleMesh& m, const std::vector<int>& sources) {
  std::vector<std::vector<int>> neighbours(m.points.size());
  for (const auto& c : m.cells)
    for (int k = 0; k < 3; ++k) neighbours[c[k]].push_back(c[(k + 1) % 3]),
                                neighbours[c[(k + 1) % 3]].push_back(c[k]);
  std::vector<double> dist(m.points.size(), std::numeric_limits<double>::infinity());
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  for (int s : sources) dist[s] = 0, queue.push({0.0, s});
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > dist[v]) continue;
    for (int w : neighbours[v]) {
      const double nd = d + (m.points[v] - m.points[w]).norm();
      if (nd < dist[w]) dist[w] = nd, queue.push({nd, w});
    }
  }
  return dist;
}

Vec3 principalAxis(const std::vector<Vec3>& points) {
  Vec3 mean = Vec3::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Vec3 axis = eig.eigenvectors().col(2);
  int largest = 0;
  axis.cwiseAbs().maxCoeff(&largest);
  return axis[largest] < 0 ? Vec3(-axis) : axis;
}

// Centroids of iso-lines of φ = g_in / (g_in + g_out), g the geodesic distances to the two
// ends: on a bent tube its iso-lines are cross-sections, where those of g_in alone would
// be skewed by the shorter path along the inner side of the bend.
Centreline buildCentreline(const TriangleMesh& m, const std::vector<int>& start,
                           const std::vector<int>& end, const std::vector<int>& start_loop,
                           const std::vector<int>& end_loop) {
  const std::vector<double> gs = geodesicDistance(m, start), ge = geodesicDistance(m, end);
  std::vector<double> g(m.points.size());
  double shortest = std::numeric_limits<double>::infinity();
  for (int v : end) shortest = std::min(shortest, gs[v]);
  for (std::size_t v = 0; v < g.size(); ++v)
    g[v] = gs[v] + ge[v] > 0 ? gs[v] / (gs[v] + ge[v]) : 0.0;
  const double edge = meanEdgeLength(m);
  const int levels = std::clamp(static_cast<int>(std::lround(shortest / std::max(edge, 1e-9))), 4, 4000);
  const double step = 1.0 / levels;
  std::vector<Vec3> weighted(levels, Vec3::Zero());
  std::vector<double> length(levels, 0.0);
  std::vector<std::vector<std::pair<Vec3, double>>> segments(levels);
  for (const auto& c : m.cells) {
    const double lo = std::min({g[c[0]], g[c[1]], g[c[2]]});
    const double hi = std::max({g[c[0]], g[c[1]], g[c[2]]});
    if (!std::isfinite(hi)) continue;
    for (int k = std::max(0, static_cast<int>(std::ceil(lo / step - 0.5)));
         k < levels && (k + 0.5) * step < hi; ++k) {
      const double level = (k + 0.5) * step;
      Vec3 ends[3];
      int n = 0;
      for (int e = 0; e < 3; ++e) {
        const int a = c[e], b = c[(e + 1) % 3];
        if ((g[a] < level) != (g[b] < level) && n < 2)
          ends[n++] = m.points[a] + (m.points[b] - m.points[a]) * ((level - g[a]) / (g[b] - g[a]));
      }
      if (n != 2) continue;
      const double len = (ends[1] - ends[0]).norm();
      const Vec3 mid = 0.5 * (ends[0] + ends[1]);
      weighted[k] += mid * len;
      length[k] += len;
      segments[k].push_back({mid, len});
    }
  }
  Centreline line;
  auto addLoop = [&](const std::vector<int>& loop) {
    if (loop.empty()) return;
    const Vec3 c = centroid(m.points, loop);
    double r = 0;
    for (int v : loop) r += (m.points[v] - c).norm();
    line.points.push_back(c);
    line.radius_mm.push_back(r / static_cast<double>(loop.size()));
  };
  // A closed end contributes the centroid of its extreme vertices.
  addLoop(start_loop.empty() ? start : start_loop);
  for (int k = 0; k < levels; ++k) {
    if (length[k] <= 0) continue;
    const Vec3 c = weighted[k] / length[k];
    double r = 0;
    for (const auto& [mid, len] : segments[k]) r += (mid - c).norm() * len;
    line.points.push_back(c);
    line.radius_mm.push_back(r / length[k]);
  }
  addLoop(end_loop.empty() ? end : end_loop);
  // Light smoothing: centroids of a segmented surface wiggle by a fraction of an edge,
  // which would lengthen the arc and tilt tangents.
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<Vec3> smooth = line.points;
    for (std::size_t i = 1; i + 1 < line.points.size(); ++i)
      smooth[i] = 0.25 * line.points[i - 1] + 0.5 * line.points[i] + 0.25 * line.points[i + 1];
    line.points = smooth;
  }
  line.arc_length_mm.assign(line.points.size(), 0.0);
  for (std::size_t i = 1; i < line.points.size(); ++i)
    line.arc_length_mm[i] = line.arc_length_mm[i - 1] + (line.points[i] - line.points[i - 1]).norm();
  return line;
}

struct ClipResult {
  TriangleMesh mesh;
  std::vector<int> old_to_new;  // per old vertex, -1 if removed
};

// Cuts `m` by the plane through `centre` with normal `toward_removed` near the centre
// (within `reach` mm, so a plane crossing another part of a curved vessel far away does
// not cut it there), and removes the part connected to `remove_seeds`.
ClipResult clipByPlane(const TriangleMesh& m, const Vec3& centre, const Vec3& toward_removed,
                       double reach, const std::vector<int>& remove_seeds,
                       const std::vector<int>& keep_seeds, double s_mm, const std::string& what,
                       const std::string& subject) {
  const double snap = 1e-6 * std::max(meanEdgeLength(m), 1e-9);
  TriangleMesh out;
  out.points = m.points;
  std::vector<double> d(m.points.size());
  std::vector<char> near(m.points.size());
  for (std::size_t v = 0; v < m.points.size(); ++v) {
    d[v] = (m.points[v] - centre).dot(toward_removed);
    near[v] = (m.points[v] - centre).norm() < reach;
    if (near[v] && std::abs(d[v]) < snap) {
      out.points[v] -= d[v] * toward_removed;
      d[v] = 0;
    }
  }
  std::map<std::uint64_t, int> cut;  // split edge -> new vertex
  auto crossing = [&](int a, int b) { return d[a] * d[b] < 0; };
  auto splits = [&](int a, int b) { return crossing(a, b) && (near[a] || near[b]); };
  auto cutVertex = [&](int a, int b) {
    const auto key = edgeKey(a, b);
    auto it = cut.find(key);
    if (it != cut.end()) return it->second;
    const int lo = std::min(a, b), hi = std::max(a, b);
    const Vec3 p = m.points[lo] + (m.points[hi] - m.points[lo]) * (d[lo] / (d[lo] - d[hi]));
    out.points.push_back(p);
    d.push_back(0.0);
    near.push_back(1);
    const int id = static_cast<int>(out.points.size()) - 1;
    cut.emplace(key, id);
    return id;
  };
  for (const auto& c : m.cells) {
    int nsplit = 0, ncross = 0;
    for (int e = 0; e < 3; ++e) {
      nsplit += splits(c[e], c[(e + 1) % 3]);
      ncross += crossing(c[e], c[(e + 1) % 3]);
    }
    if (nsplit == 0) {
      out.cells.push_back(c);
      continue;
    }
    if (nsplit != ncross)
      throw InvalidInput(subject, fmt::format("the {} plane at arc length {:.2f} mm meets the "
                                              "surface ambiguously near {}",
                                              what, s_mm, at(m.points[c[0]])));
    if (nsplit == 2) {
      // The lone vertex i is the one whose two edges are cut.
      for (int i = 0; i < 3; ++i) {
        const int a = c[i], b = c[(i + 1) % 3], e = c[(i + 2) % 3];
        if (!splits(a, b) || !splits(e, a)) continue;
        const int mab = cutVertex(a, b), mea = cutVertex(e, a);
        out.cells.push_back({a, mab, mea});
        out.cells.push_back({mab, b, e});
        out.cells.push_back({mab, e, mea});
        break;
      }
    } else {
      for (int i = 0; i < 3; ++i) {
        const int a = c[i], b = c[(i + 1) % 3], e = c[(i + 2) % 3];
        if (!splits(b, e)) continue;
        const int mbe = cutVertex(b, e);
        out.cells.push_back({a, b, mbe});
        out.cells.push_back({a, mbe, e});
        break;
      }
    }
  }
  // Flood fill from the removed end, never across an edge lying on the cutting plane.
  const auto edges = edgeTriangles(out);
  std::vector<std::vector<int>> vertexTriangles(out.points.size());
  for (std::size_t t = 0; t < out.cells.size(); ++t)
    for (int v : out.cells[t]) vertexTriangles[v].push_back(static_cast<int>(t));
  std::vector<char> removed(out.cells.size(), 0);
  std::vector<int> stack;
  for (int v : remove_seeds)
    for (int t : vertexTriangles[v])
      if (!removed[t]) removed[t] = 1, stack.push_back(t);
  while (!stack.empty()) {
    const int t = stack.back();
    stack.pop_back();
    const auto& c = out.cells[t];
    for (int e = 0; e < 3; ++e) {
      const int a = c[e], b = c[(e + 1) % 3];
      if (d[a] == 0 && d[b] == 0 && near[a] && near[b]) continue;
      for (int u : edges.at(edgeKey(a, b)))
        if (!removed[u]) removed[u] = 1, stack.push_back(u);
    }
  }
  for (int v : keep_seeds)
    for (int t : vertexTriangles[v])
      if (removed[t])
        throw InvalidInput(subject, fmt::format("the {} plane at arc length {:.2f} mm (through {}) "
                                                "does not cut the vessel in two",
                                                what, s_mm, at(centre)));
  ClipResult result;
  std::vector<int> remap(out.points.size(), -1);
  for (std::size_t t = 0; t < out.cells.size(); ++t) {
    if (removed[t]) continue;
    auto c = out.cells[t];
    for (int& v : c) {
      if (remap[v] < 0) {
        remap[v] = static_cast<int>(result.mesh.points.size());
        result.mesh.points.push_back(out.points[v]);
      }
      v = remap[v];
    }
    result.mesh.cells.push_back(c);
  }
  result.old_to_new.assign(remap.begin(), remap.begin() + static_cast<long>(m.points.size()));
  if (result.mesh.cells.empty())
    throw InvalidInput(subject, fmt::format("the {} plane at arc length {:.2f} mm removes the whole "
                                            "surface", what, s_mm));
  return result;
}

std::vector<int> mapIds(const std::vector<int>& ids, const std::vector<int>& old_to_new) {
  std::vector<int> out;
  for (int v : ids)
    if (old_to_new[v] >= 0) out.push_back(old_to_new[v]);
  return out;
}

// Signed volume enclosed by the surface closed with fans over its boundary loops.
double closedVolume(const TriangleMesh& m) {
  double v = 0;
  auto add = [&](const Vec3& a, const Vec3& b, const Vec3& c) { v += a.dot(b.cross(c)) / 6.0; };
  for (const auto& c : m.cells) add(m.points[c[0]], m.points[c[1]], m.points[c[2]]);
  for (const auto& loop : boundaryLoops(m)) {
    const Vec3 centre = centroid(m.points, loop);
    for (std::size_t i = 0; i < loop.size(); ++i)
      add(centre, m.points[loop[(i + 1) % loop.size()]], m.points[loop[i]]);
  }
  return v;
}

Plane fitPlane(const std::vector<Vec3>& points, const std::vector<int>& loop, double* deviation) {
  const Vec3 c = centroid(points, loop);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int v : loop) cov += (points[v] - c) * (points[v] - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Plane plane{c, eig.eigenvectors().col(0)};
  *deviation = 0;
  for (int v : loop) *deviation = std::max(*deviation, std::abs(plane.signedDistance(points[v])));
  return plane;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Centreline

namespace {
std::pair<std::size_t, double> locate(const std::vector<double>& s, double x) {
  if (s.size() < 2) return {0, 0.0};
  x = std::clamp(x, s.front(), s.back());
  std::size_t i = static_cast<std::size_t>(std::upper_bound(s.begin(), s.end(), x) - s.begin());
  i = std::clamp<std::size_t>(i, 1, s.size() - 1) - 1;
  const double span = s[i + 1] - s[i];
  return {i, span > 0 ? (x - s[i]) / span : 0.0};
}
}  // namespace

Vec3 Centreline::pointAt(double s_mm) const {
  if (points.size() < 2) return points.empty() ? Vec3::Zero() : points[0];
  const auto [i, f] = locate(arc_length_mm, s_mm);
  return points[i] + f * (points[i + 1] - points[i]);
}

double Centreline::radiusAt(double s_mm) const {
  if (radius_mm.size() < 2) return radius_mm.empty() ? 0.0 : radius_mm[0];
  const auto [i, f] = locate(arc_length_mm, s_mm);
  return radius_mm[i] + f * (radius_mm[i + 1] - radius_mm[i]);
}

Vec3 Centreline::tangentAt(double s_mm) const {
  const double w = std::max(radiusAt(s_mm), 1e-3 * length());
  const double a = std::clamp(s_mm - w, 0.0, length()), b = std::clamp(s_mm + w, 0.0, length());
  return (pointAt(b) - pointAt(a)).normalized();
}

double Centreline::arcLengthOf(const Vec3& x) const {
  double best = std::numeric_limits<double>::infinity(), s = 0;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const Vec3 e = points[i + 1] - points[i];
    const double len2 = e.squaredNorm();
    const double f = len2 > 0 ? std::clamp((x - points[i]).dot(e) / len2, 0.0, 1.0) : 0.0;
    const double dist = (points[i] + f * e - x).squaredNorm();
    if (dist < best) best = dist, s = arc_length_mm[i] + f * (arc_length_mm[i + 1] - arc_length_mm[i]);
  }
  return s;
}

// ---------------------------------------------------------------------------------------

void SurfacePreparationOptions::validate() const {
  if (!(edge_length_mm > 0) || !std::isfinite(edge_length_mm))
    throw InvalidOption("edge_length_mm", "must be a positive length in mm");
  if (remesh_iterations < 0) throw InvalidOption("remesh_iterations", "must be >= 0");
  if (!std::isnan(clip_inlet_mm) && !(clip_inlet_mm >= 0))
    throw InvalidOption("clip_inlet_mm", "must be an arc length >= 0 mm");
  if (!std::isnan(clip_outlet_mm) && !(clip_outlet_mm > 0))
    throw InvalidOption("clip_outlet_mm", "must be an arc length > 0 mm");
  if (!std::isnan(clip_inlet_mm) && !std::isnan(clip_outlet_mm) && clip_outlet_mm <= clip_inlet_mm)
    throw InvalidOption("clip_outlet_mm", "must be larger than clip_inlet_mm");
  if (!(end_planarity_tolerance > 0)) throw InvalidOption("end_planarity_tolerance", "must be > 0");
}

std::vector<Vec3> vertexNormals(const TriangleMesh& mesh) {
  std::vector<Vec3> n(mesh.points.size(), Vec3::Zero());
  for (const auto& c : mesh.cells) {
    const Vec3 a = (mesh.points[c[1]] - mesh.points[c[0]]).cross(mesh.points[c[2]] - mesh.points[c[0]]);
    for (int v : c) n[v] += a;
  }
  for (auto& v : n)
    if (v.norm() > 0) v.normalize();
  return n;
}

std::vector<std::vector<int>> boundaryLoops(const TriangleMesh& mesh) {
  std::unordered_map<std::uint64_t, int> directed;
  auto key = [](int a, int b) {
    return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
  };
  for (const auto& c : mesh.cells)
    for (int k = 0; k < 3; ++k) directed[key(c[k], c[(k + 1) % 3])] = 1;
  std::map<int, int> next;  // boundary half-edge a -> b, ordered for determinism
  for (const auto& c : mesh.cells)
    for (int k = 0; k < 3; ++k) {
      const int a = c[k], b = c[(k + 1) % 3];
      if (!directed.count(key(b, a))) next[a] = b;
    }
  std::vector<std::vector<int>> loops;
  std::vector<double> lengths;
  std::map<int, char> used;
  for (const auto& [start, unused] : next) {
    (void)unused;
    if (used[start]) continue;
    std::vector<int> loop;
    double len = 0;
    int v = start;
    while (!used[v]) {
      used[v] = 1;
      loop.push_back(v);
      auto it = next.find(v);
      if (it == next.end()) break;
      len += (mesh.points[it->second] - mesh.points[v]).norm();
      v = it->second;
    }
    loops.push_back(std::move(loop));
    lengths.push_back(len);
  }
  std::vector<std::size_t> order(loops.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return lengths[a] > lengths[b]; });
  std::vector<std::vector<int>> sorted;
  for (auto i : order) sorted.push_back(std::move(loops[i]));
  return sorted;
}

ExtrusionLimit extrusionLimit(const TriangleMesh& mesh) {
  const auto normals = vertexNormals(mesh);
  std::vector<double> kappa(mesh.points.size(), 0.0);
  for (const auto& c : mesh.cells)
    for (int k = 0; k < 3; ++k)
      for (int j = 1; j < 3; ++j) {
        const int v = c[k], w = c[(k + j) % 3];
        const Vec3 e = mesh.points[w] - mesh.points[v];
        // Normal curvature along the edge: positive when the neighbour bends toward the
        // side the normals point to, where extruded normals converge.
        kappa[v] = std::max(kappa[v], 2.0 * normals[v].dot(e) / e.squaredNorm());
      }
  ExtrusionLimit limit;
  for (std::size_t v = 0; v < kappa.size(); ++v)
    if (kappa[v] > 0 && 1.0 / kappa[v] < limit.radius_mm)
      limit = {1.0 / kappa[v], static_cast<int>(v)};
  return limit;
}

TriangleMesh cleanSurface(const TriangleMesh& input, const std::string& subject,
                          std::vector<int>* input_triangle) {
  if (const std::string problem = validateMesh(input); !problem.empty())
    throw InvalidInput(subject, problem);
  if (input.cells.empty()) throw InvalidInput(subject, "the surface has no triangles");
  // Merge coincident points (STL repeats them per triangle).
  std::vector<int> order(input.points.size());
  std::iota(order.begin(), order.end(), 0);
  auto lexLess = [&](int a, int b) {
    const auto &p = input.points[a], &q = input.points[b];
    return std::tie(p.x(), p.y(), p.z(), a) < std::tie(q.x(), q.y(), q.z(), b);
  };
  std::sort(order.begin(), order.end(), lexLess);
  std::vector<int> merged(input.points.size());
  for (std::size_t i = 0; i < order.size(); ++i)
    merged[order[i]] = (i > 0 && input.points[order[i]] == input.points[order[i - 1]])
                           ? merged[order[i - 1]]
                           : order[i];
  double scale = 0;
  for (const auto& p : input.points) scale = std::max(scale, p.cwiseAbs().maxCoeff());
  const double min_area2 = std::pow(1e-12 * std::max(scale, 1.0), 4);
  TriangleMesh m;
  std::vector<int> source;
  std::vector<int> remap(input.points.size(), -1);
  std::map<std::array<int, 3>, int> seen;
  for (std::size_t t = 0; t < input.cells.size(); ++t) {
    auto c = input.cells[t];
    for (int& v : c) v = merged[v];
    if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2]) continue;
    const Vec3 n = (input.points[c[1]] - input.points[c[0]]).cross(input.points[c[2]] - input.points[c[0]]);
    if (n.squaredNorm() <= min_area2) continue;
    auto sorted = c;
    std::sort(sorted.begin(), sorted.end());
    if (!seen.emplace(sorted, static_cast<int>(t)).second) continue;
    for (int& v : c) {
      if (remap[v] < 0) {
        remap[v] = static_cast<int>(m.points.size());
        m.points.push_back(input.points[v]);
      }
      v = remap[v];
    }
    m.cells.push_back(c);
    source.push_back(static_cast<int>(t));
  }
  if (m.cells.empty()) throw InvalidInput(subject, "all triangles are degenerate");

  const auto edges = edgeTriangles(m);
  for (const auto& [key, tris] : edges)
    if (tris.size() > 2) {
      const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
      throw InvalidInput(subject, fmt::format("non-manifold edge shared by {} triangles at {} "
                                              "(input triangles {}, {}, {})",
                                              tris.size(), at(0.5 * (m.points[a] + m.points[b])),
                                              source[tris[0]], source[tris[1]], source[tris[2]]));
    }
  // Non-manifold vertices: the triangles around a vertex must form one fan.
  UnionFind corners(3 * m.cells.size());
  auto corner = [&](int t, int v) {
    for (int k = 0; k < 3; ++k)
      if (m.cells[t][k] == v) return 3 * t + k;
    return -1;
  };
  for (const auto& [key, tris] : edges)
    if (tris.size() == 2) {
      const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
      corners.unite(corner(tris[0], a), corner(tris[1], a));
      corners.unite(corner(tris[0], b), corner(tris[1], b));
    }
  std::vector<int> fan(m.points.size(), -1);
  for (std::size_t t = 0; t < m.cells.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const int v = m.cells[t][k], root = corners.find(static_cast<int>(3 * t + k));
      if (fan[v] < 0) fan[v] = root;
      else if (fan[v] != root)
        throw InvalidInput(subject, fmt::format("non-manifold vertex at {} (two surface sheets "
                                                "touch at one point)", at(m.points[v])));
    }
  // Consistent orientation by breadth-first propagation.
  std::vector<int> state(m.cells.size(), 0);  // 0 unvisited, 1 kept, -1 flipped
  int components = 0;
  for (std::size_t seed = 0; seed < m.cells.size(); ++seed) {
    if (state[seed]) continue;
    if (++components > 1)
      throw InvalidInput(subject, fmt::format("the surface has more than one connected piece; "
                                              "a separate piece starts at input triangle {} near {}",
                                              source[seed], at(triangleCentroid(m, static_cast<int>(seed)))));
    std::queue<int> queue;
    state[seed] = 1;
    queue.push(static_cast<int>(seed));
    while (!queue.empty()) {
      const int t = queue.front();
      queue.pop();
      for (int k = 0; k < 3; ++k) {
        int a = m.cells[t][k], b = m.cells[t][(k + 1) % 3];
        if (state[t] < 0) std::swap(a, b);  // t's edge as it will be after flipping
        for (int u : edges.at(edgeKey(a, b))) {
          if (u == t) continue;
          // Consistent when u traverses the edge b -> a.
          const int want = hasDirectedEdge(m.cells[u], b, a) ? 1 : -1;
          if (!state[u]) state[u] = want, queue.push(u);
          else if (state[u] != want)
            throw InvalidInput(subject, fmt::format("the surface is not orientable (Moebius-like) "
                                                    "near {}", at(0.5 * (m.points[a] + m.points[b]))));
        }
      }
    }
  }
  for (std::size_t t = 0; t < m.cells.size(); ++t)
    if (state[t] < 0) std::swap(m.cells[t][1], m.cells[t][2]);
  checkSelfIntersections(m, subject, &source);
  if (input_triangle) *input_triangle = std::move(source);
  return m;
}

void checkSelfIntersections(const TriangleMesh& mesh, const std::string& subject,
                            const std::vector<int>* input_triangle) {
  const SurfaceMesh sm = toCgal(mesh);
  if (!PMP::does_self_intersect(sm)) return;
  std::vector<std::pair<SurfaceMesh::Face_index, SurfaceMesh::Face_index>> pairs;
  PMP::self_intersections(sm, std::back_inserter(pairs));
  std::pair<int, int> first{std::numeric_limits<int>::max(), 0};
  for (const auto& [f, g] : pairs) {
    std::pair<int, int> p{static_cast<int>(f.idx()), static_cast<int>(g.idx())};
    if (p.first > p.second) std::swap(p.first, p.second);
    first = std::min(first, p);
  }
  const auto name = [&](int t) { return input_triangle ? (*input_triangle)[t] : t; };
  throw InvalidInput(subject, fmt::format("the surface intersects itself: triangles {} and {} "
                                          "cross near {} ({} intersecting pairs)",
                                          name(first.first), name(first.second),
                                          at(triangleCentroid(mesh, first.first)), pairs.size()));
}

PreparedSurface prepareVesselSurface(const TriangleMesh& input,
                                     const SurfacePreparationOptions& options,
                                     const std::string& subject) {
  options.validate();
  std::vector<int> source;
  TriangleMesh m = cleanSurface(input, subject, &source);
  const auto loops = boundaryLoops(m);
  const Vec3 axis = principalAxis(m.points);
  const double edge = meanEdgeLength(m);
  auto along = [&](const std::vector<int>& ids) { return centroid(m.points, ids).dot(axis); };

  std::vector<int> start_loop, end_loop, start, end;
  if (loops.size() >= 2) {
    start_loop = loops[0], end_loop = loops[1];
    if (along(end_loop) < along(start_loop)) std::swap(start_loop, end_loop);
    start = start_loop, end = end_loop;
  } else {
    if (loops.size() == 1) {
      start_loop = loops[0];
      start = start_loop;
    } else {
      // A closed inlet end: the vertices within half an edge of its extreme point, so a
      // flat cap starts the centreline as a whole.
      double lowest = std::numeric_limits<double>::infinity();
      for (const auto& p : m.points) lowest = std::min(lowest, p.dot(axis));
      for (std::size_t v = 0; v < m.points.size(); ++v)
        if (m.points[v].dot(axis) <= lowest + 0.5 * edge) start.push_back(static_cast<int>(v));
    }
    const auto g = geodesicDistance(m, start);
    const double farthest = *std::max_element(g.begin(), g.end());
    for (std::size_t v = 0; v < m.points.size(); ++v)
      if (g[v] >= farthest - 0.5 * edge) end.push_back(static_cast<int>(v));
  }
  PreparedSurface out;
  out.centreline = buildCentreline(m, start, end, start_loop, end_loop);
  const Centreline& line = out.centreline;
  if (line.points.size() < 3) throw InvalidInput(subject, "the surface is too small to find a centreline");

  const bool clip_in = !std::isnan(options.clip_inlet_mm), clip_out = !std::isnan(options.clip_outlet_mm);
  if (!clip_in && start_loop.empty())
    throw InvalidInput(subject, fmt::format("the vessel is closed at its inlet end near {}: give an "
                                            "inlet clip position", at(m.points[start[0]])));
  if (!clip_out && end_loop.empty())
    throw InvalidInput(subject, fmt::format("the vessel is closed at its outlet end near {}: give an "
                                            "outlet clip position", at(m.points[end[0]])));
  for (const bool inlet : {true, false}) {
    const double s = inlet ? options.clip_inlet_mm : options.clip_outlet_mm;
    if (!std::isnan(s) && s >= line.length())
      throw InvalidOption(inlet ? "clip_inlet_mm" : "clip_outlet_mm",
                          fmt::format("arc length {:.2f} mm is beyond the end of the centreline of "
                                      "{} ({:.2f} mm long)", s, subject, line.length()));
  }
  auto clip = [&](double s, bool inlet) {
    const Vec3 centre = line.pointAt(s);
    const Vec3 tangent = line.tangentAt(s);
    const double reach = 2.5 * line.radiusAt(s) + 3.0 * options.edge_length_mm;
    auto r = clipByPlane(m, centre, inlet ? Vec3(-tangent) : tangent, reach, inlet ? start : end,
                         inlet ? end : start, s, inlet ? "inlet" : "outlet", subject);
    m = std::move(r.mesh);
    start = mapIds(start, r.old_to_new), end = mapIds(end, r.old_to_new);
    start_loop = mapIds(start_loop, r.old_to_new), end_loop = mapIds(end_loop, r.old_to_new);
    return Plane{centre, inlet ? Vec3(-tangent) : tangent};
  };
  if (clip_in) out.inlet = clip(options.clip_inlet_mm, true);
  if (clip_out) out.outlet = clip(options.clip_outlet_mm, false);

  // Orient outward: the surface closed by fans over its ends must enclose a positive volume.
  if (closedVolume(m) < 0)
    for (auto& c : m.cells) std::swap(c[1], c[2]);

  // Identify the two ends among the boundary loops; anything else is a hole.
  auto identify = [&](const std::vector<std::vector<int>>& all, std::vector<int>* in_loop,
                      std::vector<int>* out_loop) {
    const double tol = 1e-6 * std::max(options.edge_length_mm, meanEdgeLength(m));
    auto onPlane = [&](const std::vector<int>& loop, const Plane& p) {
      for (int v : loop)
        if (std::abs(p.signedDistance(m.points[v])) > tol) return false;
      return true;
    };
    auto contains = [](const std::vector<int>& loop, const std::vector<int>& ids) {
      return !ids.empty() && std::find(loop.begin(), loop.end(), ids[0]) != loop.end();
    };
    in_loop->clear(), out_loop->clear();
    for (const auto& loop : all) {
      if (in_loop->empty() && (clip_in ? onPlane(loop, out.inlet) : contains(loop, start_loop))) {
        *in_loop = loop;
        continue;
      }
      if (out_loop->empty() && (clip_out ? onPlane(loop, out.outlet) : contains(loop, end_loop))) {
        *out_loop = loop;
        continue;
      }
      double perimeter = 0;
      for (std::size_t i = 0; i < loop.size(); ++i)
        perimeter += (m.points[loop[i]] - m.points[loop[(i + 1) % loop.size()]]).norm();
      throw InvalidInput(subject, fmt::format("hole in the surface: a boundary loop of {} edges "
                                              "({:.2f} mm around) near {}",
                                              loop.size(), perimeter, at(centroid(m.points, loop))));
    }
    if (in_loop->empty() || out_loop->empty())
      throw InvalidInput(subject, fmt::format("could not find the {} end of the vessel after "
                                              "clipping", in_loop->empty() ? "inlet" : "outlet"));
  };
  std::vector<int> in_loop, out_loop;
  identify(boundaryLoops(m), &in_loop, &out_loop);

  // Kept open ends must be planar: the caps are plane surfaces.
  auto endPlane = [&](const std::vector<int>& loop, const char* which, double s_inside) {
    double deviation = 0;
    Plane p = fitPlane(m.points, loop, &deviation);
    if (deviation > options.end_planarity_tolerance * options.edge_length_mm)
      throw InvalidInput(subject, fmt::format("the open {} end near {} is not planar (it deviates "
                                              "{:.3f} mm from its best-fit plane): clip it",
                                              which, at(p.point), deviation));
    if (p.normal.dot(p.point - line.pointAt(s_inside)) < 0) p.normal = -p.normal;
    return p;
  };
  const double inside = std::min(0.5 * line.length(), 2.0 * line.radiusAt(0.5 * line.length()));
  if (!clip_in) out.inlet = endPlane(in_loop, "inlet", inside);
  if (!clip_out) out.outlet = endPlane(out_loop, "outlet", line.length() - inside);
  out.inlet_arc_length_mm = line.arcLengthOf(out.inlet.point);
  out.outlet_arc_length_mm = line.arcLengthOf(out.outlet.point);
  for (int v : in_loop) m.points[v] -= out.inlet.signedDistance(m.points[v]) * out.inlet.normal;
  for (int v : out_loop) m.points[v] -= out.outlet.signedDistance(m.points[v]) * out.outlet.normal;

  if (options.remesh_iterations > 0) {
    // Border edges are constrained, so the ends keep their shape and plane.
    m = cgal::remeshKeepingBorder(m, options.edge_length_mm, options.remesh_iterations);
    // Remeshing keeps border vertices on the border polylines; put them back exactly on
    // the planes so the caps are flat.
    for (const auto& loop : boundaryLoops(m)) {
      const Vec3 c = centroid(m.points, loop);
      const Plane& p = std::abs(out.inlet.signedDistance(c)) < std::abs(out.outlet.signedDistance(c))
                           ? out.inlet : out.outlet;
      for (int v : loop) m.points[v] -= p.signedDistance(m.points[v]) * p.normal;
    }
    checkSelfIntersections(m, subject + " (after remeshing; try a smaller edge length)");
  }
  const auto final_loops = boundaryLoops(m);
  if (final_loops.size() != 2)
    throw InvalidInput(subject, fmt::format("after remeshing the surface has {} boundary loops, "
                                            "expected 2", final_loops.size()));
  for (const auto& loop : final_loops) {
    const Vec3 c = centroid(m.points, loop);
    (std::abs(out.inlet.signedDistance(c)) < std::abs(out.outlet.signedDistance(c)) ? out.inlet_loop
                                                                                      : out.outlet_loop) = loop;
  }
  if (out.inlet_loop.empty() || out.outlet_loop.empty())
    throw InvalidInput(subject, "the inlet and outlet ends could not be told apart");
  out.surface = std::move(m);
  return out;
}

}  // namespace arteria
