// arteria-segment: registration-based segmentation of a cine series into one lumen surface
// per frame (../shared/METHOD.md §2, docs/segmentation.md).
//
//   arteria-segment --series cine.nii.gz --cylinder 0,0,-42,0,0,42,9.25 --out seg
//   arteria-segment --series cine.nii.gz --template-image t.nii.gz --template-mesh t.vtp --out seg
//   arteria-segment --series cine.nii.gz --static s.nii.gz --seed 0,0,0 --out seg
//
// Writes surfaces.h5 (+ .xdmf), surface_NNN.vtp per frame, reference.nii.gz,
// template.nii.gz, template_mesh.vtp, reference_mesh.vtp and reference_nodes.csv (the mesh on the
// reference),
// overlay/*.png, summary.json, config.json, log.txt; in static mode also static_label.nii.gz and
// static_mesh.vtp (the grown lumen and its surface, the template of the cine series).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>

#include <fmt/ranges.h>

#include "cli/app.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/mesh_io.hpp"
#include "segmentation/overlay.hpp"
#include "segmentation/radius_profile.hpp"
#include "segmentation/segment_series.hpp"
#include "segmentation/static_segmentation.hpp"
#include "segmentation/surface_check.hpp"
#include "cli/registration_json.hpp"

using namespace arteria;
using namespace arteria::segmentation;
namespace fs = std::filesystem;

namespace {

nlohmann::json summaryJson(const RegistrationSummary& s) {
  return {{"initial_rms_residual", s.initial_rms_residual},
          {"final_rms_residual", s.final_rms_residual},
          {"converged", s.converged},
          {"overlap_lost", s.overlap_lost},
          {"levels", s.levels.size()},
          {"time_s", s.time_s}};
}

nlohmann::json refineJson(const SurfaceRefineSummary& s) {
  return {{"vertices_fitted", s.vertices_fitted},
          {"vertices", s.vertices},
          {"mean_offset_mm", s.mean_signed_offset_mm},
          {"mean_abs_offset_mm", s.mean_abs_offset_mm}};
}

// NaN (an empty bin) becomes null in JSON.
nlohmann::json numbers(const std::vector<double>& v) {
  nlohmann::json j = nlohmann::json::array();
  for (double x : v) j.push_back(std::isfinite(x) ? nlohmann::json(x) : nlohmann::json());
  return j;
}

TriangleMesh frameMesh(const SurfaceSeries& s, std::size_t f, const Cylinder& axis) {
  TriangleMesh m = s.frame(f);
  DataArray radius;
  for (const Vec3& p : m.points) radius.values.push_back(axis.radial_mm(p));
  m.point_data["radius_mm"] = std::move(radius);
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Registration-based segmentation of a cine MR series into moving lumen surfaces.\n"
               "Example: arteria-segment --series cine.nii.gz --cylinder 0,0,-42,0,0,42,9.25 --out seg",
               "arteria-segment"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common);
  fs::path series_path, template_image_path, template_mesh_path, static_path;
  std::string cylinder_text, axis_text, seed_text;
  GrowOptions grow;
  SegmentationOptions options;
  RegistrationOptions& reg = options.frame_registration;
  bool no_intensity = false;
  int overlay_slices = 3;
  double bin_mm = 10.0;

  app.add_option("--series", series_path, "4D cine series (.nii, .nii.gz, .mha)")
      ->required()->type_name("FILE");
  auto* cyl = app.add_option("--cylinder", cylinder_text,
                             "Cylinder template: axis end points and lumen radius, LPS mm")
                  ->type_name("x0,y0,z0,x1,y1,z1,r");
  auto* timg = app.add_option("--template-image", template_image_path, "Your template image")
                   ->type_name("FILE");
  auto* tmesh = app.add_option("--template-mesh", template_mesh_path,
                               "Lumen surface in the template image's space (.vtp .vtk .stl .ply)")
                    ->type_name("FILE");
  timg->needs(tmesh);
  tmesh->needs(timg);
  cyl->excludes(timg)->excludes(tmesh);
  auto* stat = app.add_option("--static", static_path,
                              "Static 3D contrast image: its lumen, grown from --seed, is the template")
                   ->type_name("FILE");
  auto* seed = app.add_option("--seed", seed_text, "Seed point inside the lumen of --static, LPS mm")
                   ->type_name("x,y,z");
  stat->needs(seed);
  seed->needs(stat);
  stat->excludes(cyl)->excludes(timg)->excludes(tmesh);
  app.add_option("--seed-radius-mm", grow.seed_radius_mm, "Static mode: radius of the initial ball (mm)");
  app.add_option("--grow-step-mm", grow.growth_step_mm, "Static mode: growth per iteration (mm)");
  app.add_option("--grow-iterations", grow.max_iterations, "Static mode: at most this many growth iterations");
  app.add_option("--grow-registrations", grow.registration_passes,
                 "Static mode: registrations placing the grown region's edge (0: none)");
  app.add_option("--axis", axis_text,
                 "Axis radii are reported against (default: the cylinder's, or fitted to the mesh)")
      ->type_name("x0,y0,z0,x1,y1,z1");
  app.add_option("--frame-ref", options.reference_frame, "Frame the reference image is built on");
  app.add_option("--lambda", reg.lambda, "Frame registration regularisation weight (dimensionless)");
  app.add_option("--grid-start", reg.grid_start, "Frame registration first control grid spacing (mm; negative: voxels)");
  app.add_option("--grid-final", reg.grid_final, "Frame registration final control grid spacing (mm; negative: voxels)");
  app.add_flag("--no-intensity", no_intensity, "Switch the intensity dimension off (all registrations)");
  std::string frame_intensity = "offset", template_intensity = "offset";
  app.add_option("--intensity-model", frame_intensity,
                 "Intensity dimension of the frame registrations: offset (additive) or gain (relative)")
      ->check(CLI::IsMember(cli::kIntensityModelNames))
      ->capture_default_str();
  app.add_option("--template-intensity-model", template_intensity,
                 "The same for the template registration")
      ->check(CLI::IsMember(cli::kIntensityModelNames))
      ->capture_default_str();
  app.add_flag("--chain-frames", options.chain_frames,
               "Start each frame's registration from its neighbour's (the series helper)");
  bool template_full = false;
  app.add_flag("--template-full-motion", template_full,
               "Cylinder mode: keep the template step's axial motion too (default: radial only)");
  app.add_option("--mask-margin-mm", options.mask_margin_mm,
                 "Cylinder mode: registrations use voxels within this distance outside the wall (mm)");
  app.add_option("--template-lambda", options.template_registration.lambda,
                 "Regularisation of the template-to-reference registration");
  app.add_option("--template-grid-start", options.template_registration.grid_start,
                 "Template registration first control grid spacing (mm; negative: voxels)");
  app.add_option("--template-grid-final", options.template_registration.grid_final,
                 "Template registration final control grid spacing (mm; negative: voxels)");
  bool frames_full = false;
  app.add_flag("--frames-full-motion", frames_full,
               "Cylinder mode: keep the axial part of the motion to each frame too (default: radial only)");
  app.add_option("--wall-mm", options.template_image.wall_mm, "Template wall thickness (mm); also the refinement's");
  bool no_refine = false;
  SurfaceRefineOptions& refine = options.refine;
  app.add_flag("--no-refine", no_refine, "Keep the registered surfaces as they are (no sub-voxel edge fit)");
  app.add_option("--refine-patch-mm", refine.patch_mm, "Refinement: radius of the voxels fitting each vertex (mm)");
  app.add_option("--refine-smoothing-mm", refine.smoothing_mm, "Refinement: smoothing of the offsets over the surface (mm)");
  app.add_option("--refine-iterations", refine.iterations, "Refinement: passes of fit, smooth, move");
  app.add_option("--constant-tissue-passes", options.constant_tissue_passes,
                 "Refinement passes per frame with each vertex's band width and wall level fixed to their medians over the frames (0 = none)");
  app.add_option("--motion-smoothing-mm", options.motion_smoothing_mm,
                 "Before each refinement, smooth the motion that carried the mesh there (Gaussian sigma, mm; 0 = off)");
  app.add_option("--reference-smoothing-mm", options.reference_smoothing_mm,
                 "Smooth the reference surface's refinement displacement over the surface: its shape shorter than the refinement's patch (Gaussian sigma, mm; 0 = off)")
      ->capture_default_str();
  app.add_option("--refine-dark-mm", refine.extra_dark_mm,
                 "Refinement: dark tissue that may lie on the wall, beyond its thickness (mm)");
  std::string temporal_rank = "auto";
  app.add_option("--temporal-rank", temporal_rank,
                 "Temporal modes of the node trajectories kept: auto (those above 2x the median "
                 "singular value), 0 (off) or a count")
      ->capture_default_str();
  bool no_temporal_smoothing = false;
  app.add_flag("--no-temporal-smoothing", no_temporal_smoothing,
               "Keep the temporal modes' time courses as they are (default: Whittaker smoothing, "
               "weight by generalised cross-validation)");
  app.add_option("--edge-mm", options.template_mesh.edge_mm, "Template mesh edge length (mm)");
  app.add_flag("--capped", options.template_mesh.capped, "Close the cylinder mesh at its ends");
  app.add_option("--overlay-slices", overlay_slices, "Cross-sections drawn per frame (plus one along the axis)")
      ->check(CLI::Range(0, 64));
  app.add_option("--bin-mm", bin_mm, "Axial bin width of the radius profile in summary.json (mm)")
      ->check(CLI::PositiveNumber);

  return cli::runTool(app, argc, argv, [&] {
    if (cylinder_text.empty() && template_image_path.empty() && static_path.empty())
      throw InvalidOption("--cylinder", "give --cylinder, --template-image with --template-mesh, "
                                        "or --static with --seed");
    options.frame_registration.intensity = options.template_registration.intensity = !no_intensity;
    options.frame_registration.intensity_model = cli::intensityModelFromName(frame_intensity);
    options.template_registration.intensity_model = cli::intensityModelFromName(template_intensity);
    options.template_radial_only = !template_full;
    options.frames_radial_only = !frames_full;
    refine.enabled = !no_refine;
    refine.wall_mm = options.template_image.wall_mm;
    options.temporal_rank.smooth_modes = !no_temporal_smoothing;
    if (temporal_rank != "auto") {
      std::size_t used = 0;
      int k = -1;
      try {
        k = std::stoi(temporal_rank, &used);
      } catch (const std::exception&) {
      }
      if (k < 0 || used != temporal_rank.size())
        throw InvalidOption("--temporal-rank", "'" + temporal_rank + "' is not auto or a count >= 0");
      options.temporal_rank.rank = k;
    }
    if (auto p = options.validate(); !p.empty()) throw InvalidOption("segmentation", p);
    if (auto p = grow.validate(); !p.empty()) throw InvalidOption("grow", p);
    const LumenSurfaceOptions surface_options{options.template_mesh.edge_mm};
    if (auto p = surface_options.validate(); !p.empty()) throw InvalidOption("--edge-mm", p);

    // Every input is read and checked before DIR is touched.
    ImageSeries series = readSeries(series_path);
    requireUsableSeries(series, series_path.string());
    requireUsableOptions(options, series);
    Cylinder cylinder;
    ImageF template_image;
    TriangleMesh template_mesh;
    GrowResult grown;
    if (!static_path.empty()) {
      // The static image and its grown lumen's surface stand for the user's template pair;
      // growing is part of checking the input, so a seed that grows nothing leaves no DIR.
      const Vec3 seed_mm = parsePoint(seed_text, "--seed");
      template_image = readImage(static_path);
      grown = growLumen(template_image, seed_mm, grow, static_path.string());
      template_mesh = lumenSurface(grown.fraction, surface_options);
    } else if (!cylinder_text.empty()) {
      cylinder = Cylinder::parse(cylinder_text);
      requireCylinderInside(cylinder, series.geometry(), series_path.string());
    } else {
      template_image = readImage(template_image_path);
      requireFiniteVoxels(template_image, template_image_path);
      template_mesh = readSurface(template_mesh_path);
      if (auto p = checkManifoldSurface(template_mesh); !p.empty())
        throw InvalidInput(template_mesh_path.string(), p);
    }
    Cylinder axis = cylinder;
    if (!axis_text.empty()) {
      axis = Cylinder::parse(axis_text + ",1");
    } else if (cylinder_text.empty()) {
      axis = fitAxis(template_mesh.points);
    }

    cli::ToolRun run("segment", common);
    run.config["series"] = series_path.string();
    run.config["cylinder"] = cylinder_text;
    run.config["template_image"] = template_image_path.string();
    run.config["template_mesh"] = template_mesh_path.string();
    run.config["static"] = static_path.string();
    run.config["seed"] = seed_text;
    run.config["grow"] = {{"seed_radius_mm", grow.seed_radius_mm},
                          {"growth_step_mm", grow.growth_step_mm},
                          {"shell_mm", grow.shell_mm},
                          {"max_iterations", grow.max_iterations},
                          {"registration_passes", grow.registration_passes},
                          {"template_smoothing_mm", grow.template_smoothing_mm},
                          {"band_inner_mm", grow.band_inner_mm},
                          {"band_outer_mm", grow.band_outer_mm},
                          {"registration", cli::registrationOptionsJson(grow.registration)}};
    run.config["frame_ref"] = options.reference_frame;
    run.config["frame_registration"] = cli::registrationOptionsJson(options.frame_registration);
    run.config["template_registration"] = cli::registrationOptionsJson(options.template_registration);
    run.config["wall_mm"] = options.template_image.wall_mm;
    run.config["refine"] = {{"enabled", refine.enabled},
                            {"patch_mm", refine.patch_mm},
                            {"smoothing_mm", refine.smoothing_mm},
                            {"iterations", refine.iterations},
                            {"extra_dark_mm", refine.extra_dark_mm},
                            {"max_offset_mm", refine.max_offset_mm},
                            {"inner_mm", refine.inner_mm},
                            {"outer_mm", refine.outer_mm}};
    run.config["motion_smoothing_mm"] = options.motion_smoothing_mm;
    run.config["reference_smoothing_mm"] = options.reference_smoothing_mm;
    run.config["constant_tissue_passes"] = options.constant_tissue_passes;
    run.config["frames_radial_only"] = options.frames_radial_only;
    run.config["edge_mm"] = options.template_mesh.edge_mm;
    run.config["capped"] = options.template_mesh.capped;
    run.config["chain_frames"] = options.chain_frames;
    run.config["temporal_rank"] = temporal_rank;
    run.config["temporal_smoothing"] = !no_temporal_smoothing;
    run.config["template_radial_only"] = options.template_radial_only;
    run.config["mask_margin_mm"] = options.mask_margin_mm;
    run.config["overlay_slices"] = overlay_slices;
    run.config["bin_mm"] = bin_mm;
    const auto& log = run.log();
    const ImageGeometry& g = series.geometry();
    log->info("{} frames of {}x{}x{} voxels at {}x{}x{} mm", series.frameCount(), g.size[0],
              g.size[1], g.size[2], g.spacing.x(), g.spacing.y(), g.spacing.z());

    const SegmentationResult result =
        cylinder_text.empty()
            ? segmentSeries(series, template_image, template_mesh, options, run.progress())
            : segmentSeries(series, cylinder, options, run.progress());
    run.endProgress();
    // Written once the whole pipeline has succeeded, as every other output.
    if (!static_path.empty()) {
      const GrowSummary& gs = grown.summary;
      log->info("static: grown from {} to {} voxels in {} iterations ({}), lumen {:.4g}, background {:.4g}; "
                "lumen surface {} nodes, {} triangles",
                gs.seed_voxels, gs.voxels, gs.iterations, gs.stopped_growing ? "stopped" : "iteration limit",
                gs.lumen_level, gs.background_level, template_mesh.points.size(), template_mesh.cells.size());
      ImageF label(grown.label.geometry, 1, 0.0f);
      for (std::size_t v = 0; v < label.data.size(); ++v) label.data[v] = grown.label.data[v];
      writeImage(run.file("static_label.nii.gz"), label, {PixelType::UInt8});
      writeSurface(run.file("static_mesh.vtp"), template_mesh);
      nlohmann::json regs = nlohmann::json::array();
      for (const auto& r : gs.registrations) regs.push_back(summaryJson(r));
      run.summary["static"] = {{"seed_voxels", gs.seed_voxels},
                               {"voxels", gs.voxels},
                               {"iterations", gs.iterations},
                               {"stopped_growing", gs.stopped_growing},
                               {"lumen_level", gs.lumen_level},
                               {"background_level", gs.background_level},
                               {"registrations", regs},
                               {"mesh_nodes", template_mesh.points.size()},
                               {"mesh_triangles", template_mesh.cells.size()}};
    }
    const SegmentationSummary& s = result.summary;
    log->info("reference {:.2f} s, template {:.2f} s, frames {:.2f} s, refinement {:.2f} s",
              s.reference_time_s, s.template_time_s, s.frames_time_s, s.refine_time_s);
    if (s.temporal_rank.applied)
      log->info("temporal rank: {} of {} modes kept (singular values {:.3g} .. {:.3g} mm), nodes moved "
                "{:.3f} mm on average, {:.3f} at most",
                s.temporal_rank.rank, s.temporal_rank.singular_values_mm.size(),
                s.temporal_rank.singular_values_mm.front(), s.temporal_rank.singular_values_mm.back(),
                s.temporal_rank.mean_change_mm, s.temporal_rank.max_change_mm);
    if (!s.temporal_rank.mode_dof.empty())
      log->info("temporal smoothing: degrees of freedom per mode {} (of {} frames)",
                fmt::format("{:.1f}", fmt::join(s.temporal_rank.mode_dof, ", ")), series.frameCount());
    if (options.refine.enabled)
      log->info("refinement on the reference: {} of {} vertices fitted, mean offset {:+.3f} mm (|.| {:.3f})",
                s.reference_refinement.vertices_fitted, s.reference_refinement.vertices,
                s.reference_refinement.mean_signed_offset_mm, s.reference_refinement.mean_abs_offset_mm);
    log->info("template registration:\n{}", s.template_registration.briefReport());

    const auto write_start = std::chrono::steady_clock::now();
    writeImage(run.file("reference.nii.gz"), result.reference);
    writeImage(run.file("template.nii.gz"), result.template_image);
    writeSurface(run.file("template_mesh.vtp"), result.template_mesh);
    writeSurface(run.file("reference_mesh.vtp"), result.reference_mesh);
    writePointsCsv(run.file("reference_nodes.csv"), result.reference_mesh.points);
    writeSurfaceSeries(run.file("surfaces.h5"), result.surfaces);
    char name[64];
    for (std::size_t f = 0; f < result.surfaces.frameCount(); ++f) {
      std::snprintf(name, sizeof name, "surface_%03zu.vtp", f);
      writeSurface(run.file(name), frameMesh(result.surfaces, f, axis));
    }

    // Overlays: cross-sections spread along the slice axis plus one slice through the
    // axis midpoint along the second image axis, every frame, one grey window for all.
    fs::create_directories(run.file("overlay"));
    std::vector<IndexPlane> planes;
    for (int q = 0; q < overlay_slices; ++q)
      planes.push_back({2, static_cast<int>(std::lround((q + 1.0) * (g.size[2] - 1) / (overlay_slices + 1)))});
    const Vec3 middle = g.physicalToIndex(0.5 * (axis.start_mm + axis.end_mm));
    if (g.size[2] > 1)
      planes.push_back({1, std::clamp(static_cast<int>(std::lround(middle.y())), 0, g.size[1] - 1)});
    const ImageStatistics window = computeStatistics(result.reference);
    OverlayOptions overlay{window.p01, window.p99, 512, ""};
    for (std::size_t f = 0; f < series.frameCount(); ++f) {
      const TriangleMesh mesh = result.surfaces.frame(f);
      for (const IndexPlane& plane : planes) {
        std::snprintf(name, sizeof name, "frame %zu  t = %.3f s", f, series.time_s[f]);
        overlay.label = name;
        std::snprintf(name, sizeof name, "overlay/%s%03d_frame%03zu.png", plane.axis == 2 ? "k" : "j",
                      plane.index, f);
        writeOverlayPng(run.file(name), series.frames[f], mesh, plane, overlay);
      }
    }

    std::vector<int> nodes;  // the lumen rings of the cylinder mesh, not its caps
    if (auto it = result.template_mesh.point_data.find("ring"); it != result.template_mesh.point_data.end())
      for (std::size_t n = 0; n < it->second.values.size(); ++n)
        if (it->second.values[n] >= 0) nodes.push_back(static_cast<int>(n));
    const RadiusProfile profile = measureRadiusProfile(result.surfaces, axis, nodes, bin_mm);
    nlohmann::json frames = nlohmann::json::array();
    for (std::size_t f = 0; f < series.frameCount(); ++f)
      frames.push_back({{"frame", f},
                        {"time_s", series.time_s[f]},
                        {"mean_radius_mm", profile.mean_radius_mm[f]},
                        {"radius_profile_mm", numbers(profile.bin_radius_mm[f])},
                        {"to_reference", summaryJson(s.reference_registrations[f])},
                        {"from_reference", summaryJson(s.frame_registrations[f])},
                        {"refinement", refineJson(s.frame_refinements[f])}});
    run.summary["frames"] = frames;
    run.summary["axis"] = {{"start_mm", {axis.start_mm.x(), axis.start_mm.y(), axis.start_mm.z()}},
                           {"end_mm", {axis.end_mm.x(), axis.end_mm.y(), axis.end_mm.z()}}};
    run.summary["profile_bin_centre_mm"] = numbers(profile.bin_centre_mm);
    run.summary["profile_amplitude_mm"] = numbers(profile.bin_amplitude_mm);
    run.summary["nodes"] = result.reference_mesh.points.size();
    run.summary["triangles"] = result.reference_mesh.cells.size();
    run.summary["intensities"] = {{"lumen", s.intensities.lumen},
                                  {"wall", s.intensities.wall},
                                  {"bath", s.intensities.bath}};
    run.summary["template_registration"] = summaryJson(s.template_registration);
    run.summary["reference_refinement"] = refineJson(s.reference_refinement);
    run.summary["temporal_rank"] = {{"applied", s.temporal_rank.applied},
                                    {"rank", s.temporal_rank.rank},
                                    {"singular_values_mm", numbers(s.temporal_rank.singular_values_mm)},
                                    {"mean_change_mm", s.temporal_rank.mean_change_mm},
                                    {"max_change_mm", s.temporal_rank.max_change_mm},
                                    {"mode_dof", numbers(s.temporal_rank.mode_dof)}};
    const double total = s.reference_time_s + s.template_time_s + s.frames_time_s + s.refine_time_s;
    run.summary["timings_s"] = {
        {"reference", s.reference_time_s},
        {"template", s.template_time_s},
        {"frames", s.frames_time_s},
        {"refine", s.refine_time_s},
        {"per_frame", total / static_cast<double>(series.frameCount())},
        {"write", std::chrono::duration<double>(std::chrono::steady_clock::now() - write_start).count()}};
    run.finish();
  });
}
