// Times the meshing stage on a straight tube of radius 9.25 mm (the seed's phantom) and
// length L: surface preparation (CGAL remeshing), meshVessel (gmsh fluid + extruded
// wall), writeMsh; and, as the peer, gmsh alone tetrahedralising the same capped lumen
// at the uniform size min(size_min, ...) with no wall, no regions, no checks.
//   meshing_bench LENGTH_MM OUT_DIR     prints "key value" lines
#include <gmsh.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>

#include "meshing/test_shapes.hpp"
#include "meshing/volume_mesh.hpp"

using namespace arteria;
using Clock = std::chrono::steady_clock;
static double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The peer: the prepared surface, classified, capped and meshed by gmsh with default
// options at a uniform size equal to the surface edge length.
static std::size_t gmshAlone(const TriangleMesh& s, double size) {
  gmsh::initialize(0, nullptr, false);
  gmsh::option::setNumber("General.Terminal", 0);
  gmsh::option::setNumber("General.NumThreads", 1);
  gmsh::model::add("peer");
  const int tube = gmsh::model::addDiscreteEntity(2);
  std::vector<std::size_t> tags(s.points.size());
  std::iota(tags.begin(), tags.end(), std::size_t{1});
  std::vector<double> xyz;
  for (const auto& p : s.points) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
  gmsh::model::mesh::addNodes(2, tube, tags, xyz);
  std::vector<std::size_t> tri;
  for (const auto& c : s.cells)
    for (int v : c) tri.push_back(static_cast<std::size_t>(v) + 1);
  gmsh::model::mesh::addElementsByType(tube, 2, {}, tri);
  gmsh::model::mesh::classifySurfaces(M_PI, true, false, M_PI, true);
  gmsh::vectorpair surfaces, boundary;
  gmsh::model::getEntities(surfaces, 2);
  gmsh::model::getBoundary(surfaces, boundary, true, false, false);
  std::vector<int> curves, loops, shell;
  for (const auto& [d, t] : boundary) curves.push_back(std::abs(t));
  for (const auto& [d, t] : surfaces) shell.push_back(t);
  gmsh::model::geo::addCurveLoops(curves, loops);
  for (int l : loops) shell.push_back(gmsh::model::geo::addPlaneSurface({l}));
  gmsh::model::geo::addVolume({gmsh::model::geo::addSurfaceLoop(shell)});
  gmsh::model::geo::synchronize();
  gmsh::option::setNumber("Mesh.MeshSizeMin", size);
  gmsh::option::setNumber("Mesh.MeshSizeMax", size);
  gmsh::model::mesh::generate(3);
  std::vector<std::size_t> etags, enodes;
  gmsh::model::mesh::getElementsByType(4, etags, enodes);
  gmsh::finalize();
  return etags.size();
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: meshing_bench LENGTH_MM OUT_DIR\n");
    return 2;
  }
  const double length = std::stod(argv[1]);
  const std::string out = argv[2];
  const int rows = static_cast<int>(std::ceil(length / 0.5));
  const TriangleMesh input = testing::makeVessel(9.25, length, 192, rows);

  auto t = Clock::now();
  const PreparedSurface prepared = prepareVesselSurface(input, {});
  const double prepare_s = since(t);
  VolumeMeshOptions options;
  VolumeMeshSummary summary;
  t = Clock::now();
  const VesselMesh mesh = meshVessel(prepared, options, &summary);
  const double mesh_s = since(t);
  t = Clock::now();
  writeMsh(out + "/mesh.msh", mesh);
  const double msh_s = since(t);
  t = Clock::now();
  const std::size_t peer_tets = gmshAlone(prepared.surface, options.size_min_mm);
  const double peer_s = since(t);

  std::printf("length_mm %g\nsurface_triangles %zu\nfluid_tets %zu\nwall_tets %zu\n", length,
              prepared.surface.cells.size(), summary.fluid.tetrahedra, summary.wall.tetrahedra);
  std::printf("prepare_s %g\nmesh_s %g\nwrite_msh_s %g\npeer_tets %zu\npeer_s %g\n", prepare_s, mesh_s,
              msh_s, peer_tets, peer_s);
  return 0;
}
