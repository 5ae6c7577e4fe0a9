// arteria-phantom: the synthetic in-vitro experiment with its ground truth.
//
//   arteria-phantom --out case1                       # small, fast default case
//   arteria-phantom --out seed1 --preset seed         # the seed's protocol (13 slices)
//   arteria-phantom --out c2 --config my.json --seed 7
//
// Writes cine.nii.gz, truth_surfaces.h5 (+ .xdmf), pressure.csv, probes.csv, truth.json,
// pv_test.csv, config.json, summary.json, log.txt. Formats: docs/phantom.md.
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli/app.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/mesh_io.hpp"
#include "phantom/phantom.hpp"

using namespace arteria;
using namespace arteria::phantom;

namespace {

nlohmann::json readConfig(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError(path, "cannot open");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw IoError(path, std::string("not valid JSON: ") + e.what());
  }
  // A config.json written by a previous run holds the options under "phantom".
  if (j.is_object() && j.contains("tool") && j.contains("phantom")) return j["phantom"];
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Synthetic cine MR of a silicone tube phantom with ground truth.\n"
               "Example: arteria-phantom --out case1 --preset seed --seed 3",
               "arteria-phantom"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common);
  std::filesystem::path config_path;
  std::uint64_t seed = 1;
  std::string preset = "small";
  app.add_option("--config", config_path, "JSON options overriding the preset (see docs/phantom.md)")
      ->type_name("FILE");
  app.add_option("--seed", seed, "Noise seed (same seed, same bytes)");
  app.add_option("--preset", preset, "small (default, fast) or seed (the seed's protocol)");

  return cli::runTool(app, argc, argv, [&] {
    PhantomOptions options = presetOptions(preset);
    if (!config_path.empty()) applyJson(readConfig(config_path), options);
    throwIfInvalid(validate(options));
    const TubeModel model(options.model);

    cli::ToolRun run("phantom", common);
    run.config["seed"] = seed;
    run.config["preset"] = preset;
    run.config["config_file"] = config_path.string();
    run.config["phantom"] = toJson(options);
    const auto& log = run.log();

    const ImageGeometry grid = imageGeometry(model, options.image);
    log->info("tube {} mm, {} regions, grid {}x{}x{} at {}x{}x{} mm, {} frames", model.length_mm(),
              model.regions().size(), grid.size[0], grid.size[1], grid.size[2], grid.spacing.x(),
              grid.spacing.y(), grid.spacing.z(), options.image.frames);
    const ImageSeries cine = renderCine(model, options.image, seed, run.progress());
    run.endProgress();
    writeSeries(run.file("cine.nii.gz"), cine);

    const SurfaceSeries truth = truthSurfaces(model, options.surfaces, cine.time_s);
    writeSurfaceSeries(run.file("truth_surfaces.h5"), truth);
    writeFileAtomically(run.file("pressure.csv"), pressureCsv(model, options.probes, cine.time_s));
    writeFileAtomically(run.file("probes.csv"), probesCsv(model, options.probes));
    writeFileAtomically(run.file("truth.json"), truthJson(model, options, seed).dump(2) + "\n");
    writePvCsv(run.file("pv_test.csv"), simulatePvTest(model, options.pv_test, seed));

    double r_min = 1e300, r_max = 0;
    const auto rings = truthRingPositions_mm(model, options.surfaces);
    for (double t : cine.time_s)
      for (double s : rings) {
        r_min = std::min(r_min, model.innerRadius_mm(s, t));
        r_max = std::max(r_max, model.innerRadius_mm(s, t));
      }
    nlohmann::json regions = nlohmann::json::array();
    for (const auto& r : model.regions()) regions.push_back(r.E_MPa);
    run.summary["frames"] = cine.frameCount();
    run.summary["voxels_per_frame"] = grid.voxelCount();
    run.summary["noise_sigma"] = noiseSigma(options.image);
    run.summary["inner_radius_min_mm"] = r_min;
    run.summary["inner_radius_max_mm"] = r_max;
    run.summary["region_E_MPa"] = regions;
    run.summary["surface_nodes"] = truth.points.at(0).size();
    run.summary["pv_test_E_MPa"] = options.model.regions.E_MPa;
    log->info("inner radius {:.3f}..{:.3f} mm over the cycle; noise sigma {:.4f}", r_min, r_max,
              noiseSigma(options.image));
    run.finish();
  });
}
