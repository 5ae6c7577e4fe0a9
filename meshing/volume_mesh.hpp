// Fluid and wall tetrahedral meshes of a vessel with gmsh (../shared/METHOD.md §4, §7):
// the lumen of a prepared surface (vessel_surface.hpp) closed by plane caps is meshed with
// tetrahedra; the wall is extruded outward along the surface normals in N layers of
// tetrahedra totalling the wall thickness, sharing the interface nodes with the fluid
// exactly; wall elements are split into regions by arc length along the centreline.
//
// gmsh keeps global state: meshVessel() and writeMsh() initialise and finalise gmsh inside
// the call and serialise concurrent callers with a process-wide mutex, so they are safe
// to call from several threads but never run in parallel (not re-entrant).
#pragma once

#include <filesystem>
#include <vector>

#include "core/mesh.hpp"
#include "core/progress.hpp"
#include "meshing/vessel_surface.hpp"

namespace arteria {

struct VolumeMeshOptions {
  double wall_thickness_mm = 1.0;  // total, measured along the surface normals
  int layers = 2;                  // element layers through the wall, of equal height
  // Wall regions of equal arc length between the inlet and outlet planes; ignored when
  // region_bounds_mm is given.
  int regions = 10;
  // Arc lengths (mm, along the centreline from its inlet end, increasing) separating the
  // regions: K-1 values give K regions.
  std::vector<double> region_bounds_mm;
  // Fluid element size (mm): size_min at the wall, growing by size_growth mm per mm of
  // distance from the wall up to size_max. The wall elements take the surface edge length.
  double size_min_mm = 1.0;
  double size_max_mm = 2.0;
  double size_growth = 0.5;
  // Optimisation passes of gmsh's tetrahedral optimiser (Mesh.Optimize).
  bool optimize = true;

  void validate() const;  // InvalidOption naming the first bad field
};

// Boundary face tags (cell data "boundary", physical surface tags in mesh.msh).
enum BoundaryTag : int {
  kInlet = 1,       // fluid cap at the inlet
  kOutlet = 2,      // fluid cap at the outlet
  kInterface = 3,   // fluid-structure interface (the prepared surface)
  kOuterWall = 4,   // outer surface of the wall
  kInletRing = 5,   // wall end ring at the inlet
  kOutletRing = 6,  // wall end ring at the outlet
};
const char* boundaryName(int tag);  // "inlet", "outlet", "interface", ...

struct MeshQuality {
  std::size_t tetrahedra = 0;
  double volume_mm3 = 0;
  double min_dihedral_deg = 0;
  // max over elements of longest edge / (2√6 · inradius): 1 for a regular tetrahedron.
  double max_aspect_ratio = 0;
  std::size_t negative_jacobians = 0;  // elements with signed volume <= 0
};
MeshQuality assessQuality(const std::vector<Vec3>& points,
                          const std::vector<std::array<int, 4>>& tets);

// Both meshes on one node array, as mesh.h5 stores them.
struct VesselMesh {
  std::vector<Vec3> points;  // LPS mm
  std::vector<std::array<int, 4>> fluid;
  std::vector<std::array<int, 4>> wall;
  std::vector<int> wall_region;  // 1..K per wall element
  // Boundary triangles oriented outward of the domain they bound (interface: out of the
  // fluid), with their BoundaryTag and wall region (0 for fluid caps).
  std::vector<std::array<int, 3>> boundary;
  std::vector<int> boundary_tag;
  std::vector<int> boundary_region;
  std::vector<int> interface_nodes;  // sorted indices of nodes shared by fluid and wall
  std::vector<double> region_bounds_mm;  // K+1 arc lengths, inlet to outlet
  int regions = 0;

  // One mesh per domain with its own points; point data "node_id" (index into `points`),
  // "boundary" (bit 1 << tag for every boundary the node lies on); cell data "region"
  // (0 fluid, 1..K wall) and "domain" (1 fluid, 2 wall).
  TetMesh fluidMesh() const;
  TetMesh wallMesh() const;
  // The boundary triangles with cell data "boundary" and "region", point data "node_id".
  TriangleMesh boundaryMesh() const;
};

struct VolumeMeshSummary {
  MeshQuality fluid, wall;
  std::size_t interface_nodes = 0;       // nodes in both the fluid and the wall mesh
  std::size_t surface_nodes = 0;         // nodes of the prepared surface
  double wall_thickness_min_mm = 0;      // distance of outer-wall nodes to the interface
  double wall_thickness_mean_mm = 0;
  double wall_thickness_max_mm = 0;
  std::vector<double> region_volume_mm3;  // per wall region 1..K
  double seconds = 0;
};

// Meshes the lumen and the wall. Throws InvalidInput when the wall is thicker than the
// surface curvature allows (naming the place) or the extrusion inverts elements,
// InvalidOption for bad options.
VesselMesh meshVessel(const PreparedSurface& surface, const VolumeMeshOptions& options,
                      VolumeMeshSummary* summary = nullptr, const ProgressCallback& progress = {},
                      const std::string& subject = "surface");

// MSH 4.1 (ASCII) written by gmsh: volumes "fluid", "wall_region_<k>" (physical tags 1 and
// 100 + k) and "wall" (100000, all regions), surfaces named as boundaryName() with the
// BoundaryTag as physical tag. Atomic.
void writeMsh(const std::filesystem::path& path, const VesselMesh& mesh);

// HDF5: /points (N×3 float64, LPS mm), /fluid/tetrahedra, /wall/tetrahedra (M×4 int32,
// zero-based), /wall/region, /boundary/triangles, /boundary/tag, /boundary/region,
// /interface/nodes; attributes regions, and whatever the caller adds. Atomic.
void writeVesselMeshH5(const std::filesystem::path& path, const VesselMesh& mesh,
                       const Centreline& centreline);

}  // namespace arteria
