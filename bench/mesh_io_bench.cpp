// Mesh IO timing for bench/mesh_io.sh.
//   mesh_io_bench write-surface OUT N   writes a torus of 2 N^2 triangles with a point array
//                                       (not in .stl) and a cell array (only in .vtu: meshio 5
//                                       misreads PLY face properties)
//   mesh_io_bench write-volume OUT N    writes N^3 cubes split into 6 tetrahedra each
//   mesh_io_bench read-surface FILE R   reads FILE R times
//   mesh_io_bench read-volume FILE R
// Prints "seconds_wall seconds_cpu" (best of R for reads) and the cell count.
#include <chrono>
#include <cmath>
#include <ctime>
#include <iostream>
#include <string>

#include "core/mesh_io.hpp"

using namespace arteria;

namespace {

struct Timer {
  std::chrono::steady_clock::time_point wall = std::chrono::steady_clock::now();
  std::clock_t cpu = std::clock();
  std::pair<double, double> elapsed() const {
    return {std::chrono::duration<double>(std::chrono::steady_clock::now() - wall).count(),
            double(std::clock() - cpu) / CLOCKS_PER_SEC};
  }
};

TriangleMesh torus(int n, bool point_data, bool cell_data) {
  TriangleMesh m;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = 2 * M_PI * i / n, v = 2 * M_PI * j / n;
      m.points.emplace_back((30 + 9 * std::cos(v)) * std::cos(u), (30 + 9 * std::cos(v)) * std::sin(u), 9 * std::sin(v));
    }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const int a = i * n + j, b = ((i + 1) % n) * n + j, c = ((i + 1) % n) * n + (j + 1) % n, d = i * n + (j + 1) % n;
      m.cells.push_back({a, b, c});
      m.cells.push_back({a, c, d});
    }
  DataArray pressure, region{1, {}, true};
  for (std::size_t p = 0; p < m.points.size(); ++p) pressure.values.push_back(std::sin(0.001 * p));
  for (std::size_t c = 0; c < m.cells.size(); ++c) region.values.push_back(c % 10);
  if (point_data) m.point_data["pressure"] = pressure;
  if (cell_data) m.cell_data["region"] = region;
  return m;
}

TetMesh cubes(int n) {
  TetMesh m;
  const int s = n + 1;
  for (int z = 0; z < s; ++z)
    for (int y = 0; y < s; ++y)
      for (int x = 0; x < s; ++x) m.points.emplace_back(0.5 * x, 0.5 * y + 0.01 * x, 0.5 * z);
  auto id = [&](int x, int y, int z) { return (z * s + y) * s + x; };
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        int v[8];
        for (int k = 0; k < 8; ++k) v[k] = id(x + (k & 1), y + ((k >> 1) & 1), z + (k >> 2));
        const int tets[6][4] = {{0, 1, 3, 7}, {0, 1, 7, 5}, {0, 5, 7, 4}, {0, 3, 2, 7}, {0, 2, 6, 7}, {0, 6, 4, 7}};
        for (const auto& t : tets) m.cells.push_back({v[t[0]], v[t[1]], v[t[2]], v[t[3]]});
      }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: mesh_io_bench write-surface|write-volume|read-surface|read-volume FILE N\n";
    return 2;
  }
  const std::string mode = argv[1];
  const std::filesystem::path file = argv[2];
  const int n = std::stoi(argv[3]);
  try {
    if (mode == "write-surface" || mode == "write-volume") {
      const bool surface = mode == "write-surface";
      const TriangleMesh s = surface ? torus(n, file.extension() != ".stl", file.extension() == ".vtu") : TriangleMesh{};
      const TetMesh v = surface ? TetMesh{} : cubes(n);
      const Timer t;
      if (surface) writeSurface(file, s);
      else writeVolumeMesh(file, v);
      const auto [wall, cpu] = t.elapsed();
      std::cout << wall << " " << cpu << " " << (surface ? s.cells.size() : v.cells.size()) << "\n";
    } else {
      double best_wall = 1e300, best_cpu = 1e300;
      std::size_t cells = 0;
      for (int r = 0; r < n; ++r) {
        const Timer t;
        cells = mode == "read-surface" ? readSurface(file).cells.size() : readVolumeMesh(file).cells.size();
        const auto [wall, cpu] = t.elapsed();
        best_wall = std::min(best_wall, wall);
        best_cpu = std::min(best_cpu, cpu);
      }
      std::cout << best_wall << " " << best_cpu << " " << cells << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << e.what() << "\n";
    return 1;
  }
  return 0;
}
