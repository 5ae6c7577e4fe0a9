// arteria-register: ShIRT-like registration of a floating image F to a reference R
// (docs/registration.md), and `arteria-register apply` to carry images, points or meshes
// through a displacement field it wrote.
//
//   arteria-register --ref frame0.nii.gz --flo frame5.nii.gz --out reg5 --points wall.csv
//   arteria-register apply --displacement reg5/displacement.nii.gz --mesh wall.vtp --out moved
//
// The transform is defined on R's grid and maps R's space into F's space
// (../shared/CONVENTIONS.md): warped.nii.gz = F(T(x)) on R's grid, points and meshes given
// in R's space come out in F's space.
#include <filesystem>
#include <string>

#include "cli/app.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/mesh_io.hpp"
#include "registration/registration.hpp"
#include "cli/registration_json.hpp"

namespace fs = std::filesystem;
using namespace arteria;

namespace {

// "wall.vtp" -> "mesh.vtp", "a.vtk" -> "mesh.vtk": the mapped mesh keeps the input format.
std::string meshOutputName(const fs::path& input) { return "mesh" + input.extension().string(); }

bool isVolumeMesh(const fs::path& p) { return p.extension() == ".vtu"; }

void writeMappedMesh(const fs::path& in, const fs::path& out,
                     const std::function<std::vector<Vec3>(const std::vector<Vec3>&)>& map) {
  if (isVolumeMesh(in)) {
    TetMesh mesh = readVolumeMesh(in);
    mesh.points = map(mesh.points);
    writeVolumeMesh(out, mesh);
  } else {
    TriangleMesh mesh = readSurface(in);
    mesh.points = map(mesh.points);
    writeSurface(out, mesh);
  }
}

nlohmann::json levelJson(const LevelSummary& l) {
  return {{"grid_spacing_mm", {l.grid_spacing_mm[0], l.grid_spacing_mm[1], l.grid_spacing_mm[2]}},
          {"nodes", l.nodes},
          {"working_size", l.working_size},
          {"smoothing_mm", l.smoothing_mm},
          {"solver", l.solver},
          {"lambda_effective", l.lambda_effective},
          {"intensity_scale", l.intensity_scale},
          {"iterations", l.iterations},
          {"solver_iterations", l.solver_iterations},
          {"reused_systems", l.reused_systems},
          {"converged", l.converged},
          {"rms_residual", l.rms_residual},
          {"max_update_mm", l.max_update_mm},
          {"objective", l.objective},
          {"time_s", l.time_s}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "ShIRT-like non-rigid registration: finds T on the reference's grid with "
      "F(T(x)) ~ R(x) + smooth intensity offset.\n"
      "Example: arteria-register --ref frame0.nii.gz --flo frame5.nii.gz --out reg5 "
      "--points wall.csv\n"
      "         arteria-register apply --displacement reg5/displacement.nii.gz --mesh wall.vtp "
      "--out moved",
      "arteria-register"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common, false);
  RegistrationOptions options;
  fs::path ref, flo, points, mesh, ref_mask, flo_mask;
  bool no_intensity = false;
  app.add_option("--ref", ref, "Reference image R (NIfTI or MetaImage)")->check(CLI::ExistingFile);
  app.add_option("--flo", flo, "Floating image F")->check(CLI::ExistingFile);
  app.add_option("--points", points, "CSV x,y,z (LPS mm, R's space) to map into F's space")
      ->check(CLI::ExistingFile);
  app.add_option("--mesh", mesh, "Mesh in R's space to map (.vtp .vtk .stl .ply .vtu)")
      ->check(CLI::ExistingFile);
  app.add_option("--lambda", options.lambda, "Laplacian regularisation weight (dimensionless)")
      ->capture_default_str();
  app.add_option("--field-penalty", options.field_penalty,
                 "Zeroth-order penalty on the field, against slides the images do not pin (dimensionless; 0 = off)")
      ->capture_default_str();
  app.add_option("--grid-start", options.grid_start,
                 "First control grid spacing: mm, or negative = voxels")
      ->capture_default_str();
  app.add_option("--grid-final", options.grid_final,
                 "Final control grid spacing: mm, or negative = voxels")
      ->capture_default_str();
  app.add_flag("--no-intensity", no_intensity, "Do not solve for the smooth intensity correction");
  std::string intensity_model = "gain";
  app.add_option("--intensity-model", intensity_model,
                 "gain (smooth relative gain, for multiplicative bias) or offset (additive)")
      ->check(CLI::IsMember(cli::kIntensityModelNames))
      ->capture_default_str();
  app.add_option("--ref-mask", ref_mask, "Mask on R's grid (non-zero = use)")->check(CLI::ExistingFile);
  app.add_option("--flo-mask", flo_mask, "Mask on F's grid (non-zero = use)")->check(CLI::ExistingFile);
  app.add_option("--max-iterations", options.max_iterations, "Gauss-Newton iterations per level")
      ->capture_default_str();
  app.add_option("--objective-tolerance", options.objective_tolerance,
                 "Stop a level when an iteration lowers the objective by at most this fraction of "
                 "the level's first iteration's decrease (0 = never)")
      ->capture_default_str();
  app.add_option("--pcg-tolerance", options.pcg_relative_tolerance,
                 "Relative residual each Gauss-Newton step is solved to")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();

  auto* apply = app.add_subcommand("apply", "Carry an image, points or a mesh through a "
                                            "displacement field written by arteria-register");
  cli::CommonOptions apply_common;
  fs::path displacement, image;
  fs::path apply_points, apply_mesh;
  std::string interpolation = "linear";
  cli::addCommonOptions(*apply, apply_common, true);
  apply->add_option("--displacement", displacement, "displacement.nii.gz (on R's grid)")
      ->required()
      ->check(CLI::ExistingFile);
  auto* img_opt = apply->add_option("--image", image, "Image in F's space to resample onto R")
                      ->check(CLI::ExistingFile);
  auto* pts_opt = apply->add_option("--points", apply_points, "CSV x,y,z in R's space")
                      ->check(CLI::ExistingFile);
  auto* mesh_opt = apply->add_option("--mesh", apply_mesh, "Mesh in R's space")
                       ->check(CLI::ExistingFile);
  img_opt->excludes(pts_opt)->excludes(mesh_opt);
  pts_opt->excludes(mesh_opt);
  apply->add_option("--interpolation", interpolation, "linear, nearest or cubic")
      ->check(CLI::IsMember({"linear", "nearest", "cubic"}))
      ->capture_default_str();

  return cli::runTool(app, argc, argv, [&] {
    if (apply->parsed()) {
      if (image.empty() && apply_points.empty() && apply_mesh.empty())
        throw InvalidOption("apply", "give one of --image, --points, --mesh");
      const ImageF field = readDisplacementField(displacement);
      ImageF input;
      if (!image.empty()) input = readImage(image);
      std::vector<Vec3> pts;
      if (!apply_points.empty()) pts = readPointsCsv(apply_points);
      cli::ToolRun run("register", apply_common);
      run.config["command"] = "apply";
      run.config["displacement"] = displacement.string();
      if (!image.empty()) {
        const Interpolation interp = interpolation == "nearest" ? Interpolation::Nearest
                                     : interpolation == "cubic" ? Interpolation::CubicBSpline
                                                                : Interpolation::Linear;
        run.config["image"] = image.string();
        run.config["interpolation"] = interpolation;
        writeImage(run.file("warped.nii.gz"), warpImage(input, field, interp));
      }
      if (!apply_points.empty()) {
        run.config["points"] = apply_points.string();
        writePointsCsv(run.file("points.csv"), mapPoints(pts, field));
        run.summary["points"] = pts.size();
      }
      if (!apply_mesh.empty()) {
        run.config["mesh"] = apply_mesh.string();
        writeMappedMesh(apply_mesh, run.file(meshOutputName(apply_mesh)),
                        [&](const std::vector<Vec3>& p) { return mapPoints(p, field); });
      }
      run.finish();
      return;
    }
    if (ref.empty() || flo.empty()) throw InvalidOption("--ref/--flo", "both are required");
    if (common.out.empty()) throw InvalidOption("--out", "is required");
    options.intensity = !no_intensity;
    options.intensity_model = cli::intensityModelFromName(intensity_model);
    if (const std::string msg = options.validate(); !msg.empty())
      throw InvalidOption("registration", msg);
    // Read and check everything before the output directory is touched.
    const ImageF reference = readImage(ref);
    const ImageF floating = readImage(flo);
    LabelImage rmask, fmask;
    if (!ref_mask.empty()) rmask = toLabels(readImage(ref_mask));
    if (!flo_mask.empty()) fmask = toLabels(readImage(flo_mask));
    const RegistrationMasks masks{ref_mask.empty() ? nullptr : &rmask,
                                  flo_mask.empty() ? nullptr : &fmask};
    try {
      validateRegistrationInputs(reference, floating, masks);
    } catch (const InvalidInput& e) {
      throw InvalidInput("", std::string(e.what()) + " (--ref " + ref.string() + ", --flo " +
                                 flo.string() + ")");
    }
    std::vector<Vec3> pts;
    if (!points.empty()) pts = readPointsCsv(points);

    cli::ToolRun run("register", common);
    run.config["ref"] = ref.string();
    run.config["flo"] = flo.string();
    run.config["ref_mask"] = ref_mask.string();
    run.config["flo_mask"] = flo_mask.string();
    run.config["points"] = points.string();
    run.config["mesh"] = mesh.string();
    run.config.update(cli::registrationOptionsJson(options));

    const RegistrationResult result =
        registerImages(reference, floating, options, masks, nullptr, run.progress());
    run.endProgress();
    run.log()->info("{}", result.summary.briefReport());
    // A field that maps the whole reference out of F is not a registration, whatever its
    // residual: no result files, exit 1 (as arteria-segment does).
    if (result.summary.overlap_lost)
      throw Failed("registration",
                   "lost the overlap at level " + std::to_string(result.summary.overlap_lost_level) +
                       " (the transform maps the reference out of the floating image or its mask):"
                       " nothing written (where the images do not pin the motion along some"
                       " direction, as along a straight tube's axis, the field can slide away;"
                       " see docs/registration.md)");

    const ImageF field = result.transform.denseField(reference.geometry);
    writeDisplacementField(run.file("displacement.nii.gz"), field);
    const ImageF warped = warpImage(floating, field);
    writeImage(run.file("warped.nii.gz"), warped);
    // F(T(x)) ≈ R(x) + offset in either intensity model; the gain model's own field too.
    writeImage(run.file("intensity_offset.nii.gz"),
               result.transform.intensityCorrection(reference, warped));
    if (options.intensity && options.intensity_model == IntensityModel::Gain)
      writeImage(run.file("intensity_gain.nii.gz"),
                 result.transform.intensityOffset(reference.geometry));
    const auto mapAll = [&](const std::vector<Vec3>& p) {
      std::vector<Vec3> out(p.size());
      for (std::size_t i = 0; i < p.size(); ++i) out[i] = result.transform.mapPoint(p[i]);
      return out;
    };
    if (!points.empty()) {
      writePointsCsv(run.file("points.csv"), mapAll(pts));
      run.summary["points"] = pts.size();
    }
    if (!mesh.empty()) writeMappedMesh(mesh, run.file(meshOutputName(mesh)), mapAll);

    const ImageF det = jacobianDeterminant(field);
    std::size_t folded = 0;
    for (float d : det.data) folded += d <= 0;
    const auto& s = result.summary;
    nlohmann::json levels = nlohmann::json::array();
    for (const auto& l : s.levels) levels.push_back(levelJson(l));
    run.summary["levels"] = levels;
    run.summary["initial_rms_residual"] = s.initial_rms_residual;
    run.summary["final_rms_residual"] = s.final_rms_residual;
    run.summary["overlap_fraction"] = s.overlap_fraction;
    run.summary["converged"] = s.converged;
    // The floating image was mapped out of the reference (every sample fell outside it):
    // the result is not a registration, whatever the residual says.
    run.summary["overlap_lost"] = s.overlap_lost;
    run.summary["overlap_lost_level"] = s.overlap_lost_level;
    run.summary["registration_time_s"] = s.time_s;
    run.summary["folded_voxel_fraction"] = double(folded) / det.data.size();
    run.summary["min_jacobian_determinant"] =
        det.data.empty() ? 1.0 : *std::min_element(det.data.begin(), det.data.end());
    run.finish();
  });
}
