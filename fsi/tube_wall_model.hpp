// The fast wall model of the filter (../shared/METHOD.md §4 and issue 7): a quasi-static,
// thin-walled, closed-ended tube. Every wall node of the reference surface moves radially
// following dR/R = (1 − ν/2) R dp / (E_k h), E_k = E0 · 2^θ_k, integrated exactly from its
// reference radius R0 (its distance to the axis) at the reference time:
//
//     R = R0 / (1 − (1 − ν/2) R0 δp / (E_k h))      (δR ≈ (1 − ν/2) R0² δp / (E_k h))
//
// with δp the measured pressure at the node's axial position relative to the pressure at
// the reference time, h the wall thickness and k the node's wall region. The integrated
// form makes the law independent of which frame is the reference, as the phantom's is. It is exact for a long straight tube far from its ends, and the model
// whose stiffness the phantom's truth is defined by. It implements assimilation::Model: the
// state is the node positions (3N, LPS mm) followed by θ (K), the observation the signed
// distance (mm) of every node to the segmented surface of the frame.
#pragma once

#include <memory>
#include <vector>

#include "assimilation/model.hpp"
#include "core/mesh.hpp"
#include "distance/mesh_distance.hpp"
#include "fsi/pressure_table.hpp"

namespace arteria::fsi {

// A straight axis: a point on it and a unit direction (LPS mm).
struct Axis {
  Vec3 point = Vec3::Zero();
  Vec3 direction = Vec3::UnitZ();
  double axial(const Vec3& x) const { return (x - point).dot(direction); }
  // Component of x − point normal to the axis.
  Vec3 radial(const Vec3& x) const {
    const Vec3 d = x - point;
    return d - d.dot(direction) * direction;
  }
};

// The best-fit straight axis of a tube-like point cloud: the centroid and the principal
// direction of largest spread (PCA). Direction sign: towards increasing LPS coordinate of
// largest |component|, so that it does not depend on node order.
Axis fitAxis(const std::vector<Vec3>& points_mm);

enum class RadialDirection {
  AxisNormal,     // away from the axis, normal to it (a straight tube)
  SurfaceNormal,  // along the area-weighted vertex normal (gently curved tubes)
};

struct TubeWallOptions {
  double wall_thickness_mm = 1.0;  // h
  double poisson = 0.45;           // ν (silicone, as in the seed)
  double e0_pa = 1.0e6;            // E0 (Pa): E_k = E0 · 2^θ_k
  RadialDirection direction = RadialDirection::AxisNormal;
  double reference_time_s = 0.0;   // the surface is the wall at this time (δp = 0)
  // > 0: data and pressures are periodic with this period (s), so an estimation can run
  // several cycles over one cycle of images.
  double period_s = 0.0;
  // Name used in error messages.
  std::string subject = "wall model";

  std::string validate() const;
};

// Shared, read-only data of all particles: the reference wall, its regions, the pressures
// and the segmented surfaces with their distance fields (built once).
// The region label of a node that belongs to no region: it stays on the reference wall and
// is not observed (zero weight). For nodes whose stiffness is none of the regions', e.g. the
// transition between a strapped and a bare region, which would otherwise bias the estimate
// of the region they are put in.
inline constexpr int kNoRegion = -1;

struct TubeWallData {
  TriangleMesh reference;            // wall nodes at the reference time, LPS mm
  std::vector<int> vertex_region;    // region 0..K−1 of every node, or kNoRegion
  int regions = 0;                   // K
  Axis axis;
  PressureTable pressure;
  SurfaceSeries surfaces;            // observed surfaces (same or other topology)
  std::vector<std::shared_ptr<const SignedDistanceField>> fields;  // one per frame
  Eigen::VectorXd lumped_area_mm2;   // M_Σ (lumped) of the reference wall, per node; 0 at kNoRegion
  TubeWallOptions options;
};

// Builds the shared data: validates sizes (a region with no nodes is InvalidInput, surfaces
// and pressures must overlap in time), fits the axis if `axis` is null, and indexes every
// surface for signed distances.
std::shared_ptr<const TubeWallData> makeTubeWallData(TriangleMesh reference,
                                                     std::vector<int> vertex_region, int regions,
                                                     PressureTable pressure,
                                                     SurfaceSeries surfaces,
                                                     const TubeWallOptions& options,
                                                     const Axis* axis = nullptr);

// The wall at `time_s` (a frame's time) as the whole series sees it: per node, 1/r over the
// frames (r its distance to `axis`) fitted by least squares as a straight line in the
// pressure at the node's axial position, evaluated at the pressure at `time_s`; placed at
// the node's mean axial position along its mean radial direction. The thin-wall law makes
// 1/R linear in p whatever E is (1/R = 1/R0 − c δp / E), so for a wall that follows it this
// is exactly that frame's wall, while a segmentation error of one frame is averaged with
// the others'. Why: the model moves from its reference surface, so an error there shifts
// every δR it predicts; one frame's error (±0.02 mm per region at SNR 20,
// docs/segmentation.md) put E 5–13% off (docs/wall_model.md).
TriangleMesh fittedReferenceWall(const SurfaceSeries& surfaces, const PressureTable& pressure,
                                 const Axis& axis, double time_s);

// Regions by equal axial extent: K slabs between the smallest and largest axial coordinate
// of the nodes.
std::vector<int> regionsByAxialExtent(const std::vector<Vec3>& points_mm, const Axis& axis,
                                      int regions);

class TubeWallModel final : public assimilation::Model {
 public:
  // θ0: initial parameters (size K). `gamma`: W⁻¹ = γ M_Σ (dimensionless factor on mm²).
  TubeWallModel(std::shared_ptr<const TubeWallData> data, Eigen::VectorXd theta0, double gamma);

  std::size_t stateSize() const override { return 3 * nodes() + data_->regions; }
  std::size_t parameterCount() const override { return data_->regions; }
  double time() const override { return time_; }
  void getState(std::span<double> x) const override;
  void setState(std::span<const double> x, double time) override;
  void advanceTo(double time) override;
  std::size_t observationSize(double) const override { return nodes(); }
  void observe(std::span<double> z) const override;
  bool hasData(double time) const override;
  std::shared_ptr<const assimilation::ObservationWeight> weight(double time) const override;

  // Node positions for parameters θ at time t (s): the model's forward map.
  std::vector<Vec3> positions(const Eigen::VectorXd& theta, double time) const;
  std::size_t nodes() const { return data_->reference.points.size(); }
  const Eigen::VectorXd& theta() const { return theta_; }

 private:
  // Index of the frame observed at `time`, or -1.
  int frameAt(double time) const;
  double phase(double time) const;

  std::shared_ptr<const TubeWallData> data_;
  std::vector<Vec3> direction_;  // unit radial direction per node
  std::vector<double> radius_;   // R per node, mm
  std::vector<PressureTable::AxialWeights> probe_weights_;  // per node
  std::vector<double> reference_pressure_;  // mmHg at the reference time, per node
  std::vector<Vec3> position_;
  Eigen::VectorXd theta_;
  double time_;
  std::shared_ptr<const assimilation::DiagonalWeight> weight_;
};

}  // namespace arteria::fsi
