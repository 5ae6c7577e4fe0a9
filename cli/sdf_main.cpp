// arteria-sdf: signed distances to a triangle surface, or of a label image (docs/sdf.md).
//
//   arteria-sdf --mesh lumen.vtp --like frame0.nii.gz --band 5 --out d   # sdf.nii.gz on that grid
//   arteria-sdf --mesh lumen.vtp --points probes.csv --out d             # distances.csv
//   arteria-sdf --mesh wall.vtp --target lumen.vtp --out d               # distance.vtp: wall nodes
//                                                                        #   to lumen, with areas
//   arteria-sdf --labels mask.nii.gz --out d                             # sdf.nii.gz (exact EDT)
//
// Negative inside a closed surface, positive outside; for an open surface positive on the
// side its normals point to. Non-manifold or inconsistently oriented surfaces, empty meshes,
// NaN coordinates: exit code 2.
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <numeric>
#include <string>

#include "cli/app.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/mesh_io.hpp"
#include "distance/distance_volume.hpp"
#include "distance/label_distance.hpp"
#include "distance/mesh_distance.hpp"
#include "distance/surface_distance.hpp"

using namespace arteria;
namespace fs = std::filesystem;

namespace {

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

nlohmann::json topologyJson(const SurfaceTopology& t) {
  return {{"vertices", t.vertices},
          {"triangles", t.triangles},
          {"edges", t.edges},
          {"boundary_edges", t.boundary_edges},
          {"non_manifold_edges", t.non_manifold_edges},
          {"inconsistent_edges", t.inconsistent_edges},
          {"degenerate_triangles", t.degenerate_triangles},
          {"components", t.components},
          {"closed", t.closed()},
          {"enclosed_volume_mm3", t.closed() ? nlohmann::json(t.enclosed_volume_mm3) : nlohmann::json()}};
}

// Min, max, mean of finite values (serial: deterministic).
nlohmann::json statistics(const std::vector<double>& v) {
  double lo = INFINITY, hi = -INFINITY, sum = 0;
  std::size_t n = 0;
  for (double x : v)
    if (std::isfinite(x)) lo = std::min(lo, x), hi = std::max(hi, x), sum += x, ++n;
  if (n == 0) return {{"count", 0}};
  return {{"count", n}, {"min_mm", lo}, {"max_mm", hi}, {"mean_mm", sum / n}};
}

SignedDistanceField loadField(const fs::path& path, SignRule rule, const Logger& log, nlohmann::json& summary) {
  const auto t0 = std::chrono::steady_clock::now();
  const TriangleMesh mesh = readSurface(path);
  SignedDistanceOptions options;
  options.sign = rule;
  options.subject = "mesh '" + path.string() + "'";
  // Topology first, so that an inconsistently oriented surface is reported with the sign
  // rule it would have got.
  if (mesh.cells.empty()) throw InvalidInput(options.subject, "has no triangles");
  const SurfaceTopology topo = analyseSurface(mesh);
  if (!topo.consistentlyOriented() && rule != SignRule::Unsigned) {
    const SignRule would = rule != SignRule::Auto ? rule : topo.closed() ? SignRule::WindingNumber : SignRule::Pseudonormal;
    throw InvalidInput(options.subject, fmt::format("is not consistently oriented ({} edges traversed twice in the same "
                                                    "direction), so the {} sign is meaningless; fix the orientation "
                                                    "or use --sign unsigned",
                                                    topo.inconsistent_edges, toString(would)));
  }
  SignedDistanceField field(mesh, options);
  log->info("{}: {}; sign rule: {}", path.string(), field.topology().brief(), toString(field.signRule()));
  summary["surface"] = topologyJson(field.topology());
  summary["sign_rule"] = toString(field.signRule());
  summary["build_s"] = since(t0);
  return field;
}

void requireFinite(const std::vector<Vec3>& points, const fs::path& file) {
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite())
      throw InvalidInput(file.string(), fmt::format("point {} (data row {}) has a non-finite coordinate", i, i + 1));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Signed distances to a triangle surface (LPS mm), or of a label image.\n"
               "Example: arteria-sdf --mesh lumen.vtp --like frame0.nii.gz --band 5 --out sdf",
               "arteria-sdf"};
  cli::CommonOptions common;
  cli::addCommonOptions(app, common);
  fs::path mesh_path, like_path, points_path, target_path, labels_path;
  std::string sign = "auto";
  double band = INFINITY;
  auto* mesh_opt = app.add_option("--mesh", mesh_path, "Surface the distances are measured to (.vtp .vtk .stl .ply)");
  auto* like_opt = app.add_option("--like", like_path, "Image whose grid the distance volume is computed on");
  auto* points_opt = app.add_option("--points", points_path, "CSV of points (header x,y,z; LPS mm)");
  auto* target_opt = app.add_option("--target", target_path,
                                    "Surface B: distance of every --mesh vertex to it, with lumped areas");
  auto* labels_opt = app.add_option("--labels", labels_path, "Label image: exact EDT, inside (nonzero) negative");
  app.add_option("--sign", sign, "Sign rule: auto (winding for closed, pseudonormal for open), winding, "
                                 "pseudonormal, unsigned")
      ->capture_default_str();
  app.add_option("--band", band, "Narrow band half-width of the volume (mm); others get +-band")
      ->check(CLI::PositiveNumber);
  like_opt->needs(mesh_opt);
  points_opt->needs(mesh_opt);
  target_opt->needs(mesh_opt);
  like_opt->excludes(points_opt)->excludes(target_opt);
  points_opt->excludes(target_opt);
  labels_opt->excludes(mesh_opt);

  return cli::runTool(app, argc, argv, [&] {
    const int modes = !like_path.empty() + !points_path.empty() + !target_path.empty() + !labels_path.empty();
    if (modes != 1)
      throw InvalidOption("--mesh", "give one of --like IMAGE, --points CSV, --target MESH (with --mesh), or --labels IMAGE");
    if (std::isfinite(band) && like_path.empty()) throw InvalidOption("--band", "applies only to --like volumes");
    const SignRule rule = parseSignRule(sign);
    cli::ToolRun run("sdf", common);
    run.config["sign"] = sign;
    run.config["band_mm"] = std::isfinite(band) ? nlohmann::json(band) : nlohmann::json("none");
    const auto t0 = std::chrono::steady_clock::now();

    if (!labels_path.empty()) {
      run.config["labels"] = labels_path.string();
      const LabelImage labels = toLabels(readImage(labels_path));
      const ImageD d = signedDistanceFromLabels(labels, run.progress());
      ImageF out(labels.geometry);
      for (std::size_t v = 0; v < d.data.size(); ++v) out.data[v] = static_cast<float>(d.data[v]);
      writeImage(run.file("sdf.nii.gz"), out);
      run.summary["mode"] = "labels";
      run.summary["definition"] = "outside: +distance to nearest inside voxel centre; inside: -distance to nearest outside voxel centre";
      run.summary["distance"] = statistics(d.data);
      run.summary["compute_s"] = since(t0);
      run.finish();
      return;
    }

    run.config["mesh"] = mesh_path.string();
    if (!like_path.empty()) {
      run.config["like"] = like_path.string();
      const SignedDistanceField field = loadField(mesh_path, rule, run.log(), run.summary);
      const ImageF like = readImage(like_path);
      DistanceVolumeOptions options;
      options.band_mm = band;
      DistanceVolumeSummary vs;
      const ImageF volume = signedDistanceVolume(field, like.geometry, options, &vs, run.progress());
      writeImage(run.file("sdf.nii.gz"), volume);
      run.summary["mode"] = "volume";
      run.summary["exact_voxels"] = vs.exact_voxels;
      run.summary["clamped_voxels"] = vs.clamped_voxels;
      run.summary["compute_s"] = vs.seconds;
    } else if (!points_path.empty()) {
      run.config["points"] = points_path.string();
      const SignedDistanceField field = loadField(mesh_path, rule, run.log(), run.summary);
      const std::vector<Vec3> points = readPointsCsv(points_path);
      requireFinite(points, points_path);
      const auto tq = std::chrono::steady_clock::now();
      const std::vector<DistanceQuery> q = field.queries(points, run.progress());
      run.summary["compute_s"] = since(tq);
      std::string csv = "x,y,z,distance,cx,cy,cz\n";
      std::vector<double> d(q.size());
      for (std::size_t i = 0; i < q.size(); ++i) {
        const Vec3 &p = points[i], &c = q[i].closest;
        d[i] = q[i].distance;
        csv += fmt::format("{},{},{},{},{},{},{}\n", p.x(), p.y(), p.z(), d[i], c.x(), c.y(), c.z());
      }
      writeFileAtomically(run.file("distances.csv"), csv);
      run.summary["mode"] = "points";
      run.summary["distance"] = statistics(d);
    } else {
      run.config["target"] = target_path.string();
      // --mesh is A here (the nodes), --target is B (the surface measured to).
      TriangleMesh a = readSurface(mesh_path);
      if (const std::string why = validateMesh(a); !why.empty()) throw InvalidInput("mesh '" + mesh_path.string() + "'", why);
      nlohmann::json target_summary;
      const SignedDistanceField b = loadField(target_path, rule, run.log(), target_summary);
      const auto tq = std::chrono::steady_clock::now();
      const SurfaceDistances r = surfaceDistances(a, b);
      run.summary = target_summary;  // the sign rule and topology are B's
      run.summary["compute_s"] = since(tq);
      a.point_data["distance"] = DataArray{1, r.distance, false};
      a.point_data["area"] = DataArray{1, r.area, false};
      writeSurface(run.file("distance.vtp"), a);
      run.summary["mode"] = "mesh-to-mesh";
      run.summary["distance"] = statistics(r.distance);
      run.summary["area_weighted_rms_mm"] = r.rms_mm;
      run.summary["area_weighted_mean_mm"] = r.mean_mm;
      run.summary["max_abs_mm"] = r.max_abs_mm;
      run.summary["area_mm2"] = std::accumulate(r.area.begin(), r.area.end(), 0.0);
    }
    run.finish();
  });
}
