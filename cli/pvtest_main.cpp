// arteria-pvtest: the reference stiffness from a pressure-volume test (seed eq. 9,
// ../shared/METHOD.md §6): 4th-order least-squares fit of V(P), then
// E(p) = (2 - nu) V^(3/2) / (sqrt(pi L) h dV/dp).
//
//   arteria-pvtest --data case1/pv_test.csv --length 450 --thickness 1 --poisson 0.45
//   arteria-pvtest --data pv.csv --length 450 --thickness 1 --poisson 0.45 --at 47mmHg --out pv
//
// Prints E at --at; with --out also writes pv_modulus.csv, pv_fit.png (samples and fit, as
// the seed's Figure 2), pv_modulus.png, config.json, summary.json, log.txt.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "cli/app.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/plot.hpp"
#include "phantom/pressure_volume.hpp"

using namespace arteria;
using namespace arteria::phantom;

namespace {

// "47", "47mmHg", "47 mmHg" or "6.27kPa" -> mmHg.
double parsePressure_mmHg(const std::string& text) {
  std::size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    throw InvalidOption("--at", "expected a pressure like 47mmHg, got '" + text + "'");
  }
  std::string unit = text.substr(used);
  unit.erase(0, unit.find_first_not_of(' '));
  if (unit.empty() || unit == "mmHg") return value;
  if (unit == "kPa") return value * 1e-3 / kMPaPerMmHg;
  throw InvalidOption("--at", "unknown unit '" + unit + "' (mmHg or kPa)");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Young's modulus from a pressure-volume test of a closed tube (seed eq. 9).\n"
               "Example: arteria-pvtest --data pv_test.csv --length 450 --thickness 1 "
               "--poisson 0.45 --at 47mmHg --out pv",
               "arteria-pvtest"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common, /*out_required=*/false);
  std::filesystem::path data;
  PvEstimateOptions o;
  std::string at = "47mmHg";
  app.add_option("--data", data, "CSV with columns pressure_mmHg,volume_mL")->required()->type_name("FILE");
  app.add_option("--length", o.length_mm, "Tube length L [mm]")->required();
  app.add_option("--thickness", o.thickness_mm, "Wall thickness h [mm]")->required();
  app.add_option("--poisson", o.poisson, "Poisson's ratio nu")->required();
  app.add_option("--at", at, "Pressure of the reported E (mmHg or kPa suffix)")->capture_default_str();
  app.add_option("--order", o.order, "Polynomial order of the V(P) fit")->capture_default_str();
  app.add_option("--step", o.table_step_mmHg, "Pressure step of the E(p) table [mmHg]")->capture_default_str();

  return cli::runTool(app, argc, argv, [&] {
    o.at_mmHg = parsePressure_mmHg(at);
    const std::vector<PvSample> samples = readPvCsv(data);
    const PvEstimate e = estimatePvModulus(samples, o);
    std::printf("E(%.2f mmHg) = %.6g MPa (%.5g kPa); %zu samples, order-%d fit, residual rms %.4g mL\n",
                o.at_mmHg, e.E_at_MPa, e.E_at_MPa * 1e3, samples.size(), o.order, e.residual_rms_mL);
    std::printf("  p [mmHg]   V fit [mL]   dV/dp [mL/mmHg]   E [MPa]\n");
    for (const auto& r : e.table)
      if (std::abs(std::remainder(r.pressure_mmHg, 10.0)) < 1e-6)
        std::printf("  %8.1f   %10.4f   %15.6f   %7.4f\n", r.pressure_mmHg, r.volume_mL,
                    r.dVdp_mL_per_mmHg, r.E_MPa);
    if (common.out.empty()) return;

    cli::ToolRun run("pvtest", common);
    run.config["data"] = data.string();
    run.config["length_mm"] = o.length_mm;
    run.config["thickness_mm"] = o.thickness_mm;
    run.config["poisson"] = o.poisson;
    run.config["at_mmHg"] = o.at_mmHg;
    run.config["order"] = o.order;
    run.config["step_mmHg"] = o.table_step_mmHg;

    std::ostringstream csv;
    csv.precision(10);
    csv << "pressure_mmHg,volume_fit_mL,dVdp_mL_per_mmHg,E_MPa\n";
    for (const auto& r : e.table)
      csv << r.pressure_mmHg << ',' << r.volume_mL << ',' << r.dVdp_mL_per_mmHg << ',' << r.E_MPa << '\n';
    writeFileAtomically(run.file("pv_modulus.csv"), csv.str());

    PlotSeries raw{"samples", {}, {}, {0, 0, 0}};
    raw.line = false;
    raw.marker = PlotMarker::Plus;
    for (const auto& s : samples) {
      raw.x.push_back(s.pressure_mmHg);
      raw.y.push_back(s.volume_mL);
    }
    PlotSeries fit{"order-" + std::to_string(o.order) + " fit", {}, {}, {200, 30, 30}};
    PlotSeries modulus{"E(p)", {}, {}, {30, 90, 200}};
    double p0 = samples[0].pressure_mmHg, p1 = p0;
    for (const auto& s : samples) {
      p0 = std::min(p0, s.pressure_mmHg);
      p1 = std::max(p1, s.pressure_mmHg);
    }
    for (int i = 0; i <= 200; ++i) {
      const double p = p0 + (p1 - p0) * i / 200;
      fit.x.push_back(p);
      fit.y.push_back(e.volume_mL(p));
    }
    for (const auto& r : e.table) {
      modulus.x.push_back(r.pressure_mmHg);
      modulus.y.push_back(r.E_MPa * 1e3);
    }
    char title[160];
    std::snprintf(title, sizeof title, "Pressure-volume test: E(%.0f mmHg) = %.4g MPa", o.at_mmHg, e.E_at_MPa);
    PlotOptions po;
    po.title = title;
    po.x_label = "pressure [mmHg]";
    po.y_label = "water volume [mL]";
    writePlotPng(run.file("pv_fit.png"), {raw, fit}, po);
    PlotSeries marker{"at " + at, {o.at_mmHg}, {e.E_at_MPa * 1e3}, {200, 30, 30}};
    marker.line = false;
    marker.marker = PlotMarker::Circle;
    po.y_label = "E [kPa]";
    writePlotPng(run.file("pv_modulus.png"), {modulus, marker}, po);

    run.summary["E_at_MPa"] = e.E_at_MPa;
    run.summary["at_mmHg"] = o.at_mmHg;
    run.summary["samples"] = samples.size();
    run.summary["residual_rms_mL"] = e.residual_rms_mL;
    run.summary["coefficients_mL"] = e.coefficients;
    run.summary["fit_centre_mmHg"] = e.centre_mmHg;
    run.summary["fit_scale_mmHg"] = e.scale_mmHg;
    run.log()->info("E({:.2f} mmHg) = {:.6g} MPa from {} samples", o.at_mmHg, e.E_at_MPa, samples.size());
    run.finish();
  });
}
