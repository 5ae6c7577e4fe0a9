#include "segmentation/static_segmentation.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <sstream>
#include <unordered_map>

#include "core/cgal_surface_mesh.hpp"
#include "core/error.hpp"
#include "distance/label_distance.hpp"
#include "segmentation/segment_series.hpp"
#include "segmentation/surface_check.hpp"

namespace arteria::segmentation {
namespace {

constexpr std::array<std::array<int, 3>, 6> kFaceNeighbours{
    {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}}};

std::string at(const Vec3& p) { return fmt::format("({:.2f}, {:.2f}, {:.2f}) mm", p.x(), p.y(), p.z()); }

double median(std::vector<float> values) {
  if (values.empty()) return 0.0;
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

std::size_t countSet(const LabelImage& label) {
  return static_cast<std::size_t>(std::count_if(label.data.begin(), label.data.end(),
                                                [](std::uint8_t v) { return v != 0; }));
}

// Calls f(i, j, k, linear index) for the in-image 6-neighbours of voxel (i, j, k).
template <class F>
void forFaceNeighbours(const ImageGeometry& g, int i, int j, int k, F&& f) {
  for (const auto& d : kFaceNeighbours) {
    const int a = i + d[0], b = j + d[1], c = k + d[2];
    if (a < 0 || b < 0 || c < 0 || a >= g.size[0] || b >= g.size[1] || c >= g.size[2]) continue;
    f(a, b, c, g.linearIndex(a, b, c));
  }
}

// The 6-connected component of `label` containing voxel `seed` (empty if the seed is not
// set). Breadth-first in a fixed order: deterministic.
LabelImage seedComponent(const LabelImage& label, const std::array<int, 3>& seed) {
  const ImageGeometry& g = label.geometry;
  LabelImage out(g, 1, 0);
  const std::size_t s = g.linearIndex(seed[0], seed[1], seed[2]);
  if (!label.data[s]) return out;
  std::vector<std::array<int, 3>> queue{seed};
  out.data[s] = 1;
  for (std::size_t q = 0; q < queue.size(); ++q) {
    const auto [i, j, k] = queue[q];
    forFaceNeighbours(g, i, j, k, [&](int a, int b, int c, std::size_t n) {
      if (label.data[n] && !out.data[n]) out.data[n] = 1, queue.push_back({a, b, c});
    });
  }
  return out;
}

// Erosion then dilation with the 6-neighbour cross. The image's border does not erode
// (beyond it the lumen is unknown, and a vessel crossing the field of view must keep its
// ends). Removes the one-voxel bridges by which noise lets growth through a thin wall.
LabelImage open6(const LabelImage& label) {
  const ImageGeometry& g = label.geometry;
  LabelImage eroded = label;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const std::size_t v = g.linearIndex(i, j, k);
        if (!label.data[v]) continue;
        forFaceNeighbours(g, i, j, k, [&](int, int, int, std::size_t n) {
          if (!label.data[n]) eroded.data[v] = 0;
        });
      }
  LabelImage opened = eroded;
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        const std::size_t v = g.linearIndex(i, j, k);
        if (!label.data[v] || eroded.data[v]) continue;
        forFaceNeighbours(g, i, j, k, [&](int, int, int, std::size_t n) {
          if (eroded.data[n]) opened.data[v] = 1;
        });
      }
  return opened;
}

struct Levels {
  double lumen = 0, background = 0;
  double lumen_sigma = 0;  // robust spread inside (1.4826 · median absolute deviation)
};

// Lumen level: median inside the region; background: median of the voxels outside it
// within `shell_mm` (exact distances between voxel centres).
Levels estimateLevels(const ImageF& image, const LabelImage& label, double shell_mm) {
  const ImageD outside = distanceTransform(label);
  std::vector<float> in, shell;
  for (std::size_t v = 0; v < label.data.size(); ++v) {
    if (label.data[v]) in.push_back(image.data[v]);
    else if (outside.data[v] <= shell_mm) shell.push_back(image.data[v]);
  }
  Levels levels{median(in), median(shell), 0.0};
  for (float& v : in) v = static_cast<float>(std::abs(v - levels.lumen));
  levels.lumen_sigma = 1.4826 * median(in);
  return levels;
}

ImageF toFloat(const LabelImage& label) {
  ImageF f(label.geometry, 1, 0.0f);
  for (std::size_t v = 0; v < label.data.size(); ++v) f.data[v] = label.data[v] ? 1.0f : 0.0f;
  return f;
}

// Voxels from `inner_mm` inside the region's boundary to `outer_mm` outside it.
LabelImage boundaryBand(const LabelImage& label, double inner_mm, double outer_mm) {
  const ImageD sd = signedDistanceFromLabels(label);
  LabelImage band(label.geometry, 1, 0);
  for (std::size_t v = 0; v < sd.data.size(); ++v)
    band.data[v] = sd.data[v] >= -inner_mm && sd.data[v] <= outer_mm;
  return band;
}

// out(x) = fraction(T(x)) on fraction's grid, T(x) clamped into the grid. Not warpImage:
// where a vessel leaves the field of view T(x) may fall beyond the last slice, and an
// outside value there would pinch the lumen shut at the image's border (measured: the last
// 6 mm of the phantom's tube 1.3 mm too narrow); the nearest slice is the best estimate.
ImageF warpFractionClamped(const ImageF& fraction, const ControlGridTransform& transform) {
  const ImageGeometry& g = fraction.geometry;
  const ImageSampler sampler(fraction, Interpolation::Linear);
  ImageF out(g, 1, 0.0f);
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i) {
        Vec3 q = g.physicalToIndex(transform.mapPoint(g.indexToPhysical(Vec3(i, j, k))));
        for (int a = 0; a < 3; ++a) q[a] = std::clamp(q[a], 0.0, static_cast<double>(g.size[a] - 1));
        out.at(i, j, k) = static_cast<float>(sampler.valueAtIndex(q));
      }
  return out;
}

}  // namespace

RegistrationOptions GrowOptions::defaultGrowRegistration() {
  RegistrationOptions o = SegmentationOptions::segmentationRegistration();
  // The region's own template starts at the right place: no 16-voxel motion to find, and a
  // 16-voxel grid exceeds a small vessel's cross-section. The final grid stays at 4 voxels:
  // at 2 voxels the field bends the template's edge into the bright bath behind a thin dark
  // wall (synthetic tube, docs/segmentation_static.md: 1.37 mm mean error at 2 voxels,
  // 0.19 mm at 4).
  o.grid_start = -8.0;
  o.grid_final = -4.0;
  return o;
}

std::string GrowOptions::validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(seed_radius_mm)) return "seed_radius_mm must be > 0";
  if (!positive(growth_step_mm)) return "growth_step_mm must be > 0";
  if (!positive(shell_mm)) return "shell_mm must be > 0";
  if (max_iterations < 1) return "max_iterations must be >= 1";
  if (!(max_image_fraction > 0 && max_image_fraction <= 1)) return "max_image_fraction must be in (0, 1]";
  if (registration_passes < 0) return "registration_passes must be >= 0";
  if (!positive(template_smoothing_mm)) return "template_smoothing_mm must be > 0";
  if (!positive(band_inner_mm) || !positive(band_outer_mm)) return "band_inner_mm and band_outer_mm must be > 0";
  return registration.validate();
}

std::string LumenSurfaceOptions::validate() const {
  if (!(std::isfinite(edge_mm) && edge_mm > 0)) return "edge_mm must be > 0";
  if (remesh_iterations < 0) return "remesh_iterations must be >= 0";
  return {};
}

Vec3 parsePoint(const std::string& text, const std::string& option) {
  std::vector<double> v;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    double x = 0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(x))
      throw InvalidOption(option, "'" + text + "' is not x,y,z (LPS mm)");
    v.push_back(x);
  }
  if (v.size() != 3) throw InvalidOption(option, "'" + text + "' is not x,y,z (LPS mm)");
  return {v[0], v[1], v[2]};
}

GrowResult growLumen(const ImageF& image, const Vec3& seed_mm, const GrowOptions& options,
                     const std::string& subject) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("grow", p);
  const ImageGeometry& g = image.geometry;
  if (image.components != 1 || g.dimension != 3 || g.size[2] < 2)
    throw InvalidInput(subject, "is not a 3D scalar image");
  if (hasNonFinite(image)) throw InvalidInput(subject, "has NaN or infinite voxels");
  const Vec3 seed_index = g.physicalToIndex(seed_mm);
  std::array<int, 3> seed{};
  for (int a = 0; a < 3; ++a) {
    seed[a] = static_cast<int>(std::lround(seed_index[a]));
    if (!(seed[a] >= 0 && seed[a] < g.size[a]))
      throw InvalidInput(subject, "seed " + at(seed_mm) + " lies outside the image");
  }

  GrowResult result;
  GrowSummary& summary = result.summary;
  LabelImage label(g, 1, 0);
  for (int k = 0; k < g.size[2]; ++k)
    for (int j = 0; j < g.size[1]; ++j)
      for (int i = 0; i < g.size[0]; ++i)
        if ((g.indexToPhysical(Vec3(i, j, k)) - seed_mm).norm() <= options.seed_radius_mm)
          label.at(i, j, k) = 1;
  label.at(seed[0], seed[1], seed[2]) = 1;
  label = seedComponent(label, seed);
  summary.seed_voxels = countSet(label);

  const double min_spacing = g.spacing.minCoeff();
  const int steps = std::max(1, static_cast<int>(std::lround(options.growth_step_mm / min_spacing)));
  const std::size_t max_voxels =
      static_cast<std::size_t>(options.max_image_fraction * static_cast<double>(g.voxelCount()));
  Levels levels;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    levels = estimateLevels(image, label, options.shell_mm);
    // While the shell still lies in the lumen (a seed ball inside a wide vessel) its median
    // is no background: the region then takes voxels within the lumen's own spread (3σ, at
    // least 5% of the level for a noise-free image). Once the shell reaches the edge, voxels
    // closer to the lumen level than to the background are lumen.
    const double tolerance = std::max(3.0 * levels.lumen_sigma, 0.05 * std::abs(levels.lumen));
    const bool separated = levels.lumen - levels.background > tolerance;
    const double threshold =
        separated ? 0.5 * (levels.lumen + levels.background) : levels.lumen - tolerance;
    const std::size_t before = countSet(label);
    LabelImage grown = label;
    // Front propagation one voxel layer per step, in scan order (deterministic).
    std::vector<std::size_t> front;
    for (int step = 0; step < steps; ++step) {
      front.clear();
      for (int k = 0; k < g.size[2]; ++k)
        for (int j = 0; j < g.size[1]; ++j)
          for (int i = 0; i < g.size[0]; ++i) {
            const std::size_t v = g.linearIndex(i, j, k);
            if (grown.data[v] || image.data[v] <= threshold) continue;
            bool touches = false;
            forFaceNeighbours(g, i, j, k, [&](int, int, int, std::size_t n) { touches |= grown.data[n] != 0; });
            if (touches) front.push_back(v);
          }
      if (front.empty()) break;
      for (std::size_t v : front) grown.data[v] = 1;
    }
    // Only what this iteration added is opened: the accepted region stays as it is.
    LabelImage opened = open6(grown);
    for (std::size_t v = 0; v < opened.data.size(); ++v) opened.data[v] |= label.data[v];
    label = seedComponent(opened, seed);
    summary.iterations = iteration + 1;
    const std::size_t after = countSet(label);
    if (after > max_voxels)
      throw InvalidInput(subject, fmt::format("the region grown from the seed {} leaks over {:.0f}% of "
                                              "the image (no lumen edge stops it)",
                                              at(seed_mm), 100.0 * static_cast<double>(after) /
                                                               static_cast<double>(g.voxelCount())));
    if (after == before) {
      summary.stopped_growing = true;
      break;
    }
  }
  if (countSet(label) <= summary.seed_voxels)
    throw InvalidInput(subject, "the region does not grow from the seed " + at(seed_mm) +
                                    " (no lumen-like voxel beyond the seed ball)");
  levels = estimateLevels(image, label, options.shell_mm);
  if (!(levels.lumen - levels.background > std::max(3.0 * levels.lumen_sigma, 0.05 * std::abs(levels.lumen))))
    throw InvalidInput(subject, fmt::format("the region grown from the seed {} is not brighter than "
                                            "its surroundings (median {:.4g} inside, {:.4g} outside)",
                                            at(seed_mm), levels.lumen, levels.background));

  // Registration passes: the image is the reference and the region's template the floating
  // image, so the transform maps image points into the template and warpImage carries the
  // template's label onto the image's grid exactly, without inverting a transform.
  ImageF fraction = gaussianSmooth(toFloat(label), options.template_smoothing_mm);
  for (int pass = 0; pass < options.registration_passes; ++pass) {
    levels = estimateLevels(image, label, options.shell_mm);
    ImageF template_image = fraction;
    for (float& v : template_image.data)
      v = static_cast<float>(levels.background + (levels.lumen - levels.background) * v);
    const LabelImage band = boundaryBand(label, options.band_inner_mm, options.band_outer_mm);
    RegistrationMasks masks;
    masks.reference = &band;
    const RegistrationResult reg = registerImages(image, template_image, options.registration, masks);
    summary.registrations.push_back(reg.summary);
    fraction = warpFractionClamped(fraction, reg.transform);
    LabelImage next(g, 1, 0);
    for (std::size_t v = 0; v < next.data.size(); ++v) next.data[v] = fraction.data[v] >= 0.5f;
    next.at(seed[0], seed[1], seed[2]) = 1;
    label = seedComponent(next, seed);
    // Re-smoothing the warped fraction would blur it; the next pass's template starts from
    // it as it is.
  }
  // Outside the seed's component the fraction is cleared: other bright structures the
  // label left out must not produce surfaces.
  {
    const ImageD outside = distanceTransform(label);
    const double reach = 3.0 * options.template_smoothing_mm + 2.0 * g.spacing.maxCoeff();
    for (std::size_t v = 0; v < fraction.data.size(); ++v)
      if (outside.data[v] > reach) fraction.data[v] = 0.0f;
  }
  summary.voxels = countSet(label);
  summary.lumen_level = levels.lumen;
  summary.background_level = levels.background;
  result.label = std::move(label);
  result.fraction = std::move(fraction);
  return result;
}

namespace {


// Marching tetrahedra on the Kuhn (Freudenthal) subdivision: each voxel cube split into
// six tetrahedra along its main diagonal, the same diagonal in every cube, so faces match
// between cubes and no case is ambiguous.
TriangleMesh marchingTetrahedra(const ImageF& f, double level) {
  const ImageGeometry& g = f.geometry;
  TriangleMesh mesh;
  std::unordered_map<std::uint64_t, int> edge_vertex;
  auto corner = [&](int i, int j, int k) { return static_cast<std::uint64_t>(g.linearIndex(i, j, k)); };
  auto vertexOn = [&](std::uint64_t a, std::uint64_t b, const Vec3& ia, const Vec3& ib, double va, double vb) {
    const std::uint64_t key = a < b ? (a << 32 | b) : (b << 32 | a);
    auto [it, inserted] = edge_vertex.try_emplace(key, static_cast<int>(mesh.points.size()));
    if (inserted) {
      // Kept off the grid nodes so that no two edge points of a tetrahedron coincide.
      const double t = std::clamp((level - va) / (vb - va), 1e-3, 1.0 - 1e-3);
      mesh.points.push_back(g.indexToPhysical(ia + t * (ib - ia)));
    }
    return it->second;
  };
  auto addTriangle = [&](int a, int b, int c, const Vec3& outward) {
    const Vec3 n = (mesh.points[b] - mesh.points[a]).cross(mesh.points[c] - mesh.points[a]);
    if (n.dot(outward) < 0) std::swap(b, c);
    mesh.cells.push_back({a, b, c});
  };
  static constexpr int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k + 1 < g.size[2]; ++k)
    for (int j = 0; j + 1 < g.size[1]; ++j)
      for (int i = 0; i + 1 < g.size[0]; ++i)
        for (const auto& p : perms) {
          std::array<Vec3, 4> idx;
          idx[0] = Vec3(i, j, k);
          idx[1] = idx[0] + Vec3::Unit(p[0]);
          idx[2] = idx[1] + Vec3::Unit(p[1]);
          idx[3] = Vec3(i + 1, j + 1, k + 1);
          std::array<std::uint64_t, 4> id;
          std::array<double, 4> val;
          std::array<bool, 4> in;
          int inside = 0;
          for (int q = 0; q < 4; ++q) {
            const int a = static_cast<int>(idx[q].x()), b = static_cast<int>(idx[q].y()),
                      c = static_cast<int>(idx[q].z());
            id[q] = corner(a, b, c);
            val[q] = f.at(a, b, c);
            in[q] = val[q] >= level;
            inside += in[q];
          }
          if (inside == 0 || inside == 4) continue;
          std::vector<int> ins, outs;
          for (int q = 0; q < 4; ++q) (in[q] ? ins : outs).push_back(q);
          Vec3 cin = Vec3::Zero(), cout = Vec3::Zero();
          for (int q : ins) cin += g.indexToPhysical(idx[q]) / static_cast<double>(ins.size());
          for (int q : outs) cout += g.indexToPhysical(idx[q]) / static_cast<double>(outs.size());
          const Vec3 outward = cout - cin;
          auto e = [&](int a, int b) { return vertexOn(id[a], id[b], idx[a], idx[b], val[a], val[b]); };
          if (ins.size() == 1 || outs.size() == 1) {
            const int lone = ins.size() == 1 ? ins[0] : outs[0];
            const std::vector<int>& others = ins.size() == 1 ? outs : ins;
            addTriangle(e(lone, others[0]), e(lone, others[1]), e(lone, others[2]), outward);
          } else {
            // Quad in0-out0, in0-out1, in1-out1, in1-out0 (a cycle around the tetrahedron).
            const int a = e(ins[0], outs[0]), b = e(ins[0], outs[1]), c = e(ins[1], outs[1]),
                      d = e(ins[1], outs[0]);
            addTriangle(a, b, c, outward);
            addTriangle(a, c, d, outward);
          }
        }
  return mesh;
}

// Keeps the triangles of the largest edge-connected piece (the seed's lumen; specks of
// fraction elsewhere would otherwise become separate little surfaces).
TriangleMesh largestPiece(const TriangleMesh& m) {
  std::vector<int> parent(m.points.size());
  for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& c : m.cells)
    for (int q = 1; q < 3; ++q) {
      const int a = find(c[0]), b = find(c[q]);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  std::vector<int> count(m.points.size(), 0);
  for (const auto& c : m.cells) ++count[find(c[0])];
  const int best = static_cast<int>(std::max_element(count.begin(), count.end()) - count.begin());
  TriangleMesh out;
  std::vector<int> remap(m.points.size(), -1);
  for (const auto& c : m.cells) {
    if (find(c[0]) != best) continue;
    std::array<int, 3> t{};
    for (int q = 0; q < 3; ++q) {
      if (remap[c[q]] < 0) remap[c[q]] = static_cast<int>(out.points.size()), out.points.push_back(m.points[c[q]]);
      t[q] = remap[c[q]];
    }
    out.cells.push_back(t);
  }
  return out;
}

}  // namespace

TriangleMesh lumenSurface(const ImageF& fraction, const LumenSurfaceOptions& options) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("surface", p);
  if (fraction.components != 1 || fraction.geometry.dimension != 3)
    throw InvalidInput("lumen fraction", "is not a 3D scalar image");
  TriangleMesh mesh = marchingTetrahedra(fraction, 0.5);
  if (mesh.cells.empty()) throw InvalidInput("lumen fraction", "has no lumen surface (no 0.5 crossing)");
  mesh = largestPiece(mesh);
  if (options.remesh_iterations > 0) {
    // Border edges (where the lumen leaves the field of view) are constrained: the open
    // ends stay on the image's border.
    mesh = cgal::remeshKeepingBorder(mesh, options.edge_mm, options.remesh_iterations);
  }
  if (auto p = checkManifoldSurface(mesh); !p.empty())
    throw InvalidInput("lumen surface", "after remeshing: " + p);
  return mesh;
}

}  // namespace arteria::segmentation
