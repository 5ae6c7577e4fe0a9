// Synthetic cine MR of the tube phantom: bright lumen and bath, dark wall (and collar and
// strap layers), air outside the bath; partial volume by supersampling each voxel over
// its in-plane pixel and its slice thickness; lumen signal modulated by the local flow;
// a smooth multiplicative bias field; Rician noise. Deterministic: noise comes from
// counter-seeded streams per (frame, slice), so results do not depend on thread count.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <vector>

#include "core/image.hpp"
#include "core/progress.hpp"
#include "phantom/tube_model.hpp"

namespace arteria::phantom {

struct MrImageOptions {
  // Grid: centred on the tube (midpoint of its centreline's extent), axis k along the
  // tube axis before rotation. i, j, k are LPS x, y, z rotated by rotation_deg (about x,
  // then y, then z, degrees): non-zero angles give an oblique acquisition.
  std::array<int, 3> size{48, 48, 32};
  Vec3 spacing_mm{1.5, 1.5, 3.0};   // voxel centre spacing (k: slice spacing)
  double slice_thickness_mm = 0.0;  // excitation thickness; 0 = spacing along k
  Vec3 rotation_deg = Vec3::Zero();
  // Shift of the grid from that centred placement (LPS mm): where the vessel falls within its
  // voxels. Centred, the two sides of a straight tube see the same sub-voxel phase.
  Vec3 shift_mm = Vec3::Zero();
  int frames = 16;
  double frame_interval_s = 0.0;    // 0 = period / frames (one cycle); frame f at f * dt
  int in_plane_supersampling = 4;   // n x n samples per pixel
  double through_plane_step_mm = 0.5;  // sample spacing across the slice thickness

  // Signal levels (arbitrary units; the noise sigma is lumen / snr).
  double lumen = 1.0, bath = 0.8, wall = 0.1, layer = 0.05, air = 0.0;
  double flow_contrast = 0.2;       // lumen x (1 + flow_contrast * flowPhase(s, t))
  double bath_radius_mm = 30.0;     // the case: fluid within this distance of the axis
  double bias_amplitude = 0.1;      // bias = 1 + A q(x), q a linear ramp in [-1, 1]
  Vec3 bias_direction{1.0, 0.5, 0.25};  // LPS direction of the ramp (normalised)
  double snr = 20.0;                // lumen / sigma; 0 = no noise
};

// Empty if usable, else "image.<key>: problem". Needs the model to check that the bath
// holds the dilated tube.
std::string validate(const MrImageOptions& options, const TubeModel& model);

ImageGeometry imageGeometry(const TubeModel& model, const MrImageOptions& options);
std::vector<double> frameTimes(const TubeModel& model, const MrImageOptions& options);
double sliceThickness_mm(const MrImageOptions& options);
double noiseSigma(const MrImageOptions& options);  // 0 without noise

// The bias field b(x) = 1 + A (x - c) . u / rho: c the grid centre, u the unit direction,
// rho = max |(x - c) . u| over the voxel centres, so b spans exactly [1 - A, 1 + A].
struct BiasField {
  Vec3 centre_mm = Vec3::Zero();
  Vec3 direction = Vec3::UnitX();
  double half_range_mm = 1.0;  // rho
  double amplitude = 0.0;
  double operator()(const Vec3& x) const {
    return 1.0 + amplitude * (x - centre_mm).dot(direction) / half_range_mm;
  }
};
BiasField biasField(const ImageGeometry& grid, const MrImageOptions& options);

// Noise-free, bias-free signal at one LPS point and time: the point's own tissue.
double tissueSignal(const TubeModel& model, const MrImageOptions& options, const Vec3& point_mm,
                    double t_s);
// The same seen through a sub-sample cell with edge vectors `cell` (mm), as the renderer's
// sub-samples are: each radial interface is box-filtered over the cell's extent along the
// radius.
double tissueSignal(const TubeModel& model, const MrImageOptions& options, const Vec3& point_mm,
                    double t_s, const std::array<Vec3, 3>& cell);

// The 4D cine series. Throws InvalidOption if validate() fails.
ImageSeries renderCine(const TubeModel& model, const MrImageOptions& options, std::uint64_t seed,
                       const ProgressCallback& progress = {});

// Reproducible random numbers: std::mt19937_64's output sequence is fixed by the
// standard, and the conversions below are ours (std::normal_distribution is not
// portable across standard libraries).
class Random {
 public:
  // An independent stream per (seed, domain, index): e.g. domain 1 = image noise,
  // index = frame * slices + slice.
  Random(std::uint64_t seed, std::uint64_t domain, std::uint64_t index);
  double uniform();  // in (0, 1), 53-bit resolution
  double normal();   // standard normal, Box-Muller (pairs cached)

 private:
  std::mt19937_64 engine_;
  double spare_ = 0;
  bool has_spare_ = false;
};

std::uint64_t splitMix64(std::uint64_t x);

}  // namespace arteria::phantom
