#include "segmentation/surface_refine.hpp"

#include <Eigen/Dense>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "core/box_edge.hpp"
#include "core/error.hpp"
#include "distance/mesh_distance.hpp"

namespace arteria::segmentation {

namespace {

// Cells of side `cell` (mm) holding indices of points: neighbours within `cell` of a point
// are in the 27 cells around it. Built sequentially, so iteration order is fixed.
class PointHash {
 public:
  PointHash(const std::vector<Vec3>& points, double cell) : cell_(cell) {
    for (std::size_t i = 0; i < points.size(); ++i) cells_[key(points[i])].push_back(static_cast<int>(i));
  }
  template <class F>
  void forNear(const Vec3& p, F&& f) const {
    const std::array<long, 3> c = cellOf(p);
    for (long dz = -1; dz <= 1; ++dz)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dx = -1; dx <= 1; ++dx) {
          auto it = cells_.find(pack({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it != cells_.end())
            for (int i : it->second) f(i);
        }
  }

 private:
  std::array<long, 3> cellOf(const Vec3& p) const {
    return {static_cast<long>(std::floor(p[0] / cell_)), static_cast<long>(std::floor(p[1] / cell_)),
            static_cast<long>(std::floor(p[2] / cell_))};
  }
  static long pack(const std::array<long, 3>& c) {
    return ((c[0] & 0x1FFFFF) << 42) | ((c[1] & 0x1FFFFF) << 21) | (c[2] & 0x1FFFFF);
  }
  long key(const Vec3& p) const { return pack(cellOf(p)); }
  double cell_;
  std::unordered_map<long, std::vector<int>> cells_;
};

struct Sample {
  double d, value;
};

struct VertexFit {
  bool ok = false;
  double offset = 0;  // of the lumen edge from the current surface, mm
  double wall_level = 0;  // W, image units
  double band_mm = 0;     // h, the dark band's width
};

constexpr double kStep = 0.05;  // offset search step (mm); band widths are multiples of it

// What a vertex's fits need of its samples, built once per pass and shared by both fits
// (free and fixed wall level). With a the edge response at edge position m (a = G(d − m·step))
// the normal equations need per m only Σa, Σa², Σy·a, and per pair of edges (lumen edge k,
// band width w) Σa_k·a_{k+w}: everything else is a sum of those.
struct Profile {
  int n = 0;  // offsets k·step for k in [−n, n]; n = 0: too few samples
  int w_lo = 0, w_hi = 0, w_step = 5;  // band widths w·step, every 0.25 mm
  int m_lo = 0;
  double count = 0, sy = 0, yy = 0;
  std::vector<double> sa, saa, sya;  // per edge position m − m_lo
  std::vector<double> sac;           // per (k, w), k-major
};

Profile makeProfile(const std::vector<Sample>& s, const BoxEdge& response, const SurfaceRefineOptions& o,
                    double range_mm) {
  Profile p;
  if (s.size() < 8) return p;
  p.n = static_cast<int>(std::ceil(range_mm / kStep));
  p.w_lo = static_cast<int>(std::lround(o.wall_mm / kStep));
  p.w_hi = static_cast<int>(std::lround((o.wall_mm + o.extra_dark_mm) / kStep));
  p.m_lo = -p.n;
  const int m_hi = p.n + p.w_hi;
  const std::size_t ns = s.size(), nm = static_cast<std::size_t>(m_hi - p.m_lo + 1);
  std::vector<double> edge(nm * ns);
  for (int m = p.m_lo; m <= m_hi; ++m)
    for (std::size_t i = 0; i < ns; ++i)
      edge[(m - p.m_lo) * ns + i] = response(s[i].d - m * kStep);
  p.count = static_cast<double>(ns);
  for (const Sample& x : s) p.sy += x.value, p.yy += x.value * x.value;
  p.sa.assign(nm, 0.0), p.saa.assign(nm, 0.0), p.sya.assign(nm, 0.0);
  for (std::size_t m = 0; m < nm; ++m)
    for (std::size_t i = 0; i < ns; ++i) {
      const double e = edge[m * ns + i];
      p.sa[m] += e, p.saa[m] += e * e, p.sya[m] += e * s[i].value;
    }
  for (int k = -p.n; k <= p.n; ++k) {
    const std::size_t ka = static_cast<std::size_t>(k - p.m_lo);
    const double* a = &edge[ka * ns];
    for (int w = p.w_lo; w <= p.w_hi; w += p.w_step) {
      const double* c = &edge[(ka + static_cast<std::size_t>(w)) * ns];
      double sac = 0;
      for (std::size_t i = 0; i < ns; ++i) sac += a[i] * c[i];
      p.sac.push_back(sac);
    }
  }
  return p;
}

// Sub-step shift of a minimum at the middle of three samples `step` apart (l, c, r) to the
// vertex of the parabola through them; 0 where they do not curve upwards or one is not finite.
double parabolaShift(double l, double c, double r, double step) {
  if (!std::isfinite(l) || !std::isfinite(r) || !(l - 2 * c + r > 0)) return 0.0;
  return 0.5 * step * (l - r) / (l - 2 * c + r);
}

// A trial's normal equations split into the unknowns (L, B), fitted, and W, given: M (L, B)
// = rhs − W·a.
struct WallSplit {
  Eigen::Matrix2d M;
  Eigen::Vector2d a, rhs;
  WallSplit(const Eigen::Matrix3d& A, const Eigen::Vector3d& b) : a(A(0, 1), A(2, 1)), rhs(b[0], b[2]) {
    M << A(0, 0), A(0, 2), A(2, 0), A(2, 2);
  }
};

// The normal equations of one trial (lumen edge at offset index k, band width w) for the
// levels (L, W, B): rows (1 − a, a − c, c) for lumen, dark band, outer tissue, with a the
// lumen edge's response and c the band's far edge's. Called for every pair (k, w) of
// `p`, in the profile's order: f(k, w, A, b).
template <class F>
void forEachTrial(const Profile& p, F&& f) {
  std::size_t pair = 0;
  for (int k = -p.n; k <= p.n; ++k) {
    const std::size_t ka = static_cast<std::size_t>(k - p.m_lo);
    for (int w = p.w_lo; w <= p.w_hi; w += p.w_step, ++pair) {
      const std::size_t kc = ka + static_cast<std::size_t>(w);
      const double sac = p.sac[pair];
      Eigen::Matrix3d A;
      A(0, 0) = p.count - 2 * p.sa[ka] + p.saa[ka];
      A(0, 1) = A(1, 0) = p.sa[ka] - p.sa[kc] - p.saa[ka] + sac;
      A(0, 2) = A(2, 0) = p.sa[kc] - sac;
      A(1, 1) = p.saa[ka] - 2 * sac + p.saa[kc];
      A(1, 2) = A(2, 1) = sac - p.saa[kc];
      A(2, 2) = p.saa[kc];
      // A small ridge keeps the system solvable when one tissue is barely seen (no voxel
      // beyond the band, say).
      A.diagonal().array() += 1e-6;
      const Eigen::Vector3d b(p.sy - p.sya[ka], p.sya[ka] - p.sya[kc], p.sya[kc]);
      f(k, w, A, b);
    }
  }
}

// Offset of the lumen edge (variable projection: for each trial offset and dark-band width
// the levels L, W, B are a linear least-squares problem). The dark band beyond the lumen
// edge is the wall plus whatever dark tissue lies on it (the phantom's collar and strap;
// fat, a stent): its width is searched too, from the wall to the wall plus `extra_dark_mm`,
// so that the band's far edge does not pull the lumen edge.
//
// With `band_mm` finite only that band width (the nearest searched) is tried.
// With `wall_level` finite, W is fixed to it: where the normal runs along a grid axis every
// voxel column sees the wall at the same phase, and the offset, the band's width and its
// level cannot all be told apart from the two partial-volume voxels across a thin wall.
VertexFit fitVertex(const Profile& p, double wall_level = NAN, double band_mm = NAN) {
  const bool fixed_w = std::isfinite(wall_level);
  // A given band width: the nearest one searched.
  const int only_w = std::isfinite(band_mm)
                         ? p.w_lo + p.w_step * std::clamp(static_cast<int>(std::lround((band_mm / kStep - p.w_lo) / p.w_step)),
                                                          0, (p.w_hi - p.w_lo) / p.w_step)
                         : -1;
  VertexFit out;
  const int n = p.n;
  if (n == 0) return out;
  std::vector<double> rss(2 * n + 1, INFINITY), level(2 * n + 1, 0.0), band(2 * n + 1, 0.0);
  forEachTrial(p, [&](int k, int w, const Eigen::Matrix3d& A, const Eigen::Vector3d& b) {
    if (only_w >= 0 && w != only_w) return;
    double r, lumen, wall;
    if (fixed_w) {
      // Unknowns L, B against y − W·(a − c).
      const WallSplit s(A, b);
      const Eigen::Vector2d rhs = s.rhs - wall_level * s.a;
      const Eigen::Vector2d lev = s.M.ldlt().solve(rhs);
      lumen = lev[0], wall = wall_level;
      r = p.yy - 2 * wall_level * b[1] + wall_level * wall_level * A(1, 1) - lev.dot(rhs);
    } else {
      const Eigen::Vector3d lev = A.ldlt().solve(b);
      lumen = lev[0], wall = lev[1];
      r = p.yy - lev.dot(b);
    }
    if (!(lumen > wall)) return;  // the lumen is the bright side
    r = std::max(0.0, r);
    if (r < rss[k + n]) rss[k + n] = r, level[k + n] = wall, band[k + n] = w * kStep;
  });
  double best = INFINITY;
  int best_k = 0;
  for (int k = -n; k <= n; ++k)
    if (rss[k + n] < best) best = rss[k + n], best_k = k;
  // No bright-lumen fit, or a minimum at the edge of the search range: no edge located.
  if (!std::isfinite(best) || best_k == -n || best_k == n) return out;
  double offset = best_k * kStep;
  offset += parabolaShift(rss[best_k + n - 1], rss[best_k + n], rss[best_k + n + 1], kStep);
  out.ok = true;
  out.offset = offset;
  out.wall_level = level[best_k + n];
  out.band_mm = band[best_k + n];
  return out;
}

// The vertex's residual as a function of the wall level W, at each W of `grid`: for each
// trial offset and band width the residual with L and B fitted is a quadratic in W, and the
// curve is their lower envelope (bright-lumen fits only). Pooled over a neighbourhood it
// gives the W the neighbourhood's data support jointly (a profile likelihood), where the
// median of each vertex's own fitted W inherits the noise bias of a poorly determined
// parameter (docs/segmentation.md).
std::vector<double> wallCurve(const Profile& p, const std::vector<double>& grid) {
  std::vector<double> curve(grid.size(), INFINITY);
  if (p.n == 0) return curve;
  forEachTrial(p, [&](int, int, const Eigen::Matrix3d& A, const Eigen::Vector3d& b3) {
    const WallSplit s(A, b3);
    const Eigen::Vector2d &a = s.a, &b = s.rhs;
    const auto ldlt = s.M.ldlt();
    const Eigen::Vector2d mb = ldlt.solve(b), ma = ldlt.solve(a);
    // r(W) = c0 + c1·W + c2·W², and the lumen level L(W) = mb[0] − W·ma[0].
    const double c0 = p.yy - b.dot(mb), c1 = -2 * b3[1] + 2 * a.dot(mb), c2 = A(1, 1) - a.dot(ma);
    for (std::size_t j = 0; j < grid.size(); ++j) {
      const double W = grid[j];
      if (!(mb[0] - W * ma[0] > W)) continue;
      curve[j] = std::min(curve[j], std::max(0.0, c0 + W * (c1 + W * c2)));
    }
  });
  return curve;
}

// Gaussian-weighted mean (sigma `radius_mm`, cut at 3 sigma) of `value` over the points
// with weight[i] > 0 near each point; NaN where none is near. radius 0: the values as they
// are (NaN where unweighted).
std::vector<double> smoothOverSurface(const std::vector<Vec3>& points, const std::vector<double>& value,
                                      const std::vector<double>& weight, double radius_mm) {
  const std::size_t n = points.size();
  std::vector<double> out(n, NAN);
  if (radius_mm <= 0) {
    for (std::size_t v = 0; v < n; ++v) out[v] = weight[v] > 0 ? value[v] : NAN;
    return out;
  }
  const PointHash hash(points, 3 * radius_mm);
  tbb::parallel_for(std::size_t{0}, n, [&](std::size_t v) {
    double sw = 0, sx = 0;
    hash.forNear(points[v], [&](int u) {
      if (!(weight[u] > 0)) return;
      const double r2 = (points[u] - points[v]).squaredNorm();
      if (r2 > 9 * radius_mm * radius_mm) return;
      const double w = weight[u] * std::exp(-0.5 * r2 / (radius_mm * radius_mm));
      sw += w;
      sx += w * value[u];
    });
    out[v] = sw > 0 ? sx / sw : NAN;
  });
  return out;
}

// For each point with wanted[i], the W of `grid` minimising the summed wallCurve of the
// points with ok[i] within `radius_mm` (refined by a parabola through its neighbours); NaN
// where none is, or not wanted. Curves are computed only where a wanted point needs them.
std::vector<double> pooledWallLevel(const std::vector<Vec3>& points, const std::vector<Profile>& profiles,
                                    const std::vector<double>& ok, const std::vector<char>& wanted,
                                    const std::vector<double>& grid, double radius_mm) {
  const PointHash hash(points, radius_mm);
  std::vector<char> needed(points.size(), 0);
  for (std::size_t v = 0; v < points.size(); ++v)
    if (wanted[v])
      hash.forNear(points[v], [&](int u) {
        if (ok[u] > 0 && (points[u] - points[v]).norm() <= radius_mm) needed[u] = 1;
      });
  std::vector<std::vector<double>> curves(points.size());
  // Outside a vertex's bright-lumen range its curve is unbounded: take its worst finite
  // value there, so that it neither vetoes nor favours those levels.
  tbb::parallel_for(std::size_t{0}, points.size(), [&](std::size_t u) {
    if (!needed[u]) return;
    curves[u] = wallCurve(profiles[u], grid);
    double worst = 0;
    for (double c : curves[u])
      if (std::isfinite(c)) worst = std::max(worst, c);
    for (double& c : curves[u])
      if (!std::isfinite(c)) c = worst;
  });
  std::vector<double> out(points.size(), NAN);
  tbb::parallel_for(std::size_t{0}, points.size(), [&](std::size_t v) {
    if (!wanted[v]) return;
    std::vector<double> sum(grid.size(), 0.0);
    int near = 0;
    hash.forNear(points[v], [&](int u) {
      if (!(ok[u] > 0) || (points[u] - points[v]).norm() > radius_mm) return;
      for (std::size_t j = 0; j < grid.size(); ++j) sum[j] += curves[u][j];
      ++near;
    });
    if (near == 0) return;
    const std::size_t j = static_cast<std::size_t>(std::min_element(sum.begin(), sum.end()) - sum.begin());
    double level = grid[j];
    if (j > 0 && j + 1 < grid.size()) level += parabolaShift(sum[j - 1], sum[j], sum[j + 1], grid[1] - grid[0]);
    out[v] = level;
  });
  return out;
}

}  // namespace

std::string SurfaceRefineOptions::validate() const {
  if (!(wall_mm > 0)) return "refinement wall thickness must be positive";
  if (!(inner_mm > 0) || !(outer_mm > 0)) return "refinement window must be positive on both sides";
  if (!(patch_mm > 0)) return "refinement patch radius must be positive";
  if (!(wall_level_radius_mm > 0)) return "refinement wall level radius must be positive";
  if (!(max_offset_mm > 0)) return "refinement search range must be positive";
  if (!(smoothing_mm >= 0) || !(fill_mm >= 0)) return "refinement smoothing must be non-negative";
  if (iterations < 0) return "refinement iterations must be non-negative";
  return {};
}

std::vector<Vec3> smoothMotionOverSurface(const std::vector<Vec3>& from, const std::vector<Vec3>& to,
                                          double sigma_mm) {
  if (from.size() != to.size()) throw InvalidInput("motion smoothing", "point counts differ");
  if (!(sigma_mm > 0)) return to;
  const std::vector<double> weight(from.size(), 1.0);
  std::vector<Vec3> out = from;
  for (int a = 0; a < 3; ++a) {
    std::vector<double> motion(from.size());
    for (std::size_t v = 0; v < from.size(); ++v) motion[v] = to[v][a] - from[v][a];
    const std::vector<double> smooth = smoothOverSurface(from, motion, weight, sigma_mm);
    for (std::size_t v = 0; v < from.size(); ++v) out[v][a] += smooth[v];
  }
  return out;
}

std::vector<Vec3> vertexNormals(const TriangleMesh& mesh) {
  std::vector<Vec3> n(mesh.points.size(), Vec3::Zero());
  for (const auto& t : mesh.cells) {
    const Vec3 a = mesh.points[t[0]], b = mesh.points[t[1]], c = mesh.points[t[2]];
    const Vec3 area_normal = 0.5 * (b - a).cross(c - a);  // |.| = area
    for (int k = 0; k < 3; ++k) n[t[k]] += area_normal;
  }
  for (Vec3& v : n)
    if (v.norm() > 0) v.normalize();
  return n;
}

std::vector<Vec3> refineSurface(const ImageF& image, const TriangleMesh& mesh,
                                const SurfaceRefineOptions& o, SurfaceRefineSummary* summary,
                                const VertexTissue* fixed) {
  if (fixed && (fixed->band_mm.size() != mesh.points.size() || fixed->wall_level.size() != mesh.points.size()))
    throw InvalidInput("refinement", "one band width and wall level per vertex expected");
  if (auto p = o.validate(); !p.empty()) throw InvalidOption("refinement", p);
  if (image.components != 1) throw InvalidInput("image", "refinement needs a scalar image");
  const ImageGeometry& g = image.geometry;
  TriangleMesh current = mesh;
  const std::size_t nv = mesh.points.size();
  std::vector<double> total(nv, 0.0);
  std::vector<char> fitted_any(nv, 0);
  VertexTissue last{std::vector<double>(nv, NAN), std::vector<double>(nv, NAN)};  // of each last fit
  // Voxel axes in physical space, scaled by the spacing: the box a voxel averages over.
  std::array<Vec3, 3> box;
  for (int a = 0; a < 3; ++a) box[a] = g.direction.col(a) * (a < g.dimension ? g.spacing[a] : 0.0);
  const double reach = o.wall_mm + o.extra_dark_mm + o.outer_mm;  // window beyond the surface
  const double band = std::max(o.inner_mm, reach);

  for (int pass = 0; pass < o.iterations; ++pass) {
    SignedDistanceOptions so;
    so.sign = SignRule::Pseudonormal;  // open tubes: positive on the normals' side
    const SignedDistanceField sdf(current, so);
    const std::vector<Vec3> normals = vertexNormals(current);
    // Voxels near the surface, in index order.
    auto [lo, hi] = sdf.bounds();
    lo.array() -= band;
    hi.array() += band;
    std::vector<Vec3> centres;
    std::vector<std::size_t> index;
    for (int k = 0; k < g.size[2]; ++k)
      for (int j = 0; j < g.size[1]; ++j)
        for (int i = 0; i < g.size[0]; ++i) {
          const Vec3 c = g.indexToPhysical(Vec3(i, j, k));
          if ((c.array() < lo.array()).any() || (c.array() > hi.array()).any()) continue;
          centres.push_back(c);
          index.push_back(g.linearIndex(i, j, k));
        }
    const std::vector<DistanceQuery> q = sdf.queries(centres);
    std::vector<Vec3> foot;
    std::vector<int> keep;
    for (std::size_t v = 0; v < q.size(); ++v) {
      if (q[v].distance < -o.inner_mm || q[v].distance > reach) continue;
      foot.push_back(q[v].closest);
      keep.push_back(static_cast<int>(v));
    }
    const PointHash hash(foot, o.patch_mm);
    // Each vertex's samples: voxels whose closest surface point lies within the patch.
    std::vector<std::vector<Sample>> samples(nv);
    std::vector<BoxEdge> response(nv, BoxEdge({1, 1, 1}));
    tbb::parallel_for(std::size_t{0}, nv, [&](std::size_t v) {
      const Vec3& p = current.points[v];
      const Vec3& n = normals[v];
      if (n.norm() == 0) return;
      response[v] = BoxEdge({std::abs(n.dot(box[0])), std::abs(n.dot(box[1])), std::abs(n.dot(box[2]))});
      hash.forNear(p, [&](int f) {
        if ((foot[f] - p).norm() > o.patch_mm) return;
        const int v2 = keep[f];
        // Only voxels seen along the normal: beyond an open end (or a fold) the closest
        // point is on the rim and the voxel does not see this vertex's wall profile.
        const Vec3 off = centres[v2] - foot[f];
        if (std::abs(off.dot(n)) < 0.9 * off.norm() - 0.05) return;
        samples[v].push_back({q[v2].distance, image.data[index[v2]]});
      });
    });
    // The first pass searches the whole range; later ones correct what is left (a third).
    const double range = pass == 0 ? o.max_offset_mm : std::max(0.5, o.max_offset_mm / 3);
    std::vector<Profile> profile(nv);
    std::vector<VertexFit> fit(nv);
    tbb::parallel_for(std::size_t{0}, nv, [&](std::size_t v) {
      profile[v] = makeProfile(samples[v], response[v], o, range);
      fit[v] = fitVertex(profile[v]);
    });
    std::vector<double> ok(nv), level(nv);
    for (std::size_t v = 0; v < nv; ++v) level[v] = fit[v].wall_level, ok[v] = fit[v].ok;
    // The wall's level for the final fit of each vertex: the W that the vertices within
    // wall_level_radius_mm support jointly (pooled residual curves over candidate levels
    // spanning the vertices' own fitted W, 5th to 95th percentile, widened).
    std::vector<double> own;
    for (std::size_t v = 0; v < nv; ++v)
      if (ok[v] > 0) own.push_back(level[v]);
    std::vector<double> grid;
    if (!own.empty()) {
      std::sort(own.begin(), own.end());
      const double lo = own[own.size() / 20], hi = own[own.size() - 1 - own.size() / 20];
      const double margin = 0.25 * (hi - lo) + 1e-6;
      constexpr int kLevels = 41;
      for (int j = 0; j < kLevels; ++j) grid.push_back(lo - margin + (hi - lo + 2 * margin) * j / (kLevels - 1));
    }
    // Vertices whose level is given (`fixed`) need no pooling.
    std::vector<char> wanted(nv, 1);
    if (fixed)
      for (std::size_t v = 0; v < nv; ++v) wanted[v] = !std::isfinite(fixed->wall_level[v]);
    std::vector<double> wall_level =
        grid.empty() ? std::vector<double>(nv, NAN)
                     : pooledWallLevel(current.points, profile, ok, wanted, grid, o.wall_level_radius_mm);
    if (fixed)
      for (std::size_t v = 0; v < nv; ++v)
        if (!wanted[v]) wall_level[v] = fixed->wall_level[v];
    tbb::parallel_for(std::size_t{0}, nv, [&](std::size_t v) {
      fit[v] = std::isfinite(wall_level[v]) ? fitVertex(profile[v], wall_level[v], fixed ? fixed->band_mm[v] : NAN)
                                            : VertexFit{};
    });
    std::vector<double> offset(nv);
    for (std::size_t v = 0; v < nv; ++v) offset[v] = fit[v].offset, ok[v] = fit[v].ok;
    std::vector<double> smooth = smoothOverSurface(current.points, offset, ok, o.smoothing_mm);
    // Vertices with no fitted neighbour (between the slices of a sparse protocol) follow
    // the offsets of the fitted vertices further away, else stay.
    if (o.fill_mm > 0) {
      const std::vector<double> fill = smoothOverSurface(current.points, offset, ok, o.fill_mm);
      for (std::size_t v = 0; v < nv; ++v)
        if (!std::isfinite(smooth[v])) smooth[v] = fill[v];
    }
    for (double& x : smooth)
      if (!std::isfinite(x)) x = 0.0;
    for (std::size_t v = 0; v < nv; ++v) {
      current.points[v] += smooth[v] * normals[v];
      total[v] += smooth[v];
      if (fit[v].ok) fitted_any[v] = 1, last.band_mm[v] = fit[v].band_mm, last.wall_level[v] = fit[v].wall_level;
    }
  }
  if (summary) {
    summary->vertices = static_cast<int>(nv);
    summary->vertices_fitted = static_cast<int>(std::count(fitted_any.begin(), fitted_any.end(), 1));
    double a = 0, s = 0;
    for (double t : total) a += std::abs(t), s += t;
    summary->mean_abs_offset_mm = nv ? a / nv : 0;
    summary->mean_signed_offset_mm = nv ? s / nv : 0;
    summary->tissue = std::move(last);
  }
  return current.points;
}

}  // namespace arteria::segmentation
