#include "core/mesh.hpp"

#include <cmath>

namespace arteria {

TriangleMesh SurfaceSeries::frame(std::size_t f) const {
  TriangleMesh m;
  m.points = points.at(f);
  m.cells = triangles;
  return m;
}

template <int N>
std::string validateMesh(const SimplexMesh<N>& mesh) {
  for (std::size_t p = 0; p < mesh.points.size(); ++p)
    if (!mesh.points[p].allFinite())
      return "point " + std::to_string(p) + " has a non-finite coordinate";
  const int n = static_cast<int>(mesh.points.size());
  for (std::size_t c = 0; c < mesh.cells.size(); ++c) {
    const auto& cell = mesh.cells[c];
    for (int a = 0; a < N; ++a) {
      if (cell[a] < 0 || cell[a] >= n)
        return "cell " + std::to_string(c) + " refers to point " + std::to_string(cell[a]) +
               " of " + std::to_string(n);
      for (int b = a + 1; b < N; ++b)
        if (cell[a] == cell[b])
          return "cell " + std::to_string(c) + " repeats point " + std::to_string(cell[a]);
    }
  }
  for (const auto* data : {&mesh.point_data, &mesh.cell_data}) {
    const std::size_t expected = data == &mesh.point_data ? mesh.points.size() : mesh.cells.size();
    for (const auto& [name, array] : *data)
      if (array.components <= 0 || array.values.size() != expected * array.components)
        return "data array '" + name + "' has " + std::to_string(array.values.size()) +
               " values, expected " + std::to_string(expected) + " x " +
               std::to_string(array.components);
  }
  return {};
}

template std::string validateMesh<3>(const SimplexMesh<3>&);
template std::string validateMesh<4>(const SimplexMesh<4>&);

}  // namespace arteria
