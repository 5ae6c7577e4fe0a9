#include "segmentation/surface_check.hpp"

#include <algorithm>
#include <map>
#include <numeric>
#include <set>

namespace arteria::segmentation {

namespace {

// Union-find over the triangles around one node.
int findRoot(std::vector<int>& parent, int a) {
  while (parent[a] != a) a = parent[a] = parent[parent[a]];
  return a;
}

}  // namespace

std::string checkManifoldSurface(const TriangleMesh& mesh) {
  if (auto problem = validateMesh(mesh); !problem.empty()) return problem;
  if (mesh.cells.empty()) return "has no triangles";
  // Directed edge -> triangle using it, and undirected edge -> triangles.
  std::map<std::pair<int, int>, int> directed;
  std::map<std::pair<int, int>, std::vector<int>> undirected;
  std::set<std::array<int, 3>> seen;
  for (std::size_t t = 0; t < mesh.cells.size(); ++t) {
    auto sorted = mesh.cells[t];
    std::sort(sorted.begin(), sorted.end());
    if (!seen.insert(sorted).second) return "triangle " + std::to_string(t) + " is repeated";
    for (int a = 0; a < 3; ++a) {
      const int p = mesh.cells[t][a], q = mesh.cells[t][(a + 1) % 3];
      if (!directed.emplace(std::pair(p, q), static_cast<int>(t)).second)
        return "edge " + std::to_string(p) + "-" + std::to_string(q) +
               " is traversed twice in the same direction (inconsistent orientation or more "
               "than two triangles)";
      auto& users = undirected[std::minmax(p, q)];
      users.push_back(static_cast<int>(t));
      if (users.size() > 2)
        return "edge " + std::to_string(p) + "-" + std::to_string(q) + " is shared by " +
               std::to_string(users.size()) + " triangles (non-manifold)";
    }
  }
  // Around each node, triangles sharing an edge through the node must be connected.
  std::vector<std::vector<int>> around(mesh.points.size());
  for (std::size_t t = 0; t < mesh.cells.size(); ++t)
    for (int v : mesh.cells[t]) around[v].push_back(static_cast<int>(t));
  for (std::size_t v = 0; v < around.size(); ++v) {
    const auto& tris = around[v];
    if (tris.size() < 2) continue;
    std::vector<int> parent(tris.size());
    std::iota(parent.begin(), parent.end(), 0);
    auto local = [&](int t) {
      return static_cast<int>(std::find(tris.begin(), tris.end(), t) - tris.begin());
    };
    for (std::size_t a = 0; a < tris.size(); ++a)
      for (int w : mesh.cells[tris[a]]) {
        if (w == static_cast<int>(v)) continue;
        for (int other : undirected[std::minmax(static_cast<int>(v), w)])
          parent[findRoot(parent, local(other))] = findRoot(parent, static_cast<int>(a));
      }
    const int root = findRoot(parent, 0);
    for (std::size_t a = 1; a < tris.size(); ++a)
      if (findRoot(parent, static_cast<int>(a)) != root)
        return "node " + std::to_string(v) + " joins separate surface sheets (non-manifold)";
  }
  return {};
}

}  // namespace arteria::segmentation
