// Benchmark of distance/: point queries near 50k- and 500k-triangle surfaces (own BVH vs
// CGAL's AABB tree), 256^3 distance volumes (full and narrow band, vs OpenVDB's
// meshToLevelSet at the same band), and the exact EDT of a 256^3 label image (scipy is timed
// by bench/sdf.sh on the labels written here). Prints "key value" lines; bench/sdf.sh turns
// them into a table of ratios. Usage: sdf_bench LABELS_OUT.raw [SECTION...] with sections
// queries, band, full (full also times the EDT and OpenVDB's error); all by default, a
// subset to time one part while working on it.
#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>
#include <set>
#include <string>

#include "distance/distance_volume.hpp"
#include "distance/label_distance.hpp"
#include "distance/mesh_distance.hpp"
#include "distance/test_surfaces.hpp"

using namespace arteria;

namespace {

template <class F>
double seconds(F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void print(const char* key, double value) { std::printf("%s %.6g\n", key, value); }

// Points within +-2 mm of the surface along the face normals, uniform over area.
std::vector<Vec3> pointsNear(const TriangleMesh& m, std::size_t n, unsigned seed) {
  std::vector<double> cumulative(m.cells.size());
  double total = 0;
  for (std::size_t t = 0; t < m.cells.size(); ++t) {
    const auto& c = m.cells[t];
    total += (m.points[c[1]] - m.points[c[0]]).cross(m.points[c[2]] - m.points[c[0]]).norm();
    cumulative[t] = total;
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> out(n);
  for (auto& p : out) {
    const std::size_t t =
        std::lower_bound(cumulative.begin(), cumulative.end(), u(rng) * total) - cumulative.begin();
    const auto& c = m.cells[std::min(t, m.cells.size() - 1)];
    double a = u(rng), b = u(rng);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    const Vec3 &p0 = m.points[c[0]], &p1 = m.points[c[1]], &p2 = m.points[c[2]];
    const Vec3 normal = (p1 - p0).cross(p2 - p0).normalized();
    p = p0 + a * (p1 - p0) + b * (p2 - p0) + (4 * u(rng) - 2) * normal;
  }
  return out;
}

double ownQueriesPerSecond(const TriangleMesh& mesh, SignRule rule, const std::vector<Vec3>& pts,
                           double* build_s = nullptr) {
  SignedDistanceOptions o;
  o.sign = rule;
  std::unique_ptr<SignedDistanceField> f;
  const double b = seconds([&] { f = std::make_unique<SignedDistanceField>(mesh, o); });
  if (build_s) *build_s = b;
  std::vector<double> d;
  // Best of two: the machine is shared, the faster run is the less disturbed one.
  const double s = std::min(seconds([&] { d = f->signedDistances(pts); }),
                            seconds([&] { d = f->signedDistances(pts); }));
  return pts.size() / s;
}

double cgalQueriesPerSecond(const TriangleMesh& mesh, const std::vector<Vec3>& pts,
                            double* build_s) {
  using K = CGAL::Simple_cartesian<double>;
  using Mesh = CGAL::Surface_mesh<K::Point_3>;
  using Tree =
      CGAL::AABB_tree<CGAL::AABB_traits<K, CGAL::AABB_face_graph_triangle_primitive<Mesh>>>;
  Mesh cm;
  std::vector<Mesh::Vertex_index> v;
  for (const Vec3& p : mesh.points) v.push_back(cm.add_vertex(K::Point_3(p.x(), p.y(), p.z())));
  for (const auto& c : mesh.cells) cm.add_face(v[c[0]], v[c[1]], v[c[2]]);
  Tree tree;
  *build_s = seconds([&] {
    tree.insert(faces(cm).first, faces(cm).second, cm);
    tree.build();
    tree.accelerate_distance_queries();
  });
  std::vector<double> d(pts.size());
  auto run = [&] {
    tbb::parallel_for(std::size_t{0}, pts.size(), [&](std::size_t i) {
      const K::Point_3 q(pts[i].x(), pts[i].y(), pts[i].z());
      d[i] = std::sqrt(CGAL::squared_distance(q, tree.closest_point_and_primitive(q).first));
    });
  };
  const double s = std::min(seconds(run), seconds(run));
  return pts.size() / s;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: sdf_bench LABELS_OUT.raw [queries] [band] [full]\n");
    return 2;
  }
  const std::set<std::string> sections(argv + 2, argv + argc);
  auto run = [&](const char* section) { return sections.empty() || sections.count(section) > 0; };
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  // Surfaces: a torus (closed; 50k and 500k triangles) and an open tube (the vessel case).
  const TriangleMesh torus50k = test_surfaces::torus(35, 15, 250, 100);
  const TriangleMesh torus500k = test_surfaces::torus(35, 15, 1000, 250);
  TriangleMesh tube50k = test_surfaces::tube(10, 100, 250, 100);
  for (auto& p : tube50k.points) p.z() -= 50;
  print("triangles_50k", torus50k.cells.size());
  print("triangles_500k", torus500k.cells.size());

  if (run("queries")) {
    const std::size_t n = 1'000'000;
    const std::vector<Vec3> near50k = pointsNear(torus50k, n, 1);
    const std::vector<Vec3> near500k = pointsNear(torus500k, n, 2);
    const std::vector<Vec3> near_tube = pointsNear(tube50k, n, 3);
    double build = 0;
    print("qps_50k_pseudonormal",
          ownQueriesPerSecond(torus50k, SignRule::Pseudonormal, near50k, &build));
    print("build_50k_s", build);
    print("qps_50k_winding", ownQueriesPerSecond(torus50k, SignRule::WindingNumber, near50k));
    print("qps_50k_unsigned", ownQueriesPerSecond(torus50k, SignRule::Unsigned, near50k));
    print("qps_50k_cgal_unsigned", cgalQueriesPerSecond(torus50k, near50k, &build));
    print("build_50k_cgal_s", build);
    print("qps_tube50k_pseudonormal", ownQueriesPerSecond(tube50k, SignRule::Auto, near_tube));
    print("qps_500k_pseudonormal",
          ownQueriesPerSecond(torus500k, SignRule::Pseudonormal, near500k, &build));
    print("build_500k_s", build);
    print("qps_500k_winding", ownQueriesPerSecond(torus500k, SignRule::WindingNumber, near500k));
    print("qps_500k_unsigned", ownQueriesPerSecond(torus500k, SignRule::Unsigned, near500k));
    print("qps_500k_cgal_unsigned", cgalQueriesPerSecond(torus500k, near500k, &build));
  }

  // 256^3 isotropic grid over the torus with a 5 mm margin.
  const SignedDistanceField field(torus50k);
  const auto [lo, hi] = field.bounds();
  const double margin = 5.0;
  const double voxel = ((hi - lo).maxCoeff() + 2 * margin) / 255.0;
  ImageGeometry grid;
  grid.size = {256, 256, 256};
  grid.spacing = Vec3::Constant(voxel);
  grid.origin = 0.5 * (lo + hi) - Vec3::Constant(127.5 * voxel);
  print("voxel_mm", voxel);
  ImageF full, band;
  DistanceVolumeSummary summary;
  DistanceVolumeOptions narrow;
  narrow.band_mm = 5.0;
  // The band volumes against OpenVDB at equal work: both start from the triangles, so ours
  // include building the field (topology, pseudonormals, tree), as meshToLevelSet includes its
  // own set-up. OpenVDB's half width is the same band in voxels (5 mm / voxel, inside and
  // outside). Alternating, best of two of each: the machine is shared.
  openvdb::initialize();
  std::vector<openvdb::Vec3s> vdb_points;
  std::vector<openvdb::Vec3I> vdb_triangles;
  for (const Vec3& p : torus50k.points) vdb_points.emplace_back(p.x(), p.y(), p.z());
  for (const auto& c : torus50k.cells) vdb_triangles.emplace_back(c[0], c[1], c[2]);
  auto xform = openvdb::math::Transform::createLinearTransform(voxel);
  xform->postTranslate(openvdb::Vec3d(grid.origin.x(), grid.origin.y(), grid.origin.z()));
  openvdb::FloatGrid::Ptr vdb;
  auto openvdbBand = [&] {
    return seconds([&] {
      vdb = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
          *xform, vdb_points, vdb_triangles, static_cast<float>(narrow.band_mm / voxel));
    });
  };
  auto ownBand = [&](const TriangleMesh& mesh, SignRule rule, ImageF& out, double* build_s) {
    SignedDistanceOptions o;
    o.sign = rule;
    std::unique_ptr<SignedDistanceField> f;
    const auto t0 = std::chrono::steady_clock::now();
    *build_s = seconds([&] { f = std::make_unique<SignedDistanceField>(mesh, o); });
    out = signedDistanceVolume(*f, grid, narrow, &summary);
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  if (run("band")) {
    double winding = INFINITY, pseudonormal = INFINITY, vdb_s = INFINITY, build = 0;
    ImageF scratch;
    for (int repeat = 0; repeat < 2; ++repeat) {
      winding = std::min(winding, ownBand(torus50k, SignRule::Auto, band, &build));
      vdb_s = std::min(vdb_s, openvdbBand());
      pseudonormal =
          std::min(pseudonormal, ownBand(torus50k, SignRule::Pseudonormal, scratch, &build));
    }
    print("volume_band_s", winding);
    print("volume_band_build_s", build);
    print("volume_band_pseudonormal_s", pseudonormal);
    print("openvdb_band_s", vdb_s);
    ownBand(torus50k, SignRule::Auto, band, &build);
    print("volume_band_exact_voxels", summary.exact_voxels);
    print("volume_band_tube_s", ownBand(tube50k, SignRule::Auto, scratch, &build));
  }

  if (!run("full")) return 0;
  if (!vdb) openvdbBand();
  print("openvdb_active_voxels", static_cast<double>(vdb->activeVoxelCount()));
  print("volume_full_s", seconds([&] { full = signedDistanceVolume(field, grid); }));
  // OpenVDB's error against the exact distances, over voxels well inside the band.
  double worst = 0, sum = 0;
  std::size_t count = 0, sign_flips = 0;
  for (auto it = vdb->cbeginValueOn(); it; ++it) {
    const openvdb::Coord c = it.getCoord();
    if (c.x() < 0 || c.y() < 0 || c.z() < 0 || c.x() > 255 || c.y() > 255 || c.z() > 255) continue;
    const double exact = full.at(c.x(), c.y(), c.z());
    if (std::abs(exact) > 5.0 - voxel) continue;
    const double e = std::abs(*it - exact);
    worst = std::max(worst, e), sum += e, ++count;
    sign_flips += (*it < 0) != (exact < 0);
  }
  print("openvdb_max_error_mm", worst);
  print("openvdb_mean_error_mm", count ? sum / count : 0.0);
  print("openvdb_sign_flips", static_cast<double>(sign_flips));

  // EDT of the torus's inside on the same grid; labels written for scipy.
  LabelImage labels(grid, 1, 0);
  for (std::size_t v = 0; v < labels.data.size(); ++v) labels.data[v] = full.data[v] < 0;
  {
    std::ofstream out(argv[1], std::ios::binary);
    out.write(reinterpret_cast<const char*>(labels.data.data()),
              static_cast<std::streamsize>(labels.data.size()));
  }
  ImageD edt;
  print("edt_unsigned_s", seconds([&] { edt = distanceTransform(labels); }));
  print("edt_signed_s", seconds([&] { edt = signedDistanceFromLabels(labels); }));
  return 0;
}
