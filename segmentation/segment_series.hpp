// Registration-based segmentation of a cine series (../shared/METHOD.md §2, seed §4):
//
//   1. reference: every frame registered to frame k, resampled onto it, averaged;
//   2. template (a hollow-cylinder image with a lumen mesh, or the user's) registered to
//      the reference: the template mesh is carried onto the reference;
//   3. the reference registered to every frame (each starting from its neighbour's
//      result): the reference mesh is carried through the cycle.
//
// Registrations follow ../shared/CONVENTIONS.md: registering F to R gives T mapping R's
// space into F's, so meshes defined in R's space are moved by T (trilinear interpolation
// of the control-grid displacement). The template is therefore the *reference* image of
// step 2 and the cine reference the reference image of step 3.
// All positions are physical LPS mm; times in s.
#pragma once

#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "core/progress.hpp"
#include "registration/registration.hpp"
#include "segmentation/cylinder_template.hpp"
#include "segmentation/surface_refine.hpp"
#include "segmentation/temporal_rank.hpp"

namespace arteria::segmentation {

struct SegmentationOptions {
  // Frame the reference image is built on (its grid and its position in the cycle).
  int reference_frame = 0;
  // Registration of each frame to the reference frame (step 1) and of the reference to
  // each frame (step 3): small, smooth motions between images of the same contrast.
  // Defaults (set by the constructor): control grid 8 -> 4 voxels, lambda 10 — on the
  // phantom (docs/segmentation.md) a 2-voxel final grid fits the noise and the registration's
  // default grid start (16 voxels) exceeds half the field of view.
  RegistrationOptions frame_registration = defaultFrameRegistration();
  // Registration of the template to the reference (step 2): a synthetic image against a
  // real one, with a larger and less regular deformation (e.g. a coarctation).
  // Defaults: the registration's own grids (16 -> 2 voxels; the frame defaults measured
  // worse here, docs/segmentation.md), with the segmentation's solver tolerance.
  RegistrationOptions template_registration = segmentationRegistration();
  // The cylinder template (when the template is built here).
  TemplateOptions template_image;
  CylinderMeshOptions template_mesh;
  // With the cylinder template, registrations use only voxels within this distance (mm)
  // outside the cylinder's wall: the template's bath is infinite, the image's is not (air,
  // other vessels), and far from the wall there is only noise to fit.
  double mask_margin_mm = 4.0;

  // Steps 1 and 3: start each frame's registration from its neighbour's result (the
  // registration's series helper) instead of from the identity. Off by default: with the
  // registration as it stands the chained corrections drift, the error growing frame by
  // frame (docs/segmentation.md); independent registrations do not accumulate it.
  bool chain_frames = false;

  // Cylinder mode, step 2: keep only the radial component (about the cylinder's axis) of
  // each node's displacement. A straight tube gives the registration nothing to hold the
  // mesh along its axis (the aperture problem), and on the phantom the template step slides
  // and compresses the mesh ~30 mm along the tube (docs/segmentation.md); the radial part is
  // the shape information.
  bool template_radial_only = true;
  // Cylinder mode, step 3: the same for the motion from the reference to each frame. On a
  // straight tube the axial part slides the mesh where nothing holds it (near the tube's
  // ends); with it the stiffness estimated downstream was off by 76% in the strapped end
  // region of the phantom, radial-only within 5% everywhere (docs/segmentation.md).
  bool frames_radial_only = true;

  // Sub-voxel refinement of every surface against its own image (the reference mesh
  // against the reference, each frame's carried mesh against the frame): each vertex moves
  // along its normal to the best partial-volume fit of the lumen edge (surface_refine.hpp).
  // The registrations keep the nodes' correspondence and bring them within the refinement's
  // reach; the refinement places the edge. Its wall thickness is the template's.
  SurfaceRefineOptions refine;
  // Before each refinement, the motion that carried the mesh there (template → reference,
  // reference → frame) is smoothed over the surface (Gaussian sigma, mm; 0 = as
  // registered): the trilinear field's kinks ripple the mesh on the scale of its grid, and
  // the refinement keeps ripples shorter than its patch. On the noise-free volume phantom
  // the ring-to-ring scatter of the radius in the bare regions fell from 0.025 to 0.006 mm
  // (docs/segmentation.md). Only with the refinement on: the refinement restores the detail
  // the smoothing takes.
  double motion_smoothing_mm = 2.0;
  // The reference surface's refinement displacement (from where the template registration
  // carried it to where the refinement put it) smoothed over the surface (Gaussian sigma,
  // mm; 0 = as refined). Why: the refinement fits each edge relative to the surface around
  // its vertex over a 3 mm patch, so shape shorter than the patch is outside what it
  // measures; what its per-vertex fits leave there (errors that depend on where each edge
  // falls in its voxels) is carried into every frame, whose refinements keep it and react to
  // it differently at each radius — a false pulsation gain. With 2 mm: the seed preset's
  // strapped in-slice amplitudes (draws 1-4) +6.5/+4.8, +5.6/+7.8, +4.7/+3.8, +4.3/-1.3% ->
  // +4.2/+4.2, +4.9/+7.4, +4.1/+2.9, +4.2/-1.1%, 3D seeds 1-6 0.034-0.036 -> 0.034 mm
  // (docs/segmentation.md, "Reference smoothing").
  double reference_smoothing_mm = 2.0;
  // After every frame is refined, each vertex's dark band width and wall level are fixed to
  // their medians over the frames, and every frame gets this many more refinement passes
  // (0 = none). The wall and what lies on it do not change over the cycle; refitted on each
  // noisy frame, width and level trade against each other (a wide pale band or a narrow dark
  // one) and against the lumen edge: in the 13-slice protocol's strapped slices the pooled W
  // ran from −0.02 to 0.21 and the band from 1.3 to 1.9 mm between frames, the radius
  // following by ±0.1 mm, and the pulsation read +12…+21% too large; with the medians
  // +7…+12% (docs/segmentation.md).
  int constant_tissue_passes = 1;

  // Last, on the finished series: the node trajectories projected onto their leading
  // temporal modes (temporal_rank.hpp), which removes most of the frame-to-frame
  // segmentation noise and keeps the wall's motion. Default: the modes standing out of the
  // noise (one on every noisy phantom measured, docs/segmentation.md).
  TemporalRankOptions temporal_rank;

  static RegistrationOptions defaultFrameRegistration();
  // The registration's defaults with each Gauss-Newton step solved to 10⁻² instead of
  // 10⁻¹ and the pyramid's last coarse level at full resolution (pyramid_min_step 1): the
  // segmented pulsation amplitudes are measured to 1 %, and with the looser solves they
  // moved by up to ±1.5 % (strapped region 4.4 → 5.6 %, a sparse slice's −10.5 → −16 %;
  // with both changes one frame of a series went wrong, strapped amplitude 2.5× the
  // truth), which these small registrations (56×56×32) can afford to avoid. No field
  // penalty (segment_series.cpp says why).
  static RegistrationOptions segmentationRegistration();

  // Empty if usable, else what is wrong (one line).
  std::string validate() const;
};

struct SegmentationSummary {
  TissueIntensities intensities;  // estimated for the cylinder template (defaults otherwise)
  std::vector<RegistrationSummary> reference_registrations;  // step 1, per frame
  RegistrationSummary template_registration;                 // step 2
  std::vector<RegistrationSummary> frame_registrations;      // step 3, per frame
  SurfaceRefineSummary reference_refinement;             // step 2's mesh on the reference
  std::vector<SurfaceRefineSummary> frame_refinements;   // step 3, per frame
  TemporalRankSummary temporal_rank;                     // the final projection
  double reference_time_s = 0, template_time_s = 0, frames_time_s = 0, refine_time_s = 0;
};

struct SegmentationResult {
  ImageF reference;             // on frame `reference_frame`'s grid
  ImageF template_image;
  TriangleMesh template_mesh;   // in the template's space
  TriangleMesh reference_mesh;  // carried onto the reference (and refined on it)
  SurfaceSeries surfaces;       // one surface per frame, the series' times
  SegmentationSummary summary;
};

// Step 1 alone: the reference image on frame `reference_frame`'s grid (`mask`, optional, on
// that grid too). A voxel whose
// registered position falls outside a frame averages the frames that cover it.
// `summaries` (optional) receives each frame's registration summary.
ImageF buildReferenceImage(const ImageSeries& series, int reference_frame,
                           const RegistrationOptions& options, const LabelImage* mask = nullptr,
                           bool chain_frames = false,
                           std::vector<RegistrationSummary>* summaries = nullptr,
                           const ProgressCallback& progress = {});

// The whole pipeline with the cylinder template, built on the reference's grid with
// intensities estimated from the reference along the cylinder.
// Throws InvalidInput (series with fewer than 2 frames, NaN voxels, cylinder outside the
// image), InvalidOption (options), Failed (a registration lost its overlap), Cancelled.
SegmentationResult segmentSeries(const ImageSeries& series, const Cylinder& cylinder,
                                 const SegmentationOptions& options = {},
                                 const ProgressCallback& progress = {});

// The whole pipeline with the user's template image and lumen mesh (in that image's
// space); registrations use every voxel (no mask). Throws InvalidInput also for a
// non-manifold or empty mesh.
SegmentationResult segmentSeries(const ImageSeries& series, const ImageF& template_image,
                                 const TriangleMesh& template_mesh,
                                 const SegmentationOptions& options = {},
                                 const ProgressCallback& progress = {});

// Throws InvalidInput naming `subject` unless `series` is usable here: at least two
// frames, on one grid, scalar, finite voxels.
void requireUsableSeries(const ImageSeries& series, const std::string& subject);
// Throws InvalidOption unless `options` are usable with `series` (valid, the reference
// frame one of its frames, the temporal rank at most frames − 1).
void requireUsableOptions(const SegmentationOptions& options, const ImageSeries& series);

// A straight axis through mesh nodes (principal direction of the node cloud, spanning the
// nodes' extent along it; radius = mean distance of the nodes to it): the axis radii are
// measured against when the template is not a cylinder.
Cylinder fitAxis(const std::vector<Vec3>& points_mm);

}  // namespace arteria::segmentation
