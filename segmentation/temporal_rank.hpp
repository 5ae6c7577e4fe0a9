// Temporal low-rank filtering of a surface series: the frames' node positions, as a
// frames × (3 · nodes) matrix centred on its temporal mean, projected onto its leading
// temporal singular vectors.
//
// Why: a vessel's wall moves with the pressure wave, a motion of very low temporal rank
// (on the phantom, one mode holds the truth to 0.005–0.014 mm and two modes to rounding),
// while the per-frame segmentation error — image noise fitted by each frame's own
// registration and refinement — is nearly independent from frame to frame and spreads over
// all modes. Keeping the modes that stand out of the noise removes most of that error and
// leaves the motion (docs/segmentation.md). Every frame keeps its nodes' correspondence;
// the projection is the same linear map for all coordinates, so the surfaces stay smooth.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Dense>

#include "core/mesh.hpp"

namespace arteria::segmentation {

struct TemporalRankOptions {
  // Modes kept: kAuto picks them from the spectrum (below); 0 leaves the series as it is;
  // K ≥ 1 keeps K (at most frames − 1, the rank of the centred matrix).
  static constexpr int kAuto = -1;
  int rank = kAuto;
  // kAuto keeps the modes whose singular value exceeds this multiple of the median of the
  // frames − 1 non-trivial ones, and at least one. Why 2: for independent noise the largest
  // noise singular value of a wide matrix (3N ≫ frames) is ≈ 1.4× the median (Marchenko–
  // Pastur, Gavish & Donoho 2014: ω(β → 0) ≈ 1.43), and the frame-to-frame correlation left
  // by the registrations widens the bulk further (measured on the phantom: the noise modes
  // span 2.5–3.9 mm against a median of ~3); 2× the median sits above that bulk and far
  // below the motion's mode (~50 mm on the default phantom).
  double threshold_over_median = 2.0;
  // kAuto needs this many frames: with fewer, the median is not a measure of the noise.
  int min_frames = 6;
  // Smooth each kept mode's time course with a Whittaker smoother (penalised second
  // differences in time) whose weight generalised cross-validation picks, per mode.
  // Why: a kept mode still carries the noise of every frame's segmentation (what the
  // frames share, a whole-surface error per frame, lands in the motion's own mode), and
  // the pulsation amplitude is a max − min over the frames, which that noise inflates: on
  // the seed protocol's 80 frames at 10 ms by 2–4% in every region (docs/segmentation.md).
  // Sampled densely, the wall's motion is smooth from frame to frame and the noise is not;
  // sampled coarsely (16–20 frames a cycle) cross-validation finds nothing to remove and
  // leaves the mode as it is. Needs min_frames frames.
  bool smooth_modes = true;

  std::string validate() const;  // empty if usable
  // The same, and a rank the centred matrix of `frames` frames has (at most frames − 1).
  std::string validate(std::size_t frames) const;
};

struct TemporalRankSummary {
  std::vector<double> singular_values_mm;  // of the centred matrix, largest first (frames)
  int rank = 0;         // modes kept (0: the series was left as it is)
  bool applied = false;
  double mean_change_mm = 0, max_change_mm = 0;  // node displacement by the projection
  // Per kept mode (largest first), the effective degrees of freedom of its smoothed time
  // course (trace of the smoother; = frames: not smoothed). Empty when smoothing is off.
  std::vector<double> mode_dof;
};

// Replaces `frames` (one node list per frame, all of the same length; LPS mm) by its
// rank-`options.rank` temporal approximation about the temporal mean, each kept mode's time
// course smoothed (options.smooth_modes) over the frame times `time_s` (s, increasing; empty:
// equally spaced). Deterministic: the same result at any thread count. Throws InvalidOption
// for an unusable option or a rank above frames − 1, InvalidInput for frames of different
// lengths or times that are not one per frame and increasing.
TemporalRankSummary truncateTemporalRank(std::vector<std::vector<Vec3>>& frames,
                                         const TemporalRankOptions& options = {},
                                         const std::vector<double>& time_s = {});

// The Whittaker smoother of `y` (one value per time of `time_s`, s, increasing; empty:
// equally spaced): z minimising |y − z|² + μ·|D z|² with D the second divided differences
// scaled by the mean spacing squared (plain second differences when equally spaced), μ
// chosen on a log grid 10⁻³ … 10⁶ by generalised cross-validation,
// F·|y − z|² / (F − tr H)² with H the smoother's matrix. Returns z and tr H in `dof`.
// Keeps the mean and any linear trend of y. Needs at least 4 values.
Eigen::VectorXd whittakerGcv(const Eigen::VectorXd& y, const std::vector<double>& time_s, double* dof = nullptr);

}  // namespace arteria::segmentation
