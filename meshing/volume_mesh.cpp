#include "meshing/volume_mesh.hpp"

#include <gmsh.h>
#include <Eigen/Geometry>
#include <tbb/parallel_for.h>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <fmt/format.h>
#include <mutex>
#include <numeric>
#include <set>
#include <unordered_map>

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hdf5.hpp"

namespace arteria {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Triangles = std::vector<Kernel::Triangle_3>;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, Triangles::const_iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

std::string at(const Vec3& p) { return fmt::format("({:.3f}, {:.3f}, {:.3f}) mm", p.x(), p.y(), p.z()); }

// Distance (mm) to a triangle surface.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const TriangleMesh& m) {
    auto pt = [&](int v) { return Kernel::Point_3(m.points[v].x(), m.points[v].y(), m.points[v].z()); };
    for (const auto& c : m.cells) triangles_.emplace_back(pt(c[0]), pt(c[1]), pt(c[2]));
    tree_.insert(triangles_.begin(), triangles_.end());
    tree_.accelerate_distance_queries();
  }
  double operator()(const Vec3& x) const {
    return std::sqrt(tree_.squared_distance(Kernel::Point_3(x.x(), x.y(), x.z())));
  }

 private:
  Triangles triangles_;
  Tree tree_;
};

// gmsh has one global model and installs its own signal handlers: one session at a time,
// handlers restored, always finalised.
std::mutex& gmshMutex() {
  static std::mutex mutex;
  return mutex;
}

class GmshSession {
 public:
  GmshSession() : lock_(gmshMutex()) {
    const int signals[] = {SIGINT, SIGTERM, SIGSEGV, SIGFPE, SIGABRT};
    std::vector<void (*)(int)> saved;
    for (int s : signals) saved.push_back(std::signal(s, SIG_DFL));
    gmsh::initialize(0, nullptr, false);
    for (std::size_t i = 0; i < saved.size(); ++i) std::signal(signals[i], saved[i]);
    gmsh::option::setNumber("General.Terminal", 0);
    gmsh::option::setNumber("General.AbortOnError", 2);
    gmsh::option::setNumber("General.NumThreads", 1);
    gmsh::logger::start();
  }
  ~GmshSession() {
    try {
      gmsh::logger::stop();
      gmsh::finalize();
    } catch (...) {
    }
  }
  GmshSession(const GmshSession&) = delete;
  GmshSession& operator=(const GmshSession&) = delete;

 private:
  std::lock_guard<std::mutex> lock_;
};

// gmsh reports failures by throwing strings or other non-standard objects.
template <class F>
auto withGmsh(const char* what, F&& f) {
  try {
    return f();
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("gmsh (") + what + "): " + e.what());
  } catch (...) {
    std::string last;
    try {
      gmsh::logger::getLastError(last);
    } catch (...) {
    }
    throw std::runtime_error(std::string("gmsh (") + what + ") failed" + (last.empty() ? "" : ": " + last));
  }
}

using Face = std::array<int, 3>;
Face sortedFace(int a, int b, int c) {
  Face f{a, b, c};
  std::sort(f.begin(), f.end());
  return f;
}
struct FaceHash {
  std::size_t operator()(const Face& f) const {
    return (static_cast<std::size_t>(f[0]) * 73856093u) ^ (static_cast<std::size_t>(f[1]) * 19349663u) ^
           (static_cast<std::size_t>(f[2]) * 83492791u);
  }
};

constexpr int kTetFaces[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};

// Faces of `tets` that belong to one tetrahedron only, oriented away from it, with the
// index of that tetrahedron, in a deterministic order.
std::vector<std::pair<Face, int>> outerFaces(const std::vector<Vec3>& p,
                                             const std::vector<std::array<int, 4>>& tets) {
  std::unordered_map<Face, std::pair<int, int>, FaceHash> count;  // -> (uses, tet*4+face)
  count.reserve(tets.size() * 4);
  for (std::size_t t = 0; t < tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const auto& c = tets[t];
      auto& e = count[sortedFace(c[kTetFaces[f][0]], c[kTetFaces[f][1]], c[kTetFaces[f][2]])];
      ++e.first;
      e.second = static_cast<int>(4 * t + f);
    }
  std::vector<std::pair<Face, int>> out;
  for (const auto& [key, e] : count) {
    if (e.first != 1) continue;
    const auto& c = tets[e.second / 4];
    const int f = e.second % 4;
    Face face{c[kTetFaces[f][0]], c[kTetFaces[f][1]], c[kTetFaces[f][2]]};
    const Vec3 n = (p[face[1]] - p[face[0]]).cross(p[face[2]] - p[face[0]]);
    if (n.dot(p[c[f]] - p[face[0]]) > 0) std::swap(face[1], face[2]);
    out.push_back({face, e.second / 4});
  }
  std::sort(out.begin(), out.end());
  return out;
}

double signedVolume(const std::vector<Vec3>& p, const std::array<int, 4>& c) {
  return (p[c[1]] - p[c[0]]).cross(p[c[2]] - p[c[0]]).dot(p[c[3]] - p[c[0]]) / 6.0;
}

TetMesh domainMesh(const VesselMesh& m, const std::vector<std::array<int, 4>>& cells,
                   const std::vector<int>* regions, int domain) {
  std::vector<int> boundary_bits(m.points.size(), 0);
  for (std::size_t f = 0; f < m.boundary.size(); ++f)
    for (int v : m.boundary[f]) boundary_bits[v] |= 1 << m.boundary_tag[f];
  TetMesh out;
  std::vector<int> local(m.points.size(), -1);
  DataArray node_id{1, {}, true}, boundary{1, {}, true}, region{1, {}, true}, dom{1, {}, true};
  for (std::size_t t = 0; t < cells.size(); ++t) {
    auto c = cells[t];
    for (int& v : c) {
      if (local[v] < 0) {
        local[v] = static_cast<int>(out.points.size());
        out.points.push_back(m.points[v]);
        node_id.values.push_back(v);
        boundary.values.push_back(boundary_bits[v]);
      }
      v = local[v];
    }
    out.cells.push_back(c);
    region.values.push_back(regions ? (*regions)[t] : 0);
    dom.values.push_back(domain);
  }
  out.point_data["node_id"] = std::move(node_id);
  out.point_data["boundary"] = std::move(boundary);
  out.cell_data["region"] = std::move(region);
  out.cell_data["domain"] = std::move(dom);
  return out;
}

}  // namespace

constexpr int kMshWallTag = 100000;

const char* boundaryName(int tag) {
  switch (tag) {
    case kInlet: return "inlet";
    case kOutlet: return "outlet";
    case kInterface: return "interface";
    case kOuterWall: return "outer_wall";
    case kInletRing: return "inlet_ring";
    case kOutletRing: return "outlet_ring";
    default: return "unknown";
  }
}

void VolumeMeshOptions::validate() const {
  if (!(wall_thickness_mm > 0) || !std::isfinite(wall_thickness_mm))
    throw InvalidOption("wall_thickness_mm", "must be a positive thickness in mm");
  if (layers < 1 || layers > 100) throw InvalidOption("layers", "must be between 1 and 100");
  if (region_bounds_mm.empty() && regions < 1) throw InvalidOption("regions", "must be >= 1");
  for (std::size_t i = 1; i < region_bounds_mm.size(); ++i)
    if (!(region_bounds_mm[i] > region_bounds_mm[i - 1]))
      throw InvalidOption("region_bounds_mm", "must increase");
  if (!(size_min_mm > 0)) throw InvalidOption("size_min_mm", "must be > 0 mm");
  if (!(size_max_mm >= size_min_mm)) throw InvalidOption("size_max_mm", "must be >= size_min_mm");
  if (!(size_growth >= 0)) throw InvalidOption("size_growth", "must be >= 0");
}

MeshQuality assessQuality(const std::vector<Vec3>& p, const std::vector<std::array<int, 4>>& tets) {
  MeshQuality q;
  q.tetrahedra = tets.size();
  q.min_dihedral_deg = tets.empty() ? 0.0 : 180.0;
  for (const auto& c : tets) {  // sequential: the volume sum stays bit-identical
    const double v = signedVolume(p, c);
    q.volume_mm3 += v;
    if (v <= 0) ++q.negative_jacobians;
    Vec3 n[4];
    double area = 0;
    for (int f = 0; f < 4; ++f) {
      const Vec3 &a = p[c[kTetFaces[f][0]]], &b = p[c[kTetFaces[f][1]]], &d = p[c[kTetFaces[f][2]]];
      n[f] = (b - a).cross(d - a);
      area += 0.5 * n[f].norm();
      n[f].normalize();
    }
    for (int f = 0; f < 4; ++f)
      for (int g = f + 1; g < 4; ++g) {
        const double angle = 180.0 - std::acos(std::clamp(n[f].dot(n[g]), -1.0, 1.0)) * 180.0 / M_PI;
        q.min_dihedral_deg = std::min(q.min_dihedral_deg, angle);
      }
    double longest = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) longest = std::max(longest, (p[c[i]] - p[c[j]]).norm());
    const double inradius = 3.0 * std::abs(v) / area;
    q.max_aspect_ratio = std::max(q.max_aspect_ratio, inradius > 0 ? longest / (2.0 * std::sqrt(6.0) * inradius)
                                                                   : std::numeric_limits<double>::infinity());
  }
  return q;
}

TetMesh VesselMesh::fluidMesh() const { return domainMesh(*this, fluid, nullptr, 1); }
TetMesh VesselMesh::wallMesh() const { return domainMesh(*this, wall, &wall_region, 2); }

TriangleMesh VesselMesh::boundaryMesh() const {
  TriangleMesh out;
  std::vector<int> local(points.size(), -1);
  DataArray node_id{1, {}, true}, tag{1, {}, true}, region{1, {}, true};
  for (std::size_t f = 0; f < boundary.size(); ++f) {
    auto c = boundary[f];
    for (int& v : c) {
      if (local[v] < 0) {
        local[v] = static_cast<int>(out.points.size());
        out.points.push_back(points[v]);
        node_id.values.push_back(v);
      }
      v = local[v];
    }
    out.cells.push_back(c);
    tag.values.push_back(boundary_tag[f]);
    region.values.push_back(boundary_region[f]);
  }
  out.point_data["node_id"] = std::move(node_id);
  out.cell_data["boundary"] = std::move(tag);
  out.cell_data["region"] = std::move(region);
  return out;
}

VesselMesh meshVessel(const PreparedSurface& prepared, const VolumeMeshOptions& options,
                      VolumeMeshSummary* summary, const ProgressCallback& progress,
                      const std::string& subject) {
  options.validate();
  const auto start_time = std::chrono::steady_clock::now();
  const TriangleMesh& surface = prepared.surface;
  const double h = options.wall_thickness_mm;
  if (const auto limit = extrusionLimit(surface); h >= limit.radius_mm)
    throw InvalidInput(subject, fmt::format("a wall of {:.3f} mm is thicker than the local radius "
                                              "of curvature ({:.3f} mm) at {}: the extruded normals "
                                              "would cross",
                                              h, limit.radius_mm, at(surface.points[limit.vertex])));
  const SurfaceDistance distance(surface);
  reportProgress(progress, 0.0, "meshing");

  GmshSession session;
  VesselMesh mesh;
  std::vector<std::array<int, 4>> fluid_tets, wall_tets;  // gmsh node tags
  std::unordered_map<Face, int, FaceHash> face_entity;    // gmsh triangle -> surface entity
  std::set<int> sources, tops, laterals, caps;
  std::vector<std::size_t> node_tags;
  std::vector<double> node_xyz;
  withGmsh("meshing", [&] {
    gmsh::model::add("vessel");
    const int tube = gmsh::model::addDiscreteEntity(2);
    std::vector<std::size_t> tags(surface.points.size());
    std::iota(tags.begin(), tags.end(), std::size_t{1});
    std::vector<double> xyz;
    for (const auto& p : surface.points) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
    gmsh::model::mesh::addNodes(2, tube, tags, xyz);
    std::vector<std::size_t> tri;
    for (const auto& c : surface.cells)
      for (int v : c) tri.push_back(static_cast<std::size_t>(v) + 1);
    gmsh::model::mesh::addElementsByType(tube, 2, {}, tri);
    // Angle π: no split by angle; this creates the boundary curves and exports the discrete
    // entities to the built-in kernel, which extrusion and plane caps need.
    gmsh::model::mesh::classifySurfaces(M_PI, true, false, M_PI, true);
    gmsh::vectorpair source_tags, boundary;
    gmsh::model::getEntities(source_tags, 2);
    for (const auto& [d, t] : source_tags) sources.insert(t);
    gmsh::model::getBoundary(source_tags, boundary, true, false, false);

    gmsh::option::setNumber("Geometry.ExtrudeReturnLateralEntities", 1);
    std::vector<double> heights;
    for (int k = 1; k <= options.layers; ++k) heights.push_back(h * k / options.layers);
    // Our own normals: gmsh's, averaged over one-sided fans at the open ends, tilt
    // axially there, which would make the end rings conical and the wall thinner.
    std::vector<Vec3> normals = vertexNormals(surface);
    for (const auto* loop : {&prepared.inlet_loop, &prepared.outlet_loop}) {
      const Vec3& axis = loop == &prepared.inlet_loop ? prepared.inlet.normal : prepared.outlet.normal;
      for (int v : *loop) normals[v] = (normals[v] - normals[v].dot(axis) * axis).normalized();
    }
    std::vector<std::vector<double>> normal_data;
    for (const auto& n : normals) normal_data.push_back({n.x(), n.y(), n.z()});
    const int normal_view = gmsh::view::add("normals");
    gmsh::view::addModelData(normal_view, 0, "vessel", "NodeData", tags, normal_data, 0.0, 3);
    gmsh::vectorpair extruded;
    gmsh::model::geo::extrudeBoundaryLayer(source_tags, extruded, std::vector<int>(options.layers, 1),
                                           heights, false, false, gmsh::view::getIndex(normal_view));
    std::vector<int> wall_volumes;
    for (std::size_t i = 0; i < extruded.size(); ++i) {
      const auto [d, t] = extruded[i];
      if (d == 3) {
        wall_volumes.push_back(t);
        if (i > 0 && extruded[i - 1].first == 2) tops.insert(extruded[i - 1].second);
      }
    }
    for (const auto& [d, t] : extruded)
      if (d == 2 && !tops.count(t)) laterals.insert(t);

    std::vector<int> curves, loops;
    for (const auto& [d, t] : boundary) curves.push_back(std::abs(t));
    gmsh::model::geo::addCurveLoops(curves, loops);
    std::vector<int> shell(sources.begin(), sources.end());
    for (int loop : loops) {
      const int cap = gmsh::model::geo::addPlaneSurface({loop});
      caps.insert(cap);
      shell.push_back(cap);
    }
    if (caps.size() != 2)
      throw InvalidInput(subject, fmt::format("expected 2 open ends to cap, gmsh found {}", caps.size()));
    const int fluid_volume = gmsh::model::geo::addVolume({gmsh::model::geo::addSurfaceLoop(shell)});
    gmsh::model::geo::synchronize();

    gmsh::option::setNumber("Mesh.MeshSizeMin", options.size_min_mm);
    gmsh::option::setNumber("Mesh.MeshSizeMax", options.size_max_mm);
    gmsh::option::setNumber("Mesh.MeshSizeExtendFromBoundary", 0);
    gmsh::option::setNumber("Mesh.MeshSizeFromPoints", 0);
    gmsh::option::setNumber("Mesh.MeshSizeFromCurvature", 0);
    gmsh::option::setNumber("Mesh.Algorithm", 6);
    gmsh::option::setNumber("Mesh.Algorithm3D", 1);
    gmsh::option::setNumber("Mesh.Optimize", options.optimize ? 1 : 0);
    const double smin = options.size_min_mm, smax = options.size_max_mm, growth = options.size_growth;
    gmsh::model::mesh::setSizeCallback([&](int, int, double x, double y, double z) {
      return std::clamp(smin + growth * distance(Vec3(x, y, z)), smin, smax);
    });
    gmsh::model::mesh::generate(3);
    gmsh::model::mesh::removeSizeCallback();
    reportProgress(progress, 0.8, "meshing");

    std::vector<int> types;
    gmsh::model::mesh::getElementTypes(types, 3);
    for (int t : types)
      if (t != 4) throw std::runtime_error("gmsh produced non-tetrahedral volume elements (type " + std::to_string(t) + ")");
    auto collect = [](int volume, std::vector<std::array<int, 4>>& out) {
      std::vector<std::size_t> etags, enodes;
      gmsh::model::mesh::getElementsByType(4, etags, enodes, volume);
      for (std::size_t i = 0; i + 3 < enodes.size(); i += 4)
        out.push_back({static_cast<int>(enodes[i]), static_cast<int>(enodes[i + 1]),
                       static_cast<int>(enodes[i + 2]), static_cast<int>(enodes[i + 3])});
    };
    collect(fluid_volume, fluid_tets);
    for (int v : wall_volumes) collect(v, wall_tets);
    gmsh::vectorpair surfaces;
    gmsh::model::getEntities(surfaces, 2);
    for (const auto& [d, t] : surfaces) {
      std::vector<std::size_t> etags, enodes;
      gmsh::model::mesh::getElementsByType(2, etags, enodes, t);
      for (std::size_t i = 0; i + 2 < enodes.size(); i += 3)
        face_entity[sortedFace(static_cast<int>(enodes[i]), static_cast<int>(enodes[i + 1]),
                               static_cast<int>(enodes[i + 2]))] = t;
    }
    std::vector<double> param;
    gmsh::model::mesh::getNodes(node_tags, node_xyz, param, -1, -1, true, false);
  });

  // Compact node numbering in gmsh tag order: the surface nodes come first, unchanged.
  std::size_t max_tag = 0;
  for (auto t : node_tags) max_tag = std::max(max_tag, t);
  std::vector<Vec3> by_tag(max_tag + 1, Vec3::Zero());
  for (std::size_t i = 0; i < node_tags.size(); ++i)
    by_tag[node_tags[i]] = Vec3(node_xyz[3 * i], node_xyz[3 * i + 1], node_xyz[3 * i + 2]);
  std::vector<int> index(max_tag + 1, -1);
  std::vector<char> in_fluid(max_tag + 1, 0), in_wall(max_tag + 1, 0);
  for (const auto& c : fluid_tets)
    for (int v : c) in_fluid[v] = 1;
  for (const auto& c : wall_tets)
    for (int v : c) in_wall[v] = 1;
  for (std::size_t t = 1; t <= max_tag; ++t)
    if (in_fluid[t] || in_wall[t]) {
      index[t] = static_cast<int>(mesh.points.size());
      mesh.points.push_back(by_tag[t]);
      if (in_fluid[t] && in_wall[t]) mesh.interface_nodes.push_back(index[t]);
    }
  auto renumber = [&](std::vector<std::array<int, 4>>& tets) {
    for (auto& c : tets)
      for (int& v : c) v = index[v];
  };
  std::unordered_map<Face, int, FaceHash> entity_of;
  for (const auto& [f, e] : face_entity) entity_of[sortedFace(index[f[0]], index[f[1]], index[f[2]])] = e;
  renumber(fluid_tets);
  renumber(wall_tets);
  mesh.fluid = std::move(fluid_tets);
  mesh.wall = std::move(wall_tets);

  // Regions by arc length of the element centroid.
  const Centreline& line = prepared.centreline;
  if (options.region_bounds_mm.empty()) {
    mesh.regions = options.regions;
    for (int k = 0; k <= options.regions; ++k)
      mesh.region_bounds_mm.push_back(prepared.inlet_arc_length_mm +
                                      (prepared.outlet_arc_length_mm - prepared.inlet_arc_length_mm) * k /
                                          options.regions);
  } else {
    mesh.regions = static_cast<int>(options.region_bounds_mm.size()) + 1;
    mesh.region_bounds_mm.push_back(prepared.inlet_arc_length_mm);
    for (double b : options.region_bounds_mm) {
      if (!(b > mesh.region_bounds_mm.back() && b < prepared.outlet_arc_length_mm))
        throw InvalidOption("region_bounds_mm", fmt::format("{:.2f} mm is not between the inlet ({:.2f} mm) "
                                                            "and the outlet ({:.2f} mm) in increasing order",
                                                            b, prepared.inlet_arc_length_mm,
                                                            prepared.outlet_arc_length_mm));
      mesh.region_bounds_mm.push_back(b);
    }
    mesh.region_bounds_mm.push_back(prepared.outlet_arc_length_mm);
  }
  mesh.wall_region.resize(mesh.wall.size());
  tbb::parallel_for(std::size_t{0}, mesh.wall.size(), [&](std::size_t t) {
    const auto& c = mesh.wall[t];
    const Vec3 centre = (mesh.points[c[0]] + mesh.points[c[1]] + mesh.points[c[2]] + mesh.points[c[3]]) / 4.0;
    const double s = line.arcLengthOf(centre);
    const auto& b = mesh.region_bounds_mm;
    const int k = static_cast<int>(std::upper_bound(b.begin() + 1, b.end() - 1, s) - (b.begin() + 1));
    mesh.wall_region[t] = 1 + k;
  });

  // Boundary faces, tagged by the gmsh entity they were meshed on.
  auto endOf = [&](const Face& f) {
    const Vec3 c = (mesh.points[f[0]] + mesh.points[f[1]] + mesh.points[f[2]]) / 3.0;
    return std::abs(prepared.inlet.signedDistance(c)) < std::abs(prepared.outlet.signedDistance(c));
  };
  auto entityOf = [&](const Face& f) {
    auto it = entity_of.find(sortedFace(f[0], f[1], f[2]));
    if (it == entity_of.end()) throw std::runtime_error("a boundary face of the volume mesh is on no gmsh surface");
    return it->second;
  };
  for (const auto& [f, t] : outerFaces(mesh.points, mesh.fluid)) {
    (void)t;
    const int e = entityOf(f);
    int tag = 0;
    if (caps.count(e)) tag = endOf(f) ? kInlet : kOutlet;
    else if (sources.count(e)) tag = kInterface;
    else throw std::runtime_error("a fluid boundary face lies on an unexpected gmsh surface");
    mesh.boundary.push_back(f);
    mesh.boundary_tag.push_back(tag);
    mesh.boundary_region.push_back(0);
  }
  std::unordered_map<Face, int, FaceHash> interface_face;
  for (std::size_t i = 0; i < mesh.boundary.size(); ++i)
    if (mesh.boundary_tag[i] == kInterface)
      interface_face[sortedFace(mesh.boundary[i][0], mesh.boundary[i][1], mesh.boundary[i][2])] = static_cast<int>(i);
  for (const auto& [f, t] : outerFaces(mesh.points, mesh.wall)) {
    const int e = entityOf(f);
    if (sources.count(e)) {
      auto it = interface_face.find(sortedFace(f[0], f[1], f[2]));
      if (it == interface_face.end()) throw std::runtime_error("wall and fluid do not conform on the interface");
      mesh.boundary_region[it->second] = mesh.wall_region[t];
      continue;
    }
    int tag = 0;
    if (tops.count(e)) tag = kOuterWall;
    else if (laterals.count(e)) tag = endOf(f) ? kInletRing : kOutletRing;
    else throw std::runtime_error("a wall boundary face lies on an unexpected gmsh surface");
    mesh.boundary.push_back(f);
    mesh.boundary_tag.push_back(tag);
    mesh.boundary_region.push_back(mesh.wall_region[t]);
  }

  VolumeMeshSummary s;
  s.fluid = assessQuality(mesh.points, mesh.fluid);
  s.wall = assessQuality(mesh.points, mesh.wall);
  if (s.fluid.negative_jacobians > 0)
    throw std::runtime_error(fmt::format("gmsh produced {} inverted fluid elements", s.fluid.negative_jacobians));
  if (s.wall.negative_jacobians > 0) {
    Vec3 where = Vec3::Zero();
    for (const auto& c : mesh.wall)
      if (signedVolume(mesh.points, c) <= 0) {
        where = mesh.points[c[0]];
        break;
      }
    throw InvalidInput(subject, fmt::format("the wall extrusion inverts {} elements, the first near {}: "
                                              "the wall is too thick for the surface curvature there",
                                              s.wall.negative_jacobians, at(where)));
  }
  s.interface_nodes = mesh.interface_nodes.size();
  s.surface_nodes = surface.points.size();
  std::set<int> outer;
  for (std::size_t i = 0; i < mesh.boundary.size(); ++i)
    if (mesh.boundary_tag[i] == kOuterWall) outer.insert(mesh.boundary[i].begin(), mesh.boundary[i].end());
  std::vector<int> outer_nodes(outer.begin(), outer.end());
  std::vector<double> thickness(outer_nodes.size());
  tbb::parallel_for(std::size_t{0}, outer_nodes.size(),
                    [&](std::size_t i) { thickness[i] = distance(mesh.points[outer_nodes[i]]); });
  if (!thickness.empty()) {
    s.wall_thickness_min_mm = *std::min_element(thickness.begin(), thickness.end());
    s.wall_thickness_max_mm = *std::max_element(thickness.begin(), thickness.end());
    s.wall_thickness_mean_mm = std::accumulate(thickness.begin(), thickness.end(), 0.0) / thickness.size();
  }
  s.region_volume_mm3.assign(mesh.regions, 0.0);
  for (std::size_t t = 0; t < mesh.wall.size(); ++t)
    s.region_volume_mm3[mesh.wall_region[t] - 1] += signedVolume(mesh.points, mesh.wall[t]);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  if (summary) *summary = s;
  reportProgress(progress, 1.0, "meshing");
  return mesh;
}

void writeMsh(const std::filesystem::path& path, const VesselMesh& mesh) {
  writeAtomically(path, [&](const std::filesystem::path& tmp) {
    GmshSession session;
    withGmsh("writing MSH", [&] {
      gmsh::model::add("vessel");
      gmsh::model::addDiscreteEntity(3, 1);
      for (int k = 1; k <= mesh.regions; ++k) gmsh::model::addDiscreteEntity(3, 1 + k);
      // Each node on the first volume that uses it.
      std::vector<int> owner(mesh.points.size(), 0);
      for (const auto& c : mesh.fluid)
        for (int v : c) owner[v] = 1;
      for (std::size_t t = 0; t < mesh.wall.size(); ++t)
        for (int v : mesh.wall[t])
          if (!owner[v]) owner[v] = 1 + mesh.wall_region[t];
      std::map<int, std::pair<std::vector<std::size_t>, std::vector<double>>> nodes;
      for (std::size_t v = 0; v < mesh.points.size(); ++v) {
        auto& [tags, xyz] = nodes[owner[v]];
        tags.push_back(v + 1);
        xyz.insert(xyz.end(), {mesh.points[v].x(), mesh.points[v].y(), mesh.points[v].z()});
      }
      for (const auto& [entity, n] : nodes) gmsh::model::mesh::addNodes(3, entity, n.first, n.second);
      std::size_t next = 1;
      auto addTets = [&](int entity, const std::vector<const std::array<int, 4>*>& tets) {
        std::vector<std::size_t> etags, enodes;
        for (const auto* c : tets) {
          etags.push_back(next++);
          for (int v : *c) enodes.push_back(static_cast<std::size_t>(v) + 1);
        }
        gmsh::model::mesh::addElementsByType(entity, 4, etags, enodes);
      };
      std::vector<const std::array<int, 4>*> fluid;
      for (const auto& c : mesh.fluid) fluid.push_back(&c);
      addTets(1, fluid);
      std::vector<std::vector<const std::array<int, 4>*>> regions(mesh.regions);
      for (std::size_t t = 0; t < mesh.wall.size(); ++t) regions[mesh.wall_region[t] - 1].push_back(&mesh.wall[t]);
      for (int k = 1; k <= mesh.regions; ++k) addTets(1 + k, regions[k - 1]);
      std::vector<int> wall_entities;
      for (int k = 1; k <= mesh.regions; ++k) wall_entities.push_back(1 + k);
      gmsh::model::addPhysicalGroup(3, {1}, 1);
      gmsh::model::setPhysicalName(3, 1, "fluid");
      // Regions before "wall" with a smaller tag: readers that keep one physical tag per
      // element (meshio) then see the region.
      for (int k = 1; k <= mesh.regions; ++k) {
        gmsh::model::addPhysicalGroup(3, {1 + k}, 100 + k);
        gmsh::model::setPhysicalName(3, 100 + k, "wall_region_" + std::to_string(k));
      }
      gmsh::model::addPhysicalGroup(3, wall_entities, kMshWallTag);
      gmsh::model::setPhysicalName(3, kMshWallTag, "wall");
      for (int tag = kInlet; tag <= kOutletRing; ++tag) {
        std::vector<std::size_t> etags, enodes;
        for (std::size_t f = 0; f < mesh.boundary.size(); ++f)
          if (mesh.boundary_tag[f] == tag) {
            etags.push_back(next++);
            for (int v : mesh.boundary[f]) enodes.push_back(static_cast<std::size_t>(v) + 1);
          }
        if (etags.empty()) continue;
        gmsh::model::addDiscreteEntity(2, tag);
        gmsh::model::mesh::addElementsByType(tag, 2, etags, enodes);
        gmsh::model::addPhysicalGroup(2, {tag}, tag);
        gmsh::model::setPhysicalName(2, tag, boundaryName(tag));
      }
      gmsh::option::setNumber("Mesh.MshFileVersion", 4.1);
      gmsh::option::setNumber("Mesh.Binary", 0);
      gmsh::option::setNumber("Mesh.SaveAll", 0);
      gmsh::write(tmp.string());
    });
  });
}

void writeVesselMeshH5(const std::filesystem::path& path, const VesselMesh& mesh, const Centreline& centreline) {
  writeAtomically(path, [&](const std::filesystem::path& tmp) {
    H5File file(tmp, H5File::Mode::Create);
    std::vector<double> xyz;
    for (const auto& p : mesh.points) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
    file.write("points", {mesh.points.size(), 3}, xyz.data());
    auto ints = [&](const std::string& name, const auto& rows, std::size_t width) {
      std::vector<std::int32_t> v;
      for (const auto& r : rows) {
        if constexpr (std::is_integral_v<std::decay_t<decltype(r)>>) v.push_back(r);
        else v.insert(v.end(), r.begin(), r.end());
      }
      std::vector<std::size_t> shape{rows.size()};
      if (width > 1) shape.push_back(width);
      file.write(name, shape, v.data());
    };
    ints("fluid/tetrahedra", mesh.fluid, 4);
    ints("wall/tetrahedra", mesh.wall, 4);
    ints("wall/region", mesh.wall_region, 1);
    ints("boundary/triangles", mesh.boundary, 3);
    ints("boundary/tag", mesh.boundary_tag, 1);
    ints("boundary/region", mesh.boundary_region, 1);
    ints("interface/nodes", mesh.interface_nodes, 1);
    file.write("wall/region_bounds_mm", {mesh.region_bounds_mm.size()}, mesh.region_bounds_mm.data());
    std::vector<double> cl;
    for (const auto& p : centreline.points) cl.insert(cl.end(), {p.x(), p.y(), p.z()});
    file.write("centreline/points", {centreline.points.size(), 3}, cl.data());
    file.write("centreline/arc_length_mm", {centreline.arc_length_mm.size()}, centreline.arc_length_mm.data());
    file.setAttribute("regions", static_cast<double>(mesh.regions));
    file.setAttribute("units", "mm, LPS");
    file.setAttribute("boundary_tags", "1 inlet, 2 outlet, 3 interface, 4 outer_wall, 5 inlet_ring, 6 outlet_ring");
  });
}

}  // namespace arteria
