// ShIRT-like non-rigid registration (../shared/METHOD.md §1, docs/registration.md):
// symmetric linearised residual, displacement and intensity offset on a trilinear control
// grid, Laplacian regularisation of the accumulated field, one sparse SPD system per
// iteration, coarse-to-fine grids that halve down to 2 voxels.
//
//   RegistrationOptions options;             // defaults below
//   auto result = registerImages(reference, floating, options);
//   Vec3 q = result.transform.mapPoint(p);   // p in R's space -> q in F's space
//   std::cout << result.summary.briefReport();
//
// All positions are physical LPS mm; the transform maps the reference's space into the
// floating image's space (control_grid.hpp). Results are bit-identical at any TBB thread
// count (fixed-order reductions, two-colour slab assembly).
#pragma once

#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/progress.hpp"
#include "registration/control_grid.hpp"

namespace arteria {

enum class LinearSolver {
  Auto,      // CHOLMOD while the level has at most `direct_max_unknowns` (default 0:
             // never; with reference BLAS PCG won at every size measured), PCG above
  Cholmod,   // supernodal Cholesky, symbolic factorisation reused within a level
  Pcg,       // conjugate gradients (preconditioner: `RegistrationOptions::preconditioner`)
};

enum class PcgPreconditioner {
  Multigrid,    // one V-cycle on the nested control grids (Galerkin coarse operators,
                // colour-ordered block Gauss-Seidel smoothing): few iterations at any size
  BlockJacobi,  // inverse node diagonal blocks: cheap per iteration, but the smooth modes
                // of the biharmonic regulariser need many iterations (kept for comparison)
};

struct RegistrationOptions {
  // Regularisation weight on the Laplacian of the accumulated field. Dimensionless: the
  // system solved is (TᵀT + λ·d·ΔᵀΔ) with d the mean diagonal of TᵀT at the level and Δ
  // the Laplacian in control-grid units, so one value serves any intensity range.
  double lambda = 200.0;
  // Zeroth-order (Tikhonov) penalty α·d·|x|² on the accumulated field's unknowns (the
  // displacement and the intensity unknown), dimensionless like λ. Why: a rigid slide
  // along a structure that does not change along itself (a straight tube running through
  // the image) is in the null space of both the data term and the Laplacian, and without a
  // restoring term Gauss-Newton answers the tiny right-hand side there with steps of tens of
  // millimetres (docs/registration.md, "A motion the images do not pin"). α ≪ 1 leaves
  // every mode the images or the Laplacian determine as it was.
  double field_penalty = 1e-3;
  // Control grid spacing of the first and last level. Positive: mm; negative: voxels of
  // the reference (as in NiftyReg). Each level halves the spacing along every axis still
  // coarser than the final spacing; per axis the spacing is a whole number of voxels.
  double grid_start = -16.0;
  double grid_final = -2.0;
  // Solve for a smooth intensity offset s (4th unknown per node) with the displacement,
  // so that bias fields and contrast changes are not turned into false motion.
  bool intensity = true;
  // What the intensity unknown is (control_grid.hpp): the additive offset of METHOD.md §1,
  // or a smooth relative gain G with F(T)·(1 − G/2) ≈ R·(1 + G/2). A multiplicative bias
  // is a gain, which an offset cannot follow across edges: between two images of the same
  // object (frames, the bench pairs) Gain halves the error with a ±30% bias
  // (docs/registration.md) and arteria-register defaults to it. Offset stays the library
  // default because a gain times the image is edge-shaped where the image is, so it can
  // trade with edge position when a synthetic template is registered to an image (the
  // static segmentation's edge placement: on its noisy biased ball 0.49 mm mean surface
  // error with Gain, against the test's 0.26 mm bound that Offset meets).
  IntensityModel intensity_model = IntensityModel::Offset;
  // Relative weight of the Laplacian on s against the one on u, in the scaled unknowns
  // (s is scaled by the RMS gradient so that 1 intensity-unit-per-gradient counts as
  // 1 mm; see docs/registration.md). > 1: a smoother offset.
  double intensity_smoothness = 1.0;
  // Gauss-Newton iterations per level stop when the largest node update is below
  // `tolerance_mm`, or when an iteration lowers the objective by at most
  // `objective_tolerance` times what the level's first iteration lowered it (0: never),
  // or after `max_iterations` (then the level is "not converged", which is reported, not
  // an error).
  double tolerance_mm = 0.01;
  double objective_tolerance = 0.1;
  int max_iterations = 8;
  // Pyramid: at a level whose grid is g times coarser than the final grid, both images
  // are smoothed with a Gaussian of sigma = pyramid_smoothing · g · voxel size (mm) and
  // sampled every g/2 voxels (so every cell sees at least 4 samples per axis). The final level uses the images as they are, smoothed by
  // `final_smoothing_mm` (0 = none).
  double pyramid_smoothing = 0.5;
  double final_smoothing_mm = 0.0;
  // Levels before the final one sample the images at least every `pyramid_min_step` voxels
  // (the g/2 rule above at the coarser levels): 2 puts the level just before the final one
  // at half resolution, where its grid cells still see 2 samples per axis. At 128³ that
  // level went 0.67 → 0.3 s (of 3.9) and the bench's endpoint error 0.205 → 0.213 mm
  // (docs/registration.md); 1 = full resolution (the segmentation's choice).
  int pyramid_min_step = 2;
  LinearSolver solver = LinearSolver::Auto;
  int direct_max_unknowns = 0;
  int pcg_max_iterations = 40;
  // Inexact Gauss-Newton: each step is solved to this relative residual (the forcing term
  // of inexact Newton methods). 10⁻¹ instead of 10⁻² halves the PCG iterations again (4 → 2
  // per step at 128³) and moves the bench fields' endpoint error by ≤ 0.001 mm; the
  // linearisation error of a step is larger than 10 % of its residual (docs/registration.md).
  // The segmentation keeps 10⁻², its amplitudes being measured to 1 % (segment_series.hpp).
  double pcg_relative_tolerance = 1e-1;
  PcgPreconditioner preconditioner = PcgPreconditioner::Multigrid;
  // A Gauss-Newton step after one that moved no node by more than this many (working)
  // voxels keeps the previous TᵀT and its multigrid set-up and recomputes only Tᵀr: a
  // chord step, with the same fixed point, for the system's image gradients have moved by
  // a fraction of a voxel (CHOLMOD keeps its factor). 0 = reassemble every step.
  double reuse_system_voxels = 0.5;
  // Block Gauss-Seidel sweeps before and after each coarse correction of the V-cycle.
  int multigrid_sweeps = 1;

  // Empty if valid, else what is wrong (one line).
  std::string validate() const;
};

// Optional masks (non-zero = use the voxel), each on its own image's grid.
struct RegistrationMasks {
  const LabelImage* reference = nullptr;
  const LabelImage* floating = nullptr;
};

struct LevelSummary {
  Vec3 grid_spacing_mm = Vec3::Zero();  // along the reference's index axes
  std::array<int, 3> nodes{1, 1, 1};
  std::array<int, 3> working_size{1, 1, 1};  // voxels of the pyramid image at this level
  double smoothing_mm = 0;
  std::string solver;            // "cholmod" or "pcg"
  std::string preconditioner;    // "multigrid" or "block-jacobi" with "pcg", else empty
  int multigrid_levels = 0;      // grids in the V-cycle (0 without multigrid)
  double lambda_effective = 0;   // λ·d actually used
  double intensity_scale = 0;    // σ: intensity units per mm-equivalent unknown
  int iterations = 0;
  int solver_iterations = 0;     // PCG iterations summed over the level (0 for CHOLMOD)
  int reused_systems = 0;        // steps that kept the previous TᵀT (reuse_system_voxels)
  bool converged = false;        // max update fell below the tolerance
  std::vector<double> rms_residual;   // before each iteration, intensity units
  std::vector<double> max_update_mm;  // largest node displacement update per iteration
  std::vector<double> objective;      // ½|r|² + ½λ xᵀ(ΔᵀΔ⊗W)x, as rms_residual
  double time_s = 0;
};

struct RegistrationSummary {
  std::vector<LevelSummary> levels;
  double initial_rms_residual = 0;  // |R − F(T)| over the overlap before (intensity units)
  double final_rms_residual = 0;    // and after, with the offset applied
  double overlap_fraction = 0;      // reference voxels used at the end (mask ∩ inside F)
  // The field mapped every reference sample outside F (or its mask) at level
  // `overlap_lost_level`: the remaining iterations and levels were skipped, `converged` is
  // false and briefReport() ends with a warning. The transform is the one that did it.
  bool overlap_lost = false;
  int overlap_lost_level = -1;
  bool converged = false;           // every level converged (and the overlap never emptied)
  double time_s = 0;

  // A few lines: per level grid, iterations, residuals, solver; totals.
  std::string briefReport() const;
};

struct RegistrationResult {
  ControlGridTransform transform;
  RegistrationSummary summary;
};

// The input checks registerImages makes, without registering: lets a tool refuse bad
// input before it writes anything. Throws InvalidInput naming the image or mask.
void validateRegistrationInputs(const ImageF& reference, const ImageF& floating,
                                const RegistrationMasks& masks = {});

// Registers `floating` (F) to `reference` (R): finds T with F(T(x)) ≈ R(x) + s(x).
// Both images scalar, same dimension (2 or 3), any geometry each. `initial`, if given, is
// a starting transform (e.g. a neighbouring frame's result); the levels then solve for a
// correction added to it (the regulariser acts on the correction).
// Throws InvalidInput (different dimension, NaN, empty mask or overlap, vector images),
// InvalidOption (options.validate()), Cancelled (progress returned false).
RegistrationResult registerImages(const ImageF& reference, const ImageF& floating,
                                  const RegistrationOptions& options = {},
                                  const RegistrationMasks& masks = {},
                                  const ControlGridTransform* initial = nullptr,
                                  const ProgressCallback& progress = {});

struct SeriesRegistrationResult {
  int reference_frame = 0;
  // transforms[t] maps the reference frame's space into frame t's space (identity at the
  // reference frame itself); summaries[t] is empty-levelled for the reference frame.
  std::vector<ControlGridTransform> transforms;
  std::vector<RegistrationSummary> summaries;
};

// Registers every frame of `series` (as floating) to frame `reference_frame` (as
// reference). Frames are visited outward from the reference (r+1, r+2, ..., then r−1,
// r−2, ...), each starting from its neighbour's transform, which is what makes cine
// series with small frame-to-frame motion cheap and robust. `mask` is a reference mask.
SeriesRegistrationResult registerSeries(const ImageSeries& series, int reference_frame,
                                        const RegistrationOptions& options = {},
                                        const LabelImage* mask = nullptr,
                                        const ProgressCallback& progress = {});

}  // namespace arteria
