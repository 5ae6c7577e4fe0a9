// arteria-estimate: wall stiffness per region from segmented surfaces and measured
// pressures, with the ROUKF (assimilation/) driving a wall model (fsi/).
#include <algorithm>
#include <cmath>
#include <sstream>

#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#include "cli/app.hpp"
#include "core/atomic_file.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/mesh_io.hpp"
#include "core/plot.hpp"
#include "fsi/tube_wall_model.hpp"
#ifdef ARTERIA_HAVE_MPI
#include <mpi.h>

#include "assimilation/ensemble_mpi.hpp"
#endif

namespace {

using namespace arteria;
namespace fs = std::filesystem;

struct EstimateOptions {
  fs::path surfaces, pressure, probes, region_file, init_from;
  int regions = 0;
  std::string model = "wall";
  double gamma = 10.0;          // W⁻¹ = γ M_Σ (seed: 10 for the phantom)
  double prior_theta = 0.0;     // θ0 for every region (E = E0 · 2^θ)
  double prior_var = 1.0;       // P0θ = prior_var · Id
  int cycles = 1;
  std::string engine = "serial";
  int workers = 2;
  double e0_mpa = 1.0;
  double wall_mm = 1.0;
  double poisson = 0.45;
  int reference_frame = 0;
  std::string reference_surface = "fitted";  // or "frame"
  std::string direction = "axis";
  double period_s = 0.0;        // 0: frames × frame interval
};

// Region labels 1..K, one per node of the reference surface, from a CSV with header
// `region` (other columns ignored); 0 puts a node in no region (fsi::kNoRegion).
std::vector<int> readRegionFile(const fs::path& file, std::size_t nodes, int& regions) {
  const CsvTable t = readCsv(file);
  const int col = t.column("region");
  if (col < 0) throw IoError(file, "no 'region' column");
  std::vector<int> labels;
  int max_label = 0;
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    const double v = t.number(r, col);
    if (v < 0 || v != std::floor(v) || v > 1e6)
      throw IoError(file, "line " + std::to_string(t.line[r]) + ": region must be an integer >= 0");
    labels.push_back(v == 0 ? fsi::kNoRegion : static_cast<int>(v) - 1);
    max_label = std::max(max_label, static_cast<int>(v));
  }
  if (labels.size() != nodes)
    throw InvalidInput(file.string(), std::to_string(labels.size()) + " labels for " +
                                          std::to_string(nodes) + " surface nodes");
  if (max_label == 0) throw IoError(file, "no node has a region (every label is 0)");
  regions = max_label;
  return labels;
}

PlotColor regionColor(int k) {
  static const PlotColor palette[] = {{31, 119, 180}, {255, 127, 14}, {44, 160, 44},
                                      {214, 39, 40},  {148, 103, 189}, {140, 86, 75},
                                      {227, 119, 194}, {127, 127, 127}, {188, 189, 34},
                                      {23, 190, 207}};
  return palette[k % 10];
}

void run(const EstimateOptions& o, const cli::CommonOptions& common) {
  if (o.model != "wall")
    throw InvalidOption("--model", "'" + o.model + "' is not available (available: wall)");
  if (!(o.prior_var > 0) || !std::isfinite(o.prior_var))
    throw InvalidInput("--prior-var", "the prior covariance must be positive definite (got " +
                                          std::to_string(o.prior_var) + ")");
  if (o.cycles < 1) throw InvalidOption("--cycles", "must be >= 1");
  if (!(o.gamma > 0)) throw InvalidOption("--gamma", "must be > 0");

  // Every rank reads the inputs itself: the model data are large and read-only.
  SurfaceSeries surfaces = readSurfaceSeries(o.surfaces);
  if (surfaces.frameCount() < 2) throw InvalidInput(o.surfaces.string(), "needs at least 2 frames");
  if (o.reference_frame < 0 || o.reference_frame >= static_cast<int>(surfaces.frameCount()))
    throw InvalidOption("--reference-frame", "outside 0.." + std::to_string(surfaces.frameCount() - 1));
  if (o.reference_surface != "fitted" && o.reference_surface != "frame")
    throw InvalidOption("--reference-surface", "'" + o.reference_surface + "' is neither 'fitted' nor 'frame'");
  const bool fitted_reference = o.reference_surface == "fitted";
  const fs::path probes = o.probes.empty() ? o.pressure.parent_path() / "probes.csv" : o.probes;
  fsi::PressureTable pressure = fsi::readPressureCsv(o.pressure, probes);

  TriangleMesh reference = surfaces.frame(o.reference_frame);
  const fsi::Axis axis = fsi::fitAxis(reference.points);
  if (fitted_reference)
    reference = fsi::fittedReferenceWall(surfaces, pressure, axis, surfaces.time_s[o.reference_frame]);
  int regions = o.regions;
  std::vector<int> labels;
  if (!o.region_file.empty()) {
    labels = readRegionFile(o.region_file, reference.points.size(), regions);
  } else {
    if (regions < 1) throw InvalidOption("--regions", "give --regions K (>= 1) or --region-file");
    labels = fsi::regionsByAxialExtent(reference.points, axis, regions);
  }

  fsi::TubeWallOptions wall;
  wall.wall_thickness_mm = o.wall_mm;
  wall.poisson = o.poisson;
  wall.e0_pa = o.e0_mpa * 1e6;
  wall.direction = o.direction == "normal" ? fsi::RadialDirection::SurfaceNormal
                                           : fsi::RadialDirection::AxisNormal;
  wall.reference_time_s = surfaces.time_s[o.reference_frame];
  const double frame_dt = surfaces.time_s[1] - surfaces.time_s[0];
  wall.period_s = o.period_s > 0 ? o.period_s : frame_dt * surfaces.frameCount();
  wall.subject = o.surfaces.string();
  const std::vector<double> frame_times = surfaces.time_s;
  std::vector<double> axial(reference.points.size());
  for (std::size_t i = 0; i < axial.size(); ++i) axial[i] = axis.axial(reference.points[i]);
  auto data = fsi::makeTubeWallData(reference, labels, regions, std::move(pressure),
                                    std::move(surfaces), wall, &axis);

  const Eigen::VectorXd theta0 = Eigen::VectorXd::Constant(regions, o.prior_theta);
  const double gamma = o.gamma;
  assimilation::ModelFactory factory = [data, theta0, gamma] {
    return std::make_unique<fsi::TubeWallModel>(data, theta0, gamma);
  };

  std::unique_ptr<assimilation::Ensemble> ensemble;
#ifdef ARTERIA_HAVE_MPI
  assimilation::MpiEnsemble* mpi = nullptr;
  if (o.engine == "mpi") {
    auto e = std::make_unique<assimilation::MpiEnsemble>(factory, MPI_COMM_WORLD);
    mpi = e.get();
    ensemble = std::move(e);
    if (!mpi->isRoot()) {
      mpi->serve();
      return;
    }
  }
#endif
  if (!ensemble) ensemble = assimilation::makeEnsemble(o.engine, factory, o.workers);

  cli::ToolRun tool("estimate", common);
  auto& log = tool.log();
  tool.config = {{"surfaces", o.surfaces.string()}, {"pressure", o.pressure.string()},
                 {"probes", probes.string()},       {"regions", regions},
                 {"region_file", o.region_file.string()}, {"model", o.model},
                 {"gamma", o.gamma},                {"prior_theta", o.prior_theta},
                 {"prior_var", o.prior_var},        {"cycles", o.cycles},
                 {"init_from", o.init_from.string()}, {"engine", o.engine},
                 {"workers", ensemble->workers()},  {"e0_mpa", o.e0_mpa},
                 {"wall_thickness_mm", o.wall_mm},  {"poisson", o.poisson},
                 {"reference_frame", o.reference_frame}, {"reference_surface", o.reference_surface},
                 {"direction", o.direction},
                 {"period_s", wall.period_s},       {"threads", common.threads}};
  log->info("arteria-estimate: {} nodes, {} regions, {} frames, period {:.3f} s, engine {} ({} workers)",
            reference.points.size(), regions, frame_times.size(), wall.period_s, ensemble->engine(),
            ensemble->workers());

  assimilation::RoukfOptions ro;
  ro.prior_covariance = o.prior_var * Eigen::MatrixXd::Identity(regions, regions);
  assimilation::RoukfFilter filter(factory, *ensemble, ro);
  if (!o.init_from.empty()) {
    filter.readCheckpoint(o.init_from / "checkpoint.h5");
    log->info("continuing from {} at t = {:.4f} s", (o.init_from / "checkpoint.h5").string(), filter.time());
  }

  // Analysis times: every frame after the start, cycle after cycle.
  std::vector<double> times;
  const double start = filter.time();
  for (int c = 0; times.size() < static_cast<std::size_t>(o.cycles) * frame_times.size(); ++c)
    for (double t : frame_times) {
      const double tc = t + c * wall.period_s;
      if (tc > start + 1e-9 && times.size() < static_cast<std::size_t>(o.cycles) * frame_times.size())
        times.push_back(tc);
    }
  filter.run(times, tool.progress());
  tool.endProgress();
#ifdef ARTERIA_HAVE_MPI
  if (mpi) mpi->shutdown();
#endif

  // theta.csv: the whole trajectory; E with its 2σ band (E0 · 2^(θ ± 2σ)).
  std::ostringstream csv;
  csv << "time_s,analysed";
  for (int k = 1; k <= regions; ++k) csv << ",theta_" << k << ",sd_" << k;
  for (int k = 1; k <= regions; ++k) csv << ",E_MPa_" << k << ",E_lo_MPa_" << k << ",E_hi_MPa_" << k;
  csv << "\n";
  csv.precision(10);
  std::vector<PlotSeries> series;
  for (int k = 0; k < regions; ++k) {
    PlotSeries mean, lo, hi;
    mean.label = "region " + std::to_string(k + 1);
    mean.color = lo.color = hi.color = regionColor(k);
    lo.line_width_px = hi.line_width_px = 1.0;
    series.push_back(mean);
    series.push_back(lo);
    series.push_back(hi);
  }
  for (const auto& r : filter.history()) {
    csv << r.time << "," << (r.analysed ? 1 : 0);
    for (int k = 0; k < regions; ++k) csv << "," << r.theta[k] << "," << std::sqrt(r.theta_covariance(k, k));
    for (int k = 0; k < regions; ++k) {
      const double sd = std::sqrt(r.theta_covariance(k, k));
      const double e = o.e0_mpa * std::exp2(r.theta[k]);
      const double elo = o.e0_mpa * std::exp2(r.theta[k] - 2 * sd);
      const double ehi = o.e0_mpa * std::exp2(r.theta[k] + 2 * sd);
      csv << "," << e << "," << elo << "," << ehi;
      for (auto [s, v] : {std::pair{0, e}, {1, elo}, {2, ehi}}) {
        series[3 * k + s].x.push_back(r.time);
        series[3 * k + s].y.push_back(v);
      }
    }
    csv << "\n";
  }
  writeFileAtomically(tool.file("theta.csv"), csv.str());

  const Eigen::VectorXd theta = filter.theta();
  const Eigen::MatrixXd cov = filter.thetaCovariance();
  std::ostringstream rcsv;
  rcsv.precision(10);
  rcsv << "region,nodes,axial_min_mm,axial_max_mm,theta,sd,E_MPa,E_lo_MPa,E_hi_MPa\n";
  nlohmann::json region_json = nlohmann::json::array();
  for (int k = 0; k < regions; ++k) {
    double lo = INFINITY, hi = -INFINITY;
    int count = 0;
    for (std::size_t i = 0; i < labels.size(); ++i)
      if (labels[i] == k) {
        lo = std::min(lo, axial[i]);
        hi = std::max(hi, axial[i]);
        ++count;
      }
    const double sd = std::sqrt(cov(k, k));
    const double e = o.e0_mpa * std::exp2(theta[k]);
    const double elo = o.e0_mpa * std::exp2(theta[k] - 2 * sd), ehi = o.e0_mpa * std::exp2(theta[k] + 2 * sd);
    rcsv << k + 1 << "," << count << "," << lo << "," << hi << "," << theta[k] << "," << sd << ","
         << e << "," << elo << "," << ehi << "\n";
    region_json.push_back({{"region", k + 1}, {"nodes", count}, {"axial_min_mm", lo},
                           {"axial_max_mm", hi}, {"theta", theta[k]}, {"sd", sd}, {"E_MPa", e},
                           {"E_2sd_band_MPa", {elo, ehi}}});
    log->info("region {:2d}: E = {:.4f} MPa  [{:.4f}, {:.4f}] (2σ), θ = {:+.4f} ± {:.4f}, {} nodes",
              k + 1, e, elo, ehi, theta[k], sd, count);
  }
  writeFileAtomically(tool.file("regions.csv"), rcsv.str());
  filter.writeCheckpoint(tool.file("checkpoint.h5"));
  PlotOptions po;
  po.title = "Wall stiffness per region (ROUKF, mean and 2 sd band)";
  po.x_label = "time [s]";
  po.y_label = "E [MPa]";
  writePlotPng(tool.file("estimation.png"), series, po);

  tool.summary["regions"] = region_json;
  tool.summary["nodes_in_no_region"] = std::count(labels.begin(), labels.end(), fsi::kNoRegion);
  tool.summary["filter"] = {{"steps", filter.summary().steps},
                            {"analyses", filter.summary().analyses},
                            {"model_seconds", filter.summary().model_seconds},
                            {"filter_seconds", filter.summary().filter_seconds},
                            {"engine", filter.summary().engine},
                            {"workers", filter.summary().workers},
                            {"final_time_s", filter.time()}};
  log->info("{}", filter.summary().briefReport());
  tool.finish();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app(
      "Estimate wall stiffness per region from segmented surfaces and pressures (ROUKF).\n"
      "Example:\n  arteria-estimate --surfaces seg/surfaces.h5 --pressure phantom/pressure.csv "
      "--regions 5 --model wall --out est",
      "arteria-estimate");
  EstimateOptions o;
  cli::CommonOptions common;
  app.add_option("--surfaces", o.surfaces, "Segmented surfaces (surfaces.h5)")->required()->check(CLI::ExistingFile);
  app.add_option("--pressure", o.pressure, "Pressures (pressure.csv)")->required()->check(CLI::ExistingFile);
  app.add_option("--probes", o.probes, "Probe positions x,y,z,s_mm (default: probes.csv beside --pressure)");
  auto* k = app.add_option("--regions", o.regions, "Number of wall regions (equal axial extent)");
  app.add_option("--region-file", o.region_file, "CSV with a 'region' column, one row per node: 1..K, or 0 for a node in no region (not moved, not observed)")
      ->excludes(k)->check(CLI::ExistingFile);
  app.add_option("--model", o.model, "Model: wall (quasi-static thin-walled tube)")->capture_default_str();
  app.add_option("--gamma", o.gamma, "Observation weight: W⁻¹ = γ M_Σ")->capture_default_str();
  app.add_option("--prior-theta", o.prior_theta, "Initial θ of every region (E = E0·2^θ)")->capture_default_str();
  app.add_option("--prior-var", o.prior_var, "Prior variance of θ")->capture_default_str();
  app.add_option("--cycles", o.cycles, "Passes over the cycle of frames")->capture_default_str();
  app.add_option("--init-from", o.init_from, "Continue from a previous run's DIR (checkpoint.h5)");
  app.add_option("--engine", o.engine, "Sigma-point engine: serial, threads, mpi")
      ->check(CLI::IsMember({"serial", "threads", "mpi"}))->capture_default_str();
  app.add_option("--workers", o.workers, "Threads for --engine threads")->capture_default_str();
  app.add_option("--e0", o.e0_mpa, "Reference modulus E0 (MPa)")->capture_default_str();
  app.add_option("--wall-thickness", o.wall_mm, "Wall thickness h (mm)")->capture_default_str();
  app.add_option("--poisson", o.poisson, "Poisson ratio ν")->capture_default_str();
  app.add_option("--reference-frame", o.reference_frame, "Frame at which the model is its reference wall (δp = 0)")
      ->capture_default_str();
  app.add_option("--reference-surface", o.reference_surface,
                 "The reference wall: 'fitted' (that frame's wall as all frames see it: 1/r per node fitted "
                 "linearly in the pressure) or 'frame' (that frame's surface as segmented)")
      ->capture_default_str();
  app.add_option("--direction", o.direction, "Wall motion: axis (normal to the axis) or normal (surface normal)")
      ->check(CLI::IsMember({"axis", "normal"}))->capture_default_str();
  app.add_option("--period", o.period_s, "Cycle period in s (default: frames × frame interval)");
  cli::addCommonOptions(app, common);

  bool mpi = false;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--engine" && std::string(argv[i + 1]) == "mpi") mpi = true;
#ifdef ARTERIA_HAVE_MPI
  if (mpi) MPI_Init(&argc, &argv);
#else
  if (mpi) {
    std::fprintf(stderr, "arteria-estimate: error: this build has no MPI engine\n");
    return 2;
  }
#endif
  const int rc = cli::runTool(app, argc, argv, [&] { run(o, common); });
#ifdef ARTERIA_HAVE_MPI
  if (mpi) {
    if (rc != 0) MPI_Abort(MPI_COMM_WORLD, rc);
    MPI_Finalize();
  }
#endif
  return rc;
}
