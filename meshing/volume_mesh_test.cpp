#include "meshing/volume_mesh.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <fstream>
#include <set>

#include "core/error.hpp"
#include "meshing/test_shapes.hpp"

namespace arteria {
namespace {

using testing::makeVessel;

constexpr double kRadius = 6.0, kLength = 24.0;

struct Meshed {
  PreparedSurface surface;
  VesselMesh mesh;
  VolumeMeshSummary summary;
};

const Meshed& cylinder() {  // default options: h = 1 mm, 2 layers, sizes 1..2 mm
  static const Meshed m = [] {
    Meshed r;
    r.surface = prepareVesselSurface(makeVessel(kRadius, kLength, 128, 48), {});
    VolumeMeshOptions o;
    o.regions = 4;
    r.mesh = meshVessel(r.surface, o, &r.summary);
    return r;
  }();
  return m;
}

TEST(MeshVessel, CylinderVolumesMatchTheAnalyticOnes) {
  const auto& m = cylinder();
  const double fluid = M_PI * kRadius * kRadius * kLength;
  const double wall = M_PI * ((kRadius + 1) * (kRadius + 1) - kRadius * kRadius) * kLength;
  EXPECT_NEAR(m.summary.fluid.volume_mm3, fluid, 0.01 * fluid);
  EXPECT_NEAR(m.summary.wall.volume_mm3, wall, 0.01 * wall);
  EXPECT_EQ(m.summary.fluid.negative_jacobians, 0u);
  EXPECT_EQ(m.summary.wall.negative_jacobians, 0u);
  EXPECT_GT(m.summary.fluid.min_dihedral_deg, 5.0);
  EXPECT_GT(m.summary.wall.min_dihedral_deg, 5.0);
  EXPECT_EQ(m.summary.wall.tetrahedra, 2u * 3u * m.surface.surface.cells.size());
}

TEST(MeshVessel, FluidAndWallShareTheInterfaceNodesExactly) {
  const auto& m = cylinder();
  EXPECT_EQ(m.summary.interface_nodes, m.surface.surface.points.size());
  const TetMesh fluid = m.mesh.fluidMesh(), wall = m.mesh.wallMesh();
  std::map<int, Vec3> fluid_nodes;
  for (std::size_t i = 0; i < fluid.points.size(); ++i)
    fluid_nodes[static_cast<int>(fluid.point_data.at("node_id").values[i])] = fluid.points[i];
  std::size_t shared = 0;
  for (std::size_t i = 0; i < wall.points.size(); ++i) {
    auto it = fluid_nodes.find(static_cast<int>(wall.point_data.at("node_id").values[i]));
    if (it == fluid_nodes.end()) continue;
    ++shared;
    EXPECT_EQ(it->second, wall.points[i]);  // bit-identical coordinates
  }
  EXPECT_EQ(shared, m.surface.surface.points.size());
  // The interface nodes are the prepared surface nodes, unmoved.
  std::set<std::array<double, 3>> surface;
  for (const auto& p : m.surface.surface.points) surface.insert({p.x(), p.y(), p.z()});
  for (int v : m.mesh.interface_nodes) {
    const Vec3& p = m.mesh.points[v];
    EXPECT_TRUE(surface.count({p.x(), p.y(), p.z()}));
  }
}

TEST(MeshVessel, WallThicknessEqualsTheRequestedOne) {
  const auto& m = cylinder();
  EXPECT_NEAR(m.summary.wall_thickness_min_mm, 1.0, 0.02);
  EXPECT_NEAR(m.summary.wall_thickness_max_mm, 1.0, 0.02);
  std::set<int> outer;
  for (std::size_t f = 0; f < m.mesh.boundary.size(); ++f)
    if (m.mesh.boundary_tag[f] == kOuterWall) outer.insert(m.mesh.boundary[f].begin(), m.mesh.boundary[f].end());
  ASSERT_FALSE(outer.empty());
  for (int v : outer) {
    const Vec3& p = m.mesh.points[v];
    EXPECT_NEAR(std::hypot(p.x(), p.y()), kRadius + 1.0, 0.02);
  }
}

TEST(MeshVessel, RegionsHaveEqualLengthAlongTheAxis) {
  const auto& m = cylinder();
  ASSERT_EQ(m.mesh.regions, 4);
  std::vector<double> lo(4, 1e9), hi(4, -1e9);
  for (std::size_t t = 0; t < m.mesh.wall.size(); ++t) {
    const auto& c = m.mesh.wall[t];
    const double z = (m.mesh.points[c[0]] + m.mesh.points[c[1]] + m.mesh.points[c[2]] + m.mesh.points[c[3]]).z() / 4;
    const int k = m.mesh.wall_region[t] - 1;
    lo[k] = std::min(lo[k], z), hi[k] = std::max(hi[k], z);
  }
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(lo[k], kLength * k / 4, 1.0) << k;
    EXPECT_NEAR(hi[k], kLength * (k + 1) / 4, 1.0) << k;
    EXPECT_NEAR(m.summary.region_volume_mm3[k], m.summary.wall.volume_mm3 / 4, 0.03 * m.summary.wall.volume_mm3 / 4);
  }
}

TEST(MeshVessel, RegionsFromUserBounds) {
  const auto surface = prepareVesselSurface(makeVessel(4, 12, 64, 24), {});
  VolumeMeshOptions o;
  o.region_bounds_mm = {3.0, 9.0};
  o.layers = 1;
  VolumeMeshSummary s;
  const VesselMesh m = meshVessel(surface, o, &s);
  ASSERT_EQ(m.regions, 3);
  EXPECT_EQ(m.region_bounds_mm, (std::vector<double>{surface.inlet_arc_length_mm, 3.0, 9.0,
                                                     surface.outlet_arc_length_mm}));
  const double total = s.wall.volume_mm3;
  EXPECT_NEAR(s.region_volume_mm3[0], total * 3 / 12, 0.03 * total * 3 / 12);
  EXPECT_NEAR(s.region_volume_mm3[1], total * 6 / 12, 0.03 * total * 6 / 12);
  EXPECT_NEAR(s.region_volume_mm3[2], total * 3 / 12, 0.03 * total * 3 / 12);
  EXPECT_EQ(s.wall.tetrahedra, 3u * surface.surface.cells.size());
  o.region_bounds_mm = {3.0, 20.0};
  EXPECT_THROW(meshVessel(surface, o), InvalidOption);
}

TEST(MeshVessel, BoundaryFacesAreTaggedAndClosed) {
  const auto& m = cylinder();
  std::map<int, double> area;
  for (std::size_t f = 0; f < m.mesh.boundary.size(); ++f) {
    const auto& c = m.mesh.boundary[f];
    const Vec3 n = (m.mesh.points[c[1]] - m.mesh.points[c[0]]).cross(m.mesh.points[c[2]] - m.mesh.points[c[0]]);
    area[m.mesh.boundary_tag[f]] += 0.5 * n.norm();
    if (m.mesh.boundary_tag[f] == kInlet) {
      EXPECT_LT(n.z(), 0);  // outward of the fluid
    }
    if (m.mesh.boundary_tag[f] == kOutlet) {
      EXPECT_GT(n.z(), 0);
    }
  }
  const double disc = M_PI * kRadius * kRadius, ring = M_PI * ((kRadius + 1) * (kRadius + 1) - kRadius * kRadius);
  EXPECT_NEAR(area[kInlet], disc, 0.01 * disc);
  EXPECT_NEAR(area[kOutlet], disc, 0.01 * disc);
  EXPECT_NEAR(area[kInletRing], ring, 0.01 * ring);
  EXPECT_NEAR(area[kOutletRing], ring, 0.01 * ring);
  EXPECT_NEAR(area[kOuterWall], 2 * M_PI * (kRadius + 1) * kLength, 0.01 * 2 * M_PI * (kRadius + 1) * kLength);
  EXPECT_NEAR(area[kInterface], 2 * M_PI * kRadius * kLength, 0.01 * 2 * M_PI * kRadius * kLength);
}

TEST(MeshVessel, RejectsAWallThickerThanTheBendAllows) {
  // Inner side of the bend: radius of curvature 7 - 4 = 3 mm.
  const auto bent = prepareVesselSurface(makeVessel(4, 7 * M_PI / 2, 64, 80, 7), {});
  VolumeMeshOptions o;
  o.wall_thickness_mm = 3.5;
  try {
    meshVessel(bent, o);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("thicker than the local radius of curvature"), std::string::npos) << e.what();
  }
}

TEST(MeshVessel, WritesMsh41) {
  const auto& m = cylinder();
  const auto path = std::filesystem::temp_directory_path() / "arteria_meshing_test.msh";
  writeMsh(path, m.mesh);
  std::ifstream in(path);
  std::string line, version;
  std::getline(in, line);
  std::getline(in, version);
  EXPECT_EQ(line, "$MeshFormat");
  EXPECT_EQ(version.substr(0, 3), "4.1");
  std::filesystem::remove(path);
}

TEST(VolumeMeshOptions, Validates) {
  VolumeMeshOptions o;
  o.size_max_mm = 0.5;
  EXPECT_THROW(o.validate(), InvalidOption);
  o = {};
  o.layers = 0;
  EXPECT_THROW(o.validate(), InvalidOption);
}

}  // namespace
}  // namespace arteria
