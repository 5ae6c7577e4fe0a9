// arteria-mesh: fluid and wall tetrahedral meshes of a vessel from a segmented surface.
//
//   arteria-mesh --surface seg/surfaces.h5 --frame 0 --out mesh
//   arteria-mesh --surface lumen.vtp --out mesh --wall-thickness 2 --regions 5
//       --clip-inlet 10 --clip-outlet 180 --size-min 0.8 --size-max 2
//
// Writes mesh.msh (MSH 4.1), fluid.vtu, wall.vtu, boundary.vtp, surface.vtp (the prepared
// interface), mesh.h5, config.json, summary.json (quality report), log.txt. docs/meshing.md.
#include <sys/personality.h>
#include <unistd.h>

#include <cmath>

#include "cli/app.hpp"
#include "core/error.hpp"
#include "core/mesh_io.hpp"
#include "meshing/volume_mesh.hpp"

using namespace arteria;

namespace {

TriangleMesh readInput(const std::filesystem::path& path, int frame) {
  const std::string ext = path.extension().string();
  if (ext != ".h5" && ext != ".hdf5") return readSurface(path);
  const SurfaceSeries series = readSurfaceSeries(path);
  if (frame < 0 || static_cast<std::size_t>(frame) >= series.frameCount())
    throw InvalidOption("--frame", std::to_string(frame) + " is out of range: " + path.string() +
                                       " has " + std::to_string(series.frameCount()) + " frames");
  return series.frame(static_cast<std::size_t>(frame));
}

nlohmann::json qualityJson(const MeshQuality& q) {
  return {{"tetrahedra", q.tetrahedra},
          {"volume_mm3", q.volume_mm3},
          {"min_dihedral_deg", q.min_dihedral_deg},
          {"max_aspect_ratio", q.max_aspect_ratio},
          {"negative_jacobians", q.negative_jacobians}};
}

void meshSurface(const std::filesystem::path& surface_path, int frame, SurfacePreparationOptions prep,
         VolumeMeshOptions vol, double edge_length, const cli::CommonOptions& common);

// The library names options by their struct fields; the user typed flags.
std::string withFlagNames(std::string text) {
  static const std::pair<const char*, const char*> names[] = {
      {"wall_thickness_mm", "--wall-thickness"}, {"region_bounds_mm", "--region-bounds"},
      {"size_min_mm", "--size-min"},             {"size_max_mm", "--size-max"},
      {"size_growth", "--size-growth"},          {"edge_length_mm", "--edge-length"},
      {"remesh_iterations", "--remesh-iterations"}, {"clip_inlet_mm", "--clip-inlet"},
      {"clip_outlet_mm", "--clip-outlet"},       {"layers", "--layers"},
      {"regions", "--regions"}};
  for (const auto& [field, flag] : names)
    for (auto at = text.find(field); at != std::string::npos; at = text.find(field, at + 1))
      text.replace(at, std::string(field).size(), flag);
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  // gmsh 4.8's tetrahedral optimiser breaks ties by memory address, so with address-space
  // randomisation the fluid mesh can differ from run to run (docs/meshing.md). Re-running
  // this process once without randomisation makes the same inputs give the same mesh.
  if (const int persona = personality(0xffffffff);
      persona != -1 && !(persona & ADDR_NO_RANDOMIZE) &&
      personality(static_cast<unsigned long>(persona) | ADDR_NO_RANDOMIZE) != -1)
    execv("/proc/self/exe", argv);  // returns only on failure: then go on as we are
  CLI::App app{"Fluid and wall volume meshes (gmsh) from a segmented vessel surface.\n"
               "Example: arteria-mesh --surface seg/surfaces.h5 --frame 0 --out mesh --regions 10",
               "arteria-mesh"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common);
  std::filesystem::path surface_path;
  int frame = 0;
  SurfacePreparationOptions prep;
  VolumeMeshOptions vol;
  double edge_length = NAN;
  app.add_option("--surface", surface_path, "Lumen surface: surfaces.h5 (with --frame), .vtp, .vtk, .stl, .ply")
      ->required()
      ->type_name("FILE");
  app.add_option("--frame", frame, "Frame of a surfaces.h5 series (default 0)");
  app.add_option("--wall-thickness", vol.wall_thickness_mm, "Wall thickness h in mm (default 1)");
  app.add_option("--layers", vol.layers, "Tetrahedral layers through the wall (default 2)");
  app.add_option("--regions", vol.regions, "Wall regions of equal arc length (default 10)");
  app.add_option("--region-bounds", vol.region_bounds_mm,
                 "Arc lengths (mm from the inlet end of the centreline) separating regions; overrides --regions")
      ->delimiter(',');
  app.add_option("--size-min", vol.size_min_mm, "Fluid element size at the wall, mm (default 1)");
  app.add_option("--size-max", vol.size_max_mm, "Largest fluid element size, mm (default 2)");
  app.add_option("--size-growth", vol.size_growth, "Fluid size growth, mm per mm from the wall (default 0.5)");
  app.add_option("--edge-length", edge_length, "Surface edge length in mm (default: --size-min)");
  app.add_option("--remesh-iterations", prep.remesh_iterations, "Isotropic remeshing iterations (0: keep triangles)");
  app.add_option("--clip-inlet", prep.clip_inlet_mm,
                 "Cut the inlet by a plane normal to the centreline at this arc length (mm)");
  app.add_option("--clip-outlet", prep.clip_outlet_mm,
                 "Cut the outlet at this arc length (mm from the inlet end)");

  return cli::runTool(app, argc, argv, [&] {
    try {
      meshSurface(surface_path, frame, prep, vol, edge_length, common);
    } catch (const InvalidOption& e) {
      throw InvalidInput("", withFlagNames(e.what()));
    }
  });
}

namespace {

void meshSurface(const std::filesystem::path& surface_path, int frame, SurfacePreparationOptions prep,
         VolumeMeshOptions vol, double edge_length, const cli::CommonOptions& common) {
  {
    prep.edge_length_mm = std::isnan(edge_length) ? vol.size_min_mm : edge_length;
    prep.validate();
    vol.validate();
    cli::ToolRun run("mesh", common);
    const auto& log = run.log();
    const auto nanOrValue = [](double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); };
    run.config["surface"] = surface_path.string();
    run.config["frame"] = frame;
    run.config["edge_length_mm"] = prep.edge_length_mm;
    run.config["remesh_iterations"] = prep.remesh_iterations;
    run.config["clip_inlet_mm"] = nanOrValue(prep.clip_inlet_mm);
    run.config["clip_outlet_mm"] = nanOrValue(prep.clip_outlet_mm);
    run.config["wall_thickness_mm"] = vol.wall_thickness_mm;
    run.config["layers"] = vol.layers;
    run.config["regions"] = vol.region_bounds_mm.empty() ? vol.regions : static_cast<int>(vol.region_bounds_mm.size()) + 1;
    run.config["region_bounds_mm"] = vol.region_bounds_mm;
    run.config["size_min_mm"] = vol.size_min_mm;
    run.config["size_max_mm"] = vol.size_max_mm;
    run.config["size_growth"] = vol.size_growth;

    const std::string subject = surface_path.string() +
                                (surface_path.extension() == ".h5" ? " frame " + std::to_string(frame) : "");
    const TriangleMesh input = readInput(surface_path, frame);
    log->info("{}: {} points, {} triangles", subject, input.points.size(), input.cells.size());
    const PreparedSurface prepared = prepareVesselSurface(input, prep, subject);
    log->info("centreline {:.2f} mm, inlet at {:.2f} mm, outlet at {:.2f} mm; surface {} triangles",
              prepared.centreline.length(), prepared.inlet_arc_length_mm, prepared.outlet_arc_length_mm,
              prepared.surface.cells.size());
    VolumeMeshSummary s;
    const VesselMesh mesh = meshVessel(prepared, vol, &s, run.progress(), subject);
    run.endProgress();
    log->info("fluid {} tets ({:.1f} mm3), wall {} tets ({:.1f} mm3), {} interface nodes", s.fluid.tetrahedra,
              s.fluid.volume_mm3, s.wall.tetrahedra, s.wall.volume_mm3, s.interface_nodes);

    writeMsh(run.file("mesh.msh"), mesh);
    writeVolumeMesh(run.file("fluid.vtu"), mesh.fluidMesh());
    writeVolumeMesh(run.file("wall.vtu"), mesh.wallMesh());
    writeSurface(run.file("boundary.vtp"), mesh.boundaryMesh());
    writeSurface(run.file("surface.vtp"), prepared.surface);
    writeVesselMeshH5(run.file("mesh.h5"), mesh, prepared.centreline);

    auto& j = run.summary;
    j["fluid"] = qualityJson(s.fluid);
    j["wall"] = qualityJson(s.wall);
    j["nodes"] = mesh.points.size();
    j["interface_nodes_shared"] = s.interface_nodes;
    j["surface_nodes"] = s.surface_nodes;
    j["surface_triangles"] = prepared.surface.cells.size();
    j["wall_thickness_mm"] = {{"requested", vol.wall_thickness_mm},
                              {"min", s.wall_thickness_min_mm},
                              {"mean", s.wall_thickness_mean_mm},
                              {"max", s.wall_thickness_max_mm}};
    j["regions"] = mesh.regions;
    j["region_bounds_mm"] = mesh.region_bounds_mm;
    j["region_volume_mm3"] = s.region_volume_mm3;
    j["centreline_length_mm"] = prepared.centreline.length();
    j["inlet_arc_length_mm"] = prepared.inlet_arc_length_mm;
    j["outlet_arc_length_mm"] = prepared.outlet_arc_length_mm;
    j["meshing_s"] = s.seconds;
    run.finish();
  }
}

}  // namespace
