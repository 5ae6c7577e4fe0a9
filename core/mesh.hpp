// Simplex meshes: triangle surfaces and tetrahedral volumes with point and cell data.
// Points are physical LPS millimetres. Plain data; algorithms live elsewhere.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products of Vec3 everywhere
#include <array>
#include <map>
#include <string>
#include <vector>

namespace arteria {

using Vec3 = Eigen::Vector3d;

// A named data array on points or cells: `components` values per entry, stored
// entry-major. `integer` arrays (tags, region labels) are written as Int32.
struct DataArray {
  int components = 1;
  std::vector<double> values;
  bool integer = false;

  std::size_t tupleCount() const { return components ? values.size() / components : 0; }
};

using DataArrays = std::map<std::string, DataArray>;

// N = 3: triangle surface; N = 4: tetrahedral volume. Cells index `points` (zero-based).
// Triangle orientation: counter-clockwise seen from the side the normal points to.
template <int N>
struct SimplexMesh {
  std::vector<Vec3> points;
  std::vector<std::array<int, N>> cells;
  DataArrays point_data;
  DataArrays cell_data;

  static constexpr int nodes_per_cell = N;
};

using TriangleMesh = SimplexMesh<3>;
using TetMesh = SimplexMesh<4>;

// Surfaces through time on one topology: what segmentation produces and the filter
// observes. points[f][n] is node n at frame f (LPS mm); time_s[f] in seconds.
struct SurfaceSeries {
  std::vector<std::array<int, 3>> triangles;
  std::vector<std::vector<Vec3>> points;
  std::vector<double> time_s;

  std::size_t frameCount() const { return points.size(); }
  TriangleMesh frame(std::size_t f) const;
};

// Empty string if the mesh is usable (indices in range, finite coordinates, no
// degenerate index repeats), else the first problem found.
template <int N>
std::string validateMesh(const SimplexMesh<N>& mesh);

}  // namespace arteria
