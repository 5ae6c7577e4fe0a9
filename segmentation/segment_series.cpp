#include "segmentation/segment_series.hpp"

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "core/shapes.hpp"
#include "segmentation/surface_check.hpp"

namespace arteria::segmentation {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Progress of a sub-stage mapped into [lo, hi] of the caller's range.
ProgressCallback subRange(const ProgressCallback& progress, double lo, double hi) {
  if (!progress) return {};
  return [=](double fraction, std::string_view stage) {
    return progress(lo + (hi - lo) * fraction, stage);
  };
}

std::vector<Vec3> mapPoints(const ControlGridTransform& transform, const std::vector<Vec3>& points) {
  std::vector<Vec3> out;
  out.reserve(points.size());
  for (const Vec3& p : points) out.push_back(transform.mapPoint(p));
  return out;
}

// Template voxels used by step 2: inside the wall's outer radius plus the margin.
LabelImage cylinderMask(const ImageGeometry& g, const Cylinder& c, double outer_mm) {
  LabelImage mask(g);
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i)
        mask.at(i, j, k) = c.radial_mm(g.indexToPhysical(Vec3(i, j, k))) <= outer_mm;
  return mask;
}

// Transforms from `reference` into every frame of `frames` (and their summaries): either
// the series helper (each from its neighbour) or one independent registration per frame.
SeriesRegistrationResult registerFrames(const ImageF& reference, const ImageSeries& frames,
                                        const RegistrationOptions& options, const LabelImage* mask,
                                        bool chain, const ProgressCallback& progress) {
  if (chain) {
    // The series helper registers all frames to one of them; the reference image goes in
    // front of the frames so that it is that one.
    ImageSeries extended;
    extended.frames.reserve(frames.frameCount() + 1);
    extended.frames.push_back(reference);
    extended.frames.insert(extended.frames.end(), frames.frames.begin(), frames.frames.end());
    extended.time_s.push_back(frames.time_s.front() - 1.0);
    extended.time_s.insert(extended.time_s.end(), frames.time_s.begin(), frames.time_s.end());
    SeriesRegistrationResult chained = registerSeries(extended, 0, options, mask, progress);
    chained.transforms.erase(chained.transforms.begin());
    chained.summaries.erase(chained.summaries.begin());
    return chained;
  }
  SeriesRegistrationResult out;
  RegistrationMasks masks;
  masks.reference = mask;
  const double n = static_cast<double>(frames.frameCount());
  for (std::size_t f = 0; f < frames.frameCount(); ++f) {
    RegistrationResult r = registerImages(reference, frames.frames[f], options, masks, nullptr,
                                          subRange(progress, f / n, (f + 1) / n));
    out.transforms.push_back(std::move(r.transform));
    out.summaries.push_back(std::move(r.summary));
  }
  return out;
}

// Keeps only the part of each point's motion from `from` to `to` that is radial about
// the cylinder's axis (a point on the axis keeps its motion).
void keepRadialMotion(const Cylinder& c, const std::vector<Vec3>& from, std::vector<Vec3>& to) {
  const Vec3 a = c.axis();
  for (std::size_t n = 0; n < from.size(); ++n) {
    const Vec3 d = from[n] - c.start_mm;
    const Vec3 radial = d - d.dot(a) * a;
    if (radial.norm() < 1e-9) continue;
    const Vec3 e = radial.normalized();
    to[n] = from[n] + (to[n] - from[n]).dot(e) * e;
  }
}

// The refined positions of `points` (on `mesh`'s triangles, carried there from `from`)
// against `image`, the carrying motion smoothed first and the refinement's displacement
// after (sigma `displacement_smoothing_mm`, 0 = as refined); the points as they are when
// refinement is off.
std::vector<Vec3> refined(const ImageF& image, const TriangleMesh& mesh, const std::vector<Vec3>& from,
                          const std::vector<Vec3>& points, const SegmentationOptions& options,
                          SurfaceRefineSummary& summary, double displacement_smoothing_mm = 0) {
  if (!options.refine.enabled || options.refine.iterations == 0) return points;
  TriangleMesh m;
  m.points = smoothMotionOverSurface(from, points, options.motion_smoothing_mm);
  m.cells = mesh.cells;
  return smoothMotionOverSurface(m.points, refineSurface(image, m, options.refine, &summary),
                                 displacement_smoothing_mm);
}

// Per vertex, the median over the frames' refinements of a tissue property (NaN where
// fewer than half the frames fitted the vertex).
std::vector<double> medianOverFrames(const std::vector<SurfaceRefineSummary>& frames,
                                     std::vector<double> VertexTissue::*property, std::size_t vertices) {
  std::vector<double> out(vertices, NAN), values;
  for (std::size_t v = 0; v < vertices; ++v) {
    values.clear();
    for (const SurfaceRefineSummary& f : frames) {
      const std::vector<double>& p = f.tissue.*property;
      if (p.size() == vertices && std::isfinite(p[v])) values.push_back(p[v]);
    }
    if (values.empty() || 2 * values.size() < frames.size()) continue;
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    out[v] = values[values.size() / 2];
  }
  return out;
}

// Steps 2 and 3 once the reference and the template exist.
void propagate(const ImageSeries& series, const SegmentationOptions& options,
               const LabelImage* mask, const Cylinder* cylinder, SegmentationResult& result,
               const ProgressCallback& progress) {
  auto start = Clock::now();
  RegistrationMasks masks;
  masks.reference = mask;
  const RegistrationResult onto_reference =
      registerImages(result.template_image, result.reference, options.template_registration, masks,
                     nullptr, subRange(progress, 0.45, 0.55));
  // A registration that mapped the whole reference out of its floating image placed
  // nothing; carrying the mesh with it would return a surface that looks like a result.
  if (onto_reference.summary.overlap_lost)
    throw Failed("template registration",
                 "lost the overlap at level " + std::to_string(onto_reference.summary.overlap_lost_level) +
                     " (its transform maps the reference out of the template): no surface can be placed;"
                     " a finer --template-grid-start may hold it");
  result.reference_mesh = result.template_mesh;
  result.reference_mesh.points = mapPoints(onto_reference.transform, result.template_mesh.points);
  if (cylinder && options.template_radial_only)
    keepRadialMotion(*cylinder, result.template_mesh.points, result.reference_mesh.points);
  result.summary.template_registration = onto_reference.summary;
  result.summary.template_time_s = secondsSince(start);
  start = Clock::now();
  result.reference_mesh.points = refined(result.reference, result.reference_mesh,
                                         result.template_mesh.points, result.reference_mesh.points,
                                         options, result.summary.reference_refinement,
                                         options.reference_smoothing_mm);
  const double refine_s = secondsSince(start);
  double frames_refine_s = 0;

  start = Clock::now();
  const SeriesRegistrationResult to_frames =
      registerFrames(result.reference, series, options.frame_registration, mask,
                     options.chain_frames, subRange(progress, 0.55, 1.0));
  result.surfaces.triangles = result.reference_mesh.cells;
  result.surfaces.time_s = series.time_s;
  result.summary.frame_refinements.resize(series.frameCount());
  for (std::size_t f = 0; f < series.frameCount(); ++f) {
    if (to_frames.summaries[f].overlap_lost)
      throw Failed("registration of the reference to frame " + std::to_string(f),
                   "lost the overlap: no surface can be placed in that frame");
    std::vector<Vec3> moved = mapPoints(to_frames.transforms[f], result.reference_mesh.points);
    if (cylinder && options.frames_radial_only)
      keepRadialMotion(*cylinder, result.reference_mesh.points, moved);
    const auto t = Clock::now();
    result.surfaces.points.push_back(refined(series.frames[f], result.reference_mesh,
                                             result.reference_mesh.points, moved, options,
                                             result.summary.frame_refinements[f]));
    frames_refine_s += secondsSince(t);
    result.summary.frame_registrations.push_back(to_frames.summaries[f]);
  }
  if (options.refine.enabled && options.refine.iterations > 0 && options.constant_tissue_passes > 0) {
    const auto t = Clock::now();
    const std::size_t nv = result.reference_mesh.points.size();
    const VertexTissue tissue{medianOverFrames(result.summary.frame_refinements, &VertexTissue::band_mm, nv),
                              medianOverFrames(result.summary.frame_refinements, &VertexTissue::wall_level, nv)};
    SurfaceRefineOptions again = options.refine;
    again.iterations = options.constant_tissue_passes;
    TriangleMesh m = result.reference_mesh;
    for (std::size_t f = 0; f < series.frameCount(); ++f) {
      m.points = result.surfaces.points[f];
      result.surfaces.points[f] = refineSurface(series.frames[f], m, again, nullptr, &tissue);
    }
    frames_refine_s += secondsSince(t);
  }
  result.summary.frames_time_s = secondsSince(start) - frames_refine_s;  // registrations only
  result.summary.refine_time_s = refine_s + frames_refine_s;
  result.summary.temporal_rank = truncateTemporalRank(result.surfaces.points, options.temporal_rank, series.time_s);
}

}  // namespace

std::string SegmentationOptions::validate() const {
  if (auto p = frame_registration.validate(); !p.empty()) return "frame registration: " + p;
  if (auto p = template_registration.validate(); !p.empty()) return "template registration: " + p;
  if (auto p = template_image.validate(); !p.empty()) return "template: " + p;
  if (auto p = template_mesh.validate(); !p.empty()) return "template mesh: " + p;
  if (!(mask_margin_mm > 0)) return "mask_margin_mm must be positive";
  if (!(motion_smoothing_mm >= 0)) return "motion smoothing must be non-negative";
  if (!(reference_smoothing_mm >= 0)) return "reference smoothing must be non-negative";
  if (constant_tissue_passes < 0) return "constant tissue passes must be non-negative";
  if (auto p = refine.validate(); !p.empty()) return p;
  if (auto p = temporal_rank.validate(); !p.empty()) return p;
  return {};
}

RegistrationOptions SegmentationOptions::segmentationRegistration() {
  RegistrationOptions o;
  o.pcg_relative_tolerance = 1e-2;
  o.pyramid_min_step = 1;
  // No field penalty: the cylinder mask and the radial-only motion keep the slide it holds
  // (a straight tube's axis) out of these registrations, and with the default 10⁻³ the
  // seed preset's strapped in-slice amplitudes came out 1–4% higher (draws 1–4; 3D mode
  // within 0.001 mm; docs/segmentation.md, "Temporal smoothing").
  o.field_penalty = 0.0;
  return o;
}

RegistrationOptions SegmentationOptions::defaultFrameRegistration() {
  RegistrationOptions o = segmentationRegistration();
  o.grid_start = -8.0;
  o.grid_final = -4.0;
  o.lambda = 10.0;
  return o;
}

void requireUsableSeries(const ImageSeries& series, const std::string& subject) {
  if (series.frameCount() < 2)
    throw InvalidInput(subject, "a series needs at least 2 frames, it has " +
                                    std::to_string(series.frameCount()));
  for (std::size_t f = 0; f < series.frameCount(); ++f) {
    const ImageF& frame = series.frames[f];
    if (frame.components != 1) throw InvalidInput(subject, "frames must be scalar images");
    if (!frame.geometry.sameGrid(series.geometry()))
      throw InvalidInput(subject, "frame " + std::to_string(f) + " is not on frame 0's grid");
    if (hasNonFinite(frame))
      throw InvalidInput(subject, "frame " + std::to_string(f) + " has NaN or infinite voxels");
  }
}

void requireUsableOptions(const SegmentationOptions& options, const ImageSeries& series) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("segmentation", p);
  if (options.reference_frame < 0 || options.reference_frame >= static_cast<int>(series.frameCount()))
    throw InvalidOption("--frame-ref", std::to_string(options.reference_frame) +
                                           " is not a frame of the series (0.." +
                                           std::to_string(series.frameCount() - 1) + ")");
  if (auto p = options.temporal_rank.validate(series.frameCount()); !p.empty())
    throw InvalidOption("--temporal-rank", p);
}

ImageF buildReferenceImage(const ImageSeries& series, int reference_frame,
                           const RegistrationOptions& options, const LabelImage* mask,
                           bool chain_frames, std::vector<RegistrationSummary>* summaries,
                           const ProgressCallback& progress) {
  const SeriesRegistrationResult registered =
      chain_frames ? registerSeries(series, reference_frame, options, mask, subRange(progress, 0.0, 0.95))
                   : registerFrames(series.frames.at(reference_frame), series, options, mask, false,
                                    subRange(progress, 0.0, 0.95));
  const ImageGeometry& grid = series.frames.at(reference_frame).geometry;
  std::vector<double> sum(grid.voxelCount(), 0.0);
  std::vector<int> count(grid.voxelCount(), 0);
  // Frames summed in frame order: the average is the same at any thread count.
  for (std::size_t f = 0; f < series.frameCount(); ++f) {
    const ImageF warped = warpImage(series.frames[f], registered.transforms[f], grid,
                                    Interpolation::Linear, std::numeric_limits<float>::quiet_NaN());
    for (std::size_t v = 0; v < warped.data.size(); ++v)
      if (std::isfinite(warped.data[v])) {
        sum[v] += warped.data[v];
        ++count[v];
      }
  }
  ImageF reference(grid);
  const ImageF& own = series.frames[reference_frame];
  for (std::size_t v = 0; v < sum.size(); ++v)
    reference.data[v] = count[v] ? static_cast<float>(sum[v] / count[v]) : own.data[v];
  if (summaries) *summaries = registered.summaries;
  reportProgress(progress, 1.0, "reference");
  return reference;
}

SegmentationResult segmentSeries(const ImageSeries& series, const Cylinder& cylinder,
                                 const SegmentationOptions& options,
                                 const ProgressCallback& progress) {
  requireUsableSeries(series, "series");
  requireUsableOptions(options, series);
  if (auto p = cylinder.validate(); !p.empty()) throw InvalidInput("cylinder", p);
  requireCylinderInside(cylinder, series.geometry(), "cylinder");
  SegmentationResult result;
  auto start = Clock::now();
  const LabelImage mask =
      cylinderMask(series.geometry(), cylinder,
                   cylinder.radius_mm + options.template_image.wall_mm + options.mask_margin_mm);
  result.reference = buildReferenceImage(series, options.reference_frame, options.frame_registration,
                                         &mask, options.chain_frames, &result.summary.reference_registrations,
                                         subRange(progress, 0.0, 0.45));
  result.summary.reference_time_s = secondsSince(start);
  result.summary.intensities =
      estimateTissueIntensities(result.reference, cylinder, options.template_image);
  result.template_image = makeCylinderImage(result.reference.geometry, cylinder,
                                            result.summary.intensities, options.template_image);
  result.template_mesh = makeCylinderMesh(cylinder, options.template_mesh);
  propagate(series, options, &mask, &cylinder, result, progress);
  return result;
}

SegmentationResult segmentSeries(const ImageSeries& series, const ImageF& template_image,
                                 const TriangleMesh& template_mesh,
                                 const SegmentationOptions& options,
                                 const ProgressCallback& progress) {
  requireUsableSeries(series, "series");
  requireUsableOptions(options, series);
  if (auto p = checkManifoldSurface(template_mesh); !p.empty())
    throw InvalidInput("template mesh", p);
  if (template_image.components != 1 || hasNonFinite(template_image))
    throw InvalidInput("template image", "must be a scalar image with finite voxels");
  SegmentationResult result;
  auto start = Clock::now();
  result.reference = buildReferenceImage(series, options.reference_frame, options.frame_registration,
                                         nullptr, options.chain_frames, &result.summary.reference_registrations,
                                         subRange(progress, 0.0, 0.45));
  result.summary.reference_time_s = secondsSince(start);
  result.template_image = template_image;
  result.template_mesh = template_mesh;
  propagate(series, options, nullptr, nullptr, result, progress);
  return result;
}

Cylinder fitAxis(const std::vector<Vec3>& points_mm) {
  if (points_mm.size() < 3) throw InvalidInput("mesh", "too few nodes to fit an axis");
  const PrincipalAxis fit = principalAxis(points_mm);
  const Vec3& mean = fit.centroid;
  const Vec3& axis = fit.direction;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const Vec3& p : points_mm) {
    const double t = (p - mean).dot(axis);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  Cylinder c{mean + lo * axis, mean + hi * axis, 1.0};
  double r = 0;
  for (const Vec3& p : points_mm) r += c.radial_mm(p);
  c.radius_mm = r / static_cast<double>(points_mm.size());
  return c;
}

}  // namespace arteria::segmentation
