#include "registration/registration.hpp"

#include <Eigen/CholmodSupport>
#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>
#include <chrono>
#include <cmath>
#include <sstream>

#include "core/error.hpp"
#include "registration/node_multigrid.hpp"

namespace arteria {
namespace {

using registration_detail::deterministicSum;
using registration_detail::dot;
using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Per-axis interpolation tables of one level: working voxel -> lower control node and
// fraction towards the next node.
struct AxisTable {
  int voxels = 1, nodes = 1, spacing = 1;
  std::vector<int> cell;
  std::vector<double> t;
};

AxisTable makeAxis(int voxels, int nodes, int spacing) {
  AxisTable a{voxels, nodes, spacing, std::vector<int>(voxels), std::vector<double>(voxels)};
  for (int v = 0; v < voxels; ++v) {
    int c = v / spacing;
    if (c > nodes - 2) c = std::max(nodes - 2, 0);
    a.cell[v] = c;
    a.t[v] = nodes > 1 ? static_cast<double>(v - c * spacing) / spacing : 0.0;
  }
  return a;
}

// The pyramid and control grid of one level.
struct Level {
  std::array<int, 3> factor{1, 1, 1};   // reference voxels per working voxel
  std::array<int, 3> spacing{1, 1, 1};  // control spacing in working voxels
  std::array<int, 3> nodes{1, 1, 1};
  ImageGeometry working, grid;
  double smoothing_mm = 0;
};

std::vector<Level> planLevels(const ImageGeometry& ref, const RegistrationOptions& o) {
  const int dims = ref.dimension;
  std::array<int, 3> final_vox{1, 1, 1}, halvings{0, 0, 0};
  int max_halvings = 0;
  for (int a = 0; a < dims; ++a) {
    const double sp = ref.spacing[a];
    const double f = o.grid_final < 0 ? -o.grid_final : o.grid_final / sp;
    const double s = o.grid_start < 0 ? -o.grid_start : o.grid_start / sp;
    final_vox[a] = std::max(1, static_cast<int>(std::lround(f)));
    int k = std::max(0, static_cast<int>(std::lround(std::log2(std::max(s / final_vox[a], 1.0)))));
    while (k > 0 && (final_vox[a] << k) > ref.size[a] - 1) --k;  // keep at least one cell
    halvings[a] = k;
    max_halvings = std::max(max_halvings, k);
  }
  std::vector<Level> levels;
  for (int l = 0; l <= max_halvings; ++l) {
    Level L;
    L.working = ref;
    L.grid = ref;
    double coarsest_mm = 0;
    for (int a = 0; a < 3; ++a) {
      const int n = ref.size[a];
      if (a >= dims || n == 1) {
        L.factor[a] = 1;
        L.spacing[a] = 1;
        L.nodes[a] = 1;
        L.working.size[a] = 1;
        L.grid.size[a] = 1;
        continue;
      }
      // Grid g times coarser than the final one; images sampled every g/2 voxels (at least
      // every pyramid_min_step before the final level), so a coarse cell still sees at
      // least 4 (2) samples per axis.
      const int g = 1 << std::min(halvings[a], max_halvings - l);
      const int h = g * final_vox[a];
      L.factor[a] = g > 1 ? std::max(o.pyramid_min_step, g / 2) : 1;
      while (L.factor[a] > 1 && h % L.factor[a] != 0) --L.factor[a];  // whole cells
      L.spacing[a] = h / L.factor[a];
      L.nodes[a] = (n - 1 + h - 1) / h + 1;
      L.working.size[a] = (n - 1) / L.factor[a] + 1;
      L.working.spacing[a] = ref.spacing[a] * L.factor[a];
      L.grid.size[a] = L.nodes[a];
      L.grid.spacing[a] = ref.spacing[a] * h;
      if (g > 1) coarsest_mm = std::max(coarsest_mm, g * ref.spacing[a]);
    }
    L.smoothing_mm = coarsest_mm > 0 ? o.pyramid_smoothing * coarsest_mm : o.final_smoothing_mm;
    levels.push_back(L);
  }
  return levels;
}

// Clamped trilinear sample at continuous index `x` (edge extension); `inside` tells
// whether x lies within half a voxel of the image's voxel centres.
double sampleClamped(const ImageF& img, const Vec3& x, bool* inside) {
  const auto& s = img.geometry.size;
  int i0[3];
  double t[3];
  bool in = true;
  for (int a = 0; a < 3; ++a) {
    if (x[a] < -0.5 || x[a] > s[a] - 0.5) in = false;
    const double c = std::clamp(x[a], 0.0, static_cast<double>(s[a] - 1));
    i0[a] = std::min(static_cast<int>(c), std::max(s[a] - 2, 0));
    t[a] = s[a] > 1 ? c - i0[a] : 0.0;
  }
  *inside = in;
  const std::size_t sx = 1, sy = s[0], sz = static_cast<std::size_t>(s[0]) * s[1];
  const std::size_t base = i0[2] * sz + i0[1] * sy + i0[0];
  const std::size_t dx = s[0] > 1 ? sx : 0, dy = s[1] > 1 ? sy : 0, dz = s[2] > 1 ? sz : 0;
  const float* d = img.data.data() + base;
  const double c00 = d[0] + t[0] * (d[dx] - d[0]);
  const double c10 = d[dy] + t[0] * (d[dy + dx] - d[dy]);
  const double c01 = d[dz] + t[0] * (d[dz + dx] - d[dz]);
  const double c11 = d[dz + dy] + t[0] * (d[dz + dy + dx] - d[dz + dy]);
  const double c0 = c00 + t[1] * (c10 - c00);
  const double c1 = c01 + t[1] * (c11 - c01);
  return c0 + t[2] * (c1 - c0);
}

// One level's least-squares problem. Unknowns per node: D displacement components along
// the reference's index axes (mm), then, with the intensity dimension, s/σ.
class LevelProblem {
 public:
  LevelProblem(const Level& level, const ImageF& reference, const ImageF& floating,
               const RegistrationMasks& masks, const ControlGridTransform* initial,
               const RegistrationOptions& options)
      : level_(level), options_(options) {
    dims_ = reference.geometry.dimension;
    unknowns_ = dims_ + (options.intensity ? 1 : 0);
    gain_ = options.intensity && options.intensity_model == IntensityModel::Gain;
    const auto& w = level.working;
    for (int a = 0; a < 3; ++a)
      axis_[a] = makeAxis(w.size[a], level.nodes[a], level.spacing[a]);
    node_count_ = level.grid.voxelCount();
    voxel_count_ = w.voxelCount();
    slab_axis_ = dims_ == 3 ? 2 : 1;
    buildWorkingImages(reference, floating, masks, initial);
    buildRegulariser();
  }

  std::size_t nodeCount() const { return node_count_; }
  int unknowns() const { return unknowns_; }
  std::size_t size() const { return node_count_ * unknowns_; }

  // Warps F by the current field, forms the per-voxel linearisation; returns the RMS
  // residual over the overlap. `x` holds node values in solver units. `resample` false:
  // only the intensity unknowns changed since the last call, so F∘T and the overlap are
  // kept (the trilinear sampling of F is most of this pass) and only s is formed anew.
  double linearise(const std::vector<double>& x, bool resample = true) {
    const auto& g = level_.working;
    const Mat3 m = g.indexToPhysicalMatrix();
    const Mat3 to_f = floating_->geometry.indexToPhysicalMatrix().inverse();
    const Vec3 f_origin = floating_->geometry.origin;
    const Mat3 mask_to_f = flo_mask_ ? Mat3(flo_mask_->geometry.indexToPhysicalMatrix().inverse())
                                     : Mat3(Mat3::Identity());
    const int B = unknowns_;
    warped_.resize(voxel_count_);
    offset_.resize(voxel_count_);
    valid_.resize(voxel_count_);
    tbb::parallel_for(0, g.size[2], [&](int k) {
      for (int j = 0; j < g.size[1]; ++j)
        for (int i = 0; i < g.size[0]; ++i) {
          const std::size_t v = g.linearIndex(i, j, k);
          double u[4] = {0, 0, 0, 0};
          forCorners(i, j, k, [&](std::size_t n, double wgt, int) {
            for (int c = 0; c < B; ++c) u[c] += wgt * x[n * B + c];
          });
          if (resample) {
            Vec3 q = g.origin + m * Vec3(i, j, k);
            for (int a = 0; a < dims_; ++a) q += g.direction.col(a) * u[a];
            if (!base_u_.empty())
              q += Vec3(base_u_[3 * v], base_u_[3 * v + 1], base_u_[3 * v + 2]);
            bool inside = false;
            warped_[v] = static_cast<float>(sampleClamped(*floating_, to_f * (q - f_origin), &inside));
            if (inside && flo_mask_) {
              const Vec3 mi = mask_to_f * (q - flo_mask_->geometry.origin);
              const auto& ms = flo_mask_->geometry.size;
              int ii[3];
              for (int a = 0; a < 3; ++a)
                ii[a] = std::clamp(static_cast<int>(std::lround(mi[a])), 0, ms[a] - 1);
              inside = flo_mask_->at(ii[0], ii[1], ii[2]) != 0;
            }
            valid_[v] = inside && ref_mask_[v];
          }
          double s = base_s_.empty() ? 0.0 : base_s_[v];
          if (options_.intensity) s += sigma_ * u[dims_];
          offset_[v] = static_cast<float>(s);
        }
    });
    // Symmetric gradient (∇R + ∇(F∘T))/2 along the index axes, per mm; rows of the
    // linearised residual a·δ = r with a = (g, −σ) and r = R − F(T) + s.
    rows_.assign(voxel_count_ * B, 0.0f);
    residual_.assign(voxel_count_, 0.0f);
    tbb::parallel_for(0, g.size[2], [&](int k) {
      for (int j = 0; j < g.size[1]; ++j)
        for (int i = 0; i < g.size[0]; ++i) {
          const std::size_t v = g.linearIndex(i, j, k);
          if (!valid_[v]) continue;
          const int idx[3] = {i, j, k};
          float* row = &rows_[v * B];
          for (int a = 0; a < dims_; ++a) {
            const std::size_t stride = a == 0 ? 1 : a == 1 ? g.size[0] : std::size_t(g.size[0]) * g.size[1];
            const int lo = idx[a] > 0 ? 1 : 0, hi = idx[a] < g.size[a] - 1 ? 1 : 0;
            if (lo + hi == 0) continue;
            const double h = (lo + hi) * g.spacing[a];
            const double gf = (warped_[v + hi * stride] - warped_[v - lo * stride]) / h;
            // Gain: r = R·(1 + G/2) − F(T)·(1 − G/2), whose gradients near the solution agree.
            const double half_gain = gain_ ? 0.5 * offset_[v] : 0.0;
            row[a] = static_cast<float>(0.5 * (ref_grad_[v * dims_ + a] * (1 + half_gain) +
                                               gf * (1 - half_gain)));
          }
          const double mean = 0.5 * (double(reference_[v]) + warped_[v]);
          if (options_.intensity)
            row[dims_] = static_cast<float>(gain_ ? -sigma_ * mean : -sigma_);
          residual_[v] = static_cast<float>(reference_[v] - warped_[v] +
                                            (gain_ ? offset_[v] * mean : offset_[v]));
        }
    });
    valid_count_ = static_cast<std::size_t>(
        deterministicSum(voxel_count_, [&](std::size_t v) { return valid_[v] ? 1.0 : 0.0; }));
    const double ssd = deterministicSum(
        voxel_count_, [&](std::size_t v) { return double(residual_[v]) * residual_[v]; });
    return valid_count_ ? std::sqrt(ssd / valid_count_) : 0.0;
  }

  std::size_t validCount() const { return valid_count_; }
  std::size_t voxelCount() const { return voxel_count_; }

  // Sets σ from the reference gradient over the current overlap (call after the first
  // linearise of the level) so that the intensity column has the spatial columns' scale.
  double chooseIntensityScale() {
    const double g2 = deterministicSum(voxel_count_, [&](std::size_t v) {
      if (!valid_[v]) return 0.0;
      double s = 0;
      for (int a = 0; a < dims_; ++a) s += double(ref_grad_[v * dims_ + a]) * ref_grad_[v * dims_ + a];
      return s;
    });
    // Gain: the column is σ·(R + F(T))/2, so σ = RMS gradient component / RMS intensity.
    const double m2 = gain_ ? deterministicSum(voxel_count_, [&](std::size_t v) {
      if (!valid_[v]) return 0.0;
      const double mean = 0.5 * (double(reference_[v]) + warped_[v]);
      return mean * mean;
    }) : double(valid_count_);
    sigma_ = m2 > 0 && g2 > 0 ? std::sqrt(g2 / (dims_ * m2)) : 1.0;
    return sigma_;
  }
  double intensityScale() const { return sigma_; }

  // TᵀT in stored node blocks (node_multigrid.hpp) on the grid given by `axes`/`nodes`
  // (this level's control grid, or a coarser nested grid of the multigrid hierarchy:
  // trilinear weights of the coarse grid are exactly P applied to the fine ones, so this
  // is the Galerkin coarse data term), and Tᵀr into `rhs` if given.
  //
  // Per control cell the contributions are Σ_v w_c1(v) w_c2(v) a aᵀ; the weights factor
  // per axis, so the sums are accumulated axis by axis over the three distinct products
  // per axis ((1−t)², (1−t)t, t²): ~40 flops per voxel instead of 8×8 B×B outer products.
  // Cells run in slabs along the outermost axis, two colours (slabs of one colour share
  // no node), each slab sequential: the same sums at any thread count.
  void assembleSystem(const std::array<AxisTable, 3>& axes, const std::array<int, 3>& nodes,
                      registration_detail::BlockStorage& blocks, std::vector<double>* rhs) const {
    assemble<true>(axes, nodes, &blocks, rhs);
  }
  // Tᵀr alone on this level's grid (for a step that keeps the previous TᵀT).
  void assembleRhs(std::vector<double>& rhs) const {
    assemble<false>(axis_, level_.nodes, nullptr, &rhs);
  }

  template <bool kMatrix>
  void assemble(const std::array<AxisTable, 3>& axes, const std::array<int, 3>& nodes,
                registration_detail::BlockStorage* blocks_out, std::vector<double>* rhs) const {
    const int B = unknowns_, BB = B * B, K = B * (B + 1) / 2;
    registration_detail::BlockStorage empty;
    registration_detail::BlockStorage& blocks = kMatrix ? *blocks_out : empty;
    const std::size_t count = std::size_t(nodes[0]) * nodes[1] * nodes[2];
    // Not zeroed here but plane by plane in the slabs below, each just before its first
    // sum: in parallel and while in cache. A sequential fill of the 246 MiB at 65³ nodes
    // (with the page faults of first touch) made the final level of a 128³ run 0.25 s
    // (6 %) longer.
    if constexpr (kMatrix) blocks.resize(count * registration_detail::kStoredOffsets * BB);
    if (rhs) rhs->assign(count * B, 0.0);
    int pair_index[4][4];
    for (int p = 0, idx = 0; p < B; ++p)
      for (int q = p; q < B; ++q) pair_index[p][q] = pair_index[q][p] = idx++;
    std::array<std::vector<int>, 3> begin;  // first voxel of each cell per axis
    std::array<int, 3> cells, corners;
    for (int a = 0; a < 3; ++a) {
      cells[a] = std::max(nodes[a] - 1, 1);
      corners[a] = nodes[a] > 1 ? 2 : 1;
      begin[a].assign(cells[a] + 1, axes[a].voxels);
      for (int v = axes[a].voxels - 1; v >= 0; --v) begin[a][axes[a].cell[v]] = v;
      for (int c = cells[a] - 1; c >= 0; --c) begin[a][c] = std::min(begin[a][c], begin[a][c + 1]);
    }
    const auto& g = level_.working;
    const int slab_axis = slab_axis_;
    const int inner_axis = slab_axis == 2 ? 1 : 2;  // in 2D the "inner" axis z has one cell
    const std::size_t sy = nodes[0], sz = std::size_t(nodes[0]) * nodes[1];
    // Node planes across the slab axis are contiguous (in 2D the z extent is 1). Slab s of
    // colour 0 is the first to touch planes 2s and 2s + 1, which no other slab of its
    // colour touches; a last plane beyond them (an even cell count) is zeroed first.
    const std::size_t plane_floats =
        (slab_axis == 2 ? sz : sy) * registration_detail::kStoredOffsets * BB;
    auto zeroPlanes = [&](int first, int last) {
      if constexpr (!kMatrix) return;
      last = std::min(last, nodes[slab_axis] - 1);
      if (first <= last)
        std::fill(blocks.begin() + first * plane_floats,
                  blocks.begin() + (last + 1) * plane_floats, 0.0f);
    };
    zeroPlanes(2 * ((cells[slab_axis] + 1) / 2), nodes[slab_axis] - 1);
    for (int colour = 0; colour < 2; ++colour) {
      const int slabs = (cells[slab_axis] - colour + 1) / 2;
      tbb::parallel_for(0, slabs, [&](int s_idx) {
        std::array<int, 3> cell{0, 0, 0};
        cell[slab_axis] = 2 * s_idx + colour;
        if (colour == 0) zeroPlanes(cell[slab_axis], cell[slab_axis] + 1);
        double sxyz[3][3][3][10], sxy[3][3][10], sx[3][10];
        double gxyz[2][2][2][4], gxy[2][2][4], gx[2][4];
        for (cell[inner_axis] = 0; cell[inner_axis] < cells[inner_axis]; ++cell[inner_axis])
          for (cell[0] = 0; cell[0] < cells[0]; ++cell[0]) {
            if constexpr (kMatrix) std::fill(&sxyz[0][0][0][0], &sxyz[0][0][0][0] + 270, 0.0);
            std::fill(&gxyz[0][0][0][0], &gxyz[0][0][0][0] + 32, 0.0);
            bool any = false;
            for (int k = begin[2][cell[2]]; k < begin[2][cell[2] + 1]; ++k) {
              if constexpr (kMatrix) std::fill(&sxy[0][0][0], &sxy[0][0][0] + 90, 0.0);
              std::fill(&gxy[0][0][0], &gxy[0][0][0] + 16, 0.0);
              for (int j = begin[1][cell[1]]; j < begin[1][cell[1] + 1]; ++j) {
                if constexpr (kMatrix) std::fill(&sx[0][0], &sx[0][0] + 30, 0.0);
                std::fill(&gx[0][0], &gx[0][0] + 8, 0.0);
                bool row_any = false;
                for (int i = begin[0][cell[0]]; i < begin[0][cell[0] + 1]; ++i) {
                  const std::size_t v = g.linearIndex(i, j, k);
                  if (!valid_[v]) continue;
                  row_any = true;
                  const float* a = &rows_[v * B];
                  const double t = axes[0].t[i], w[2] = {1 - t, t};
                  const double pw[3] = {w[0] * w[0], w[0] * w[1], w[1] * w[1]};
                  if constexpr (kMatrix) {
                    double q[10];
                    for (int p = 0, idx = 0; p < B; ++p)
                      for (int r = p; r < B; ++r) q[idx++] = double(a[p]) * a[r];
                    for (int x = 0; x < 3; ++x)
                      for (int e = 0; e < K; ++e) sx[x][e] += pw[x] * q[e];
                  }
                  if (rhs) {
                    const double res = residual_[v];
                    for (int x = 0; x < 2; ++x)
                      for (int p = 0; p < B; ++p) gx[x][p] += w[x] * a[p] * res;
                  }
                }
                if (!row_any) continue;
                any = true;
                const double t = axes[1].t[j], w[2] = {1 - t, t};
                const double pw[3] = {w[0] * w[0], w[0] * w[1], w[1] * w[1]};
                if constexpr (kMatrix)
                  for (int y = 0; y < 3; ++y)
                    for (int x = 0; x < 3; ++x)
                      for (int e = 0; e < K; ++e) sxy[y][x][e] += pw[y] * sx[x][e];
                for (int y = 0; y < 2; ++y)
                  for (int x = 0; x < 2; ++x)
                    for (int p = 0; p < B; ++p) gxy[y][x][p] += w[y] * gx[x][p];
              }
              const double t = axes[2].t[k], w[2] = {1 - t, t};
              const double pw[3] = {w[0] * w[0], w[0] * w[1], w[1] * w[1]};
              if constexpr (kMatrix)
                for (int z = 0; z < 3; ++z)
                  for (int y = 0; y < 3; ++y)
                    for (int x = 0; x < 3; ++x)
                      for (int e = 0; e < K; ++e) sxyz[z][y][x][e] += pw[z] * sxy[y][x][e];
              for (int z = 0; z < 2; ++z)
                for (int y = 0; y < 2; ++y)
                  for (int x = 0; x < 2; ++x)
                    for (int p = 0; p < B; ++p) gxyz[z][y][x][p] += w[z] * gxy[y][x][p];
            }
            if (!any) continue;
            // Scatter: corner pair (c1, c2) with c2 − c1 a stored (forward) offset.
            const std::size_t base = cell[2] * sz + cell[1] * sy + cell[0];
            for (int z1 = 0; z1 < corners[2]; ++z1)
              for (int y1 = 0; y1 < corners[1]; ++y1)
                for (int x1 = 0; x1 < corners[0]; ++x1) {
                  const std::size_t n1 = base + z1 * sz + y1 * sy + x1;
                  if (rhs)
                    for (int p = 0; p < B; ++p) (*rhs)[n1 * B + p] += gxyz[z1][y1][x1][p];
                  if constexpr (!kMatrix) continue;
                  for (int z2 = 0; z2 < corners[2]; ++z2)
                    for (int y2 = 0; y2 < corners[1]; ++y2)
                      for (int x2 = 0; x2 < corners[0]; ++x2) {
                        const int o = 9 * (z2 - z1 + 1) + 3 * (y2 - y1 + 1) + (x2 - x1 + 1);
                        if (o < 13) continue;
                        const double* e = sxyz[z1 + z2][y1 + y2][x1 + x2];
                        float* blk = &blocks[(n1 * registration_detail::kStoredOffsets + o - 13) * BB];
                        for (int p = 0; p < B; ++p)
                          for (int r = 0; r < B; ++r)
                            blk[p * B + r] += static_cast<float>(e[pair_index[p][r]]);
                      }
                }
          }
      });
    }
  }

  // Per-axis interpolation tables of a grid nested in this level's control grid,
  // `factor` times coarser per axis.
  std::array<AxisTable, 3> axesFor(const std::array<int, 3>& nodes,
                                   const std::array<int, 3>& factor) const {
    std::array<AxisTable, 3> axes;
    for (int a = 0; a < 3; ++a)
      axes[a] = makeAxis(level_.working.size[a], nodes[a], level_.spacing[a] * factor[a]);
    return axes;
  }
  const std::array<AxisTable, 3>& axes() const { return axis_; }
  const std::array<int, 3>& nodes() const { return level_.nodes; }

  // The regulariser's node matrix ΔᵀΔ (row-major, scalar per node) and its mean diagonal.
  const Eigen::SparseMatrix<double, Eigen::RowMajor>& laplacianSquared() const { return lap2_; }
  double laplacianDiagonalMean() const { return lap2_diag_mean_; }
  // Per-unknown regulariser weight: 1 for displacement, intensity_smoothness for s.
  double componentWeight(int c) const {
    return c < dims_ ? 1.0 : options_.intensity_smoothness;
  }

  // y += scale · (ΔᵀΔ ⊗ W) x
  void addRegulariser(double scale, const std::vector<double>& x, std::vector<double>& y) const {
    const int B = unknowns_;
    tbb::parallel_for(std::size_t{0}, node_count_, [&](std::size_t n) {
      double acc[4] = {0, 0, 0, 0};
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(lap2_, n); it; ++it)
        for (int c = 0; c < B; ++c) acc[c] += it.value() * x[it.col() * B + c];
      for (int c = 0; c < B; ++c) y[n * B + c] += scale * componentWeight(c) * acc[c];
    });
  }

  // Node stencil neighbour: node n shifted by (dx, dy, dz), or -1 if off the grid.
  long neighbour(std::size_t n, int dx, int dy, int dz) const {
    const auto& s = level_.nodes;
    const int i = n % s[0], j = (n / s[0]) % s[1], k = n / (std::size_t(s[0]) * s[1]);
    const int ii = i + dx, jj = j + dy, kk = k + dz;
    if (ii < 0 || jj < 0 || kk < 0 || ii >= s[0] || jj >= s[1] || kk >= s[2]) return -1;
    return (static_cast<long>(kk) * s[1] + jj) * s[0] + ii;
  }

  int dims() const { return dims_; }

 private:
  template <class F>
  void forCorners(int i, int j, int k, F&& f) const {
    const auto& s = level_.nodes;
    const int ci = axis_[0].cell[i], cj = axis_[1].cell[j], ck = axis_[2].cell[k];
    const double wx[2] = {1 - axis_[0].t[i], axis_[0].t[i]};
    const double wy[2] = {1 - axis_[1].t[j], axis_[1].t[j]};
    const double wz[2] = {1 - axis_[2].t[k], axis_[2].t[k]};
    const std::size_t base = (static_cast<std::size_t>(ck) * s[1] + cj) * s[0] + ci;
    const std::size_t sy = s[0], sz = static_cast<std::size_t>(s[0]) * s[1];
    for (int dz = 0; dz < (s[2] > 1 ? 2 : 1); ++dz)
      for (int dy = 0; dy < (s[1] > 1 ? 2 : 1); ++dy)
        for (int dx = 0; dx < (s[0] > 1 ? 2 : 1); ++dx) {
          const double w = wx[dx] * wy[dy] * wz[dz];
          if (w == 0) continue;
          f(base + dz * sz + dy * sy + dx, w, dx | (dy << 1) | (dz << 2));
        }
  }

  void buildWorkingImages(const ImageF& reference, const ImageF& floating,
                          const RegistrationMasks& masks, const ControlGridTransform* initial) {
    const auto& w = level_.working;
    const double sigma = level_.smoothing_mm;
    // The reference smoothed only at the working voxels; the floating image whole, as it
    // is sampled at the warped positions.
    reference_ = gaussianSmoothSampled(reference, sigma, level_.factor).data;
    if (sigma > 0) {
      floating_smoothed_ = gaussianSmooth(floating, sigma);
      floating_ = &floating_smoothed_;
    } else {
      floating_ = &floating;
    }
    flo_mask_ = masks.floating;
    ref_mask_.resize(voxel_count_);
    const auto& f = level_.factor;
    for (int k = 0; k < w.size[2]; ++k)
      for (int j = 0; j < w.size[1]; ++j)
        for (int i = 0; i < w.size[0]; ++i)
          ref_mask_[w.linearIndex(i, j, k)] =
              !masks.reference || masks.reference->at(i * f[0], j * f[1], k * f[2]);
    ref_grad_.assign(voxel_count_ * dims_, 0.0f);
    for (int k = 0; k < w.size[2]; ++k)
      for (int j = 0; j < w.size[1]; ++j)
        for (int i = 0; i < w.size[0]; ++i) {
          const std::size_t v = w.linearIndex(i, j, k);
          const int idx[3] = {i, j, k};
          for (int a = 0; a < dims_; ++a) {
            const std::size_t stride = a == 0 ? 1 : a == 1 ? w.size[0] : std::size_t(w.size[0]) * w.size[1];
            const int lo = idx[a] > 0 ? 1 : 0, hi = idx[a] < w.size[a] - 1 ? 1 : 0;
            if (lo + hi == 0) continue;
            ref_grad_[v * dims_ + a] = static_cast<float>(
                (reference_[v + hi * stride] - reference_[v - lo * stride]) / ((lo + hi) * w.spacing[a]));
          }
        }
    if (initial) {
      base_u_.resize(3 * voxel_count_);
      base_s_.resize(voxel_count_);
      tbb::parallel_for(0, w.size[2], [&](int k) {
        for (int j = 0; j < w.size[1]; ++j)
          for (int i = 0; i < w.size[0]; ++i) {
            const std::size_t v = w.linearIndex(i, j, k);
            const Vec3 p = w.indexToPhysical(Vec3(i, j, k));
            const Vec3 u = initial->displacementAt(p);
            for (int c = 0; c < 3; ++c) base_u_[3 * v + c] = static_cast<float>(u[c]);
            base_s_[v] = static_cast<float>(initial->intensityOffsetAt(p));
          }
      });
    }
  }

  // Δ: per node, Σ_a w_a (x[n+a] − 2 x[n] + x[n−a]) with a missing neighbour mirrored
  // (so only constants are in the null space); w_a = (h_min / h_a)² for anisotropic grids.
  void buildRegulariser() {
    const auto& s = level_.nodes;
    double hmin = 1e300;
    for (int a = 0; a < dims_; ++a)
      if (s[a] > 1) hmin = std::min(hmin, level_.grid.spacing[a]);
    std::array<double, 3> weight{0, 0, 0};
    for (int a = 0; a < dims_; ++a) weight[a] = std::pow(hmin / level_.grid.spacing[a], 2);
    auto lap2 = registration_detail::mirroredLaplacianSquared(s, weight);
    lap2_.swap(lap2);  // Eigen's SparseMatrix has no move assignment: swap, not copy
    double sum = 0;
    for (std::size_t n = 0; n < node_count_; ++n) sum += lap2_.coeff(n, n);
    lap2_diag_mean_ = sum / node_count_;
  }

  const Level& level_;
  const RegistrationOptions& options_;
  int dims_ = 3, unknowns_ = 4, slab_axis_ = 2;
  bool gain_ = false;  // the intensity unknown is a relative gain (else an offset)
  std::array<AxisTable, 3> axis_;
  std::size_t node_count_ = 0, voxel_count_ = 0, valid_count_ = 0;
  std::vector<float> reference_, ref_grad_, warped_, offset_, rows_, residual_, base_u_, base_s_;
  std::vector<std::uint8_t> ref_mask_, valid_;
  ImageF floating_smoothed_;
  const ImageF* floating_ = nullptr;
  const LabelImage* flo_mask_ = nullptr;
  double sigma_ = 1.0;
  Eigen::SparseMatrix<double, Eigen::RowMajor> lap2_;
  double lap2_diag_mean_ = 1.0;
};

// Solves (TᵀT + λ ΔᵀΔ⊗W + εI) δ = rhs for one level's iterations.
class LevelSolver {
 public:
  LevelSolver(const LevelProblem& problem, const RegistrationOptions& options)
      : p_(problem),
        options_(options),
        direct_(options.solver == LinearSolver::Cholmod ||
                (options.solver == LinearSolver::Auto &&
                 static_cast<long>(problem.size()) <= options.direct_max_unknowns)),
        multigrid_(!direct_ && options.preconditioner == PcgPreconditioner::Multigrid),
        hierarchy_(problem.nodes(), problem.unknowns(), problem.laplacianSquared(),
                   multigrid_ ? 64 : 1) {}
  const char* name() const { return direct_ ? "cholmod" : "pcg"; }
  const char* preconditioner() const {
    return direct_ ? "" : multigrid_ ? "multigrid" : "block-jacobi";
  }
  int multigridLevels() const { return multigrid_ ? hierarchy_.levels() : 0; }

  // TᵀT (on every multigrid level) and Tᵀr at the current linearisation; with `matrix`
  // false Tᵀr alone, the previous TᵀT and its multigrid set-up (or factor) kept.
  void assemble(std::vector<double>& rhs, bool matrix = true) {
    if (!matrix && assembled_) {
      p_.assembleRhs(rhs);
      return;
    }
    p_.assembleSystem(p_.axes(), p_.nodes(), hierarchy_.op(0).blocks, &rhs);
    for (int m = 1; m < hierarchy_.levels(); ++m)
      p_.assembleSystem(p_.axesFor(hierarchy_.nodes(m), hierarchy_.spacingFactor(m)),
                        hierarchy_.nodes(m), hierarchy_.op(m).blocks, nullptr);
    assembled_ = true;
    finalised_ = false;
  }
  // Mean diagonal of TᵀT over the spatial unknowns (the scale of λ and ε).
  double meanDataDiagonal() const {
    const auto& op = hierarchy_.op(0);
    const int B = op.unknowns, dims = p_.dims();
    const double sum = deterministicSum(op.nodeCount(), [&](std::size_t n) {
      const float* self = &op.blocks[n * registration_detail::kStoredOffsets * B * B];
      double s = 0;
      for (int c = 0; c < dims; ++c) s += self[c * B + c];
      return s;
    });
    return sum / (op.nodeCount() * dims);
  }
  void setRegularisation(double lambda, double epsilon) {
    finalised_ = false;
    std::array<double, 4> weight{};
    for (int c = 0; c < p_.unknowns(); ++c) weight[c] = p_.componentWeight(c);
    hierarchy_.setRegularisation(lambda, epsilon, weight);
  }

  // Returns PCG iterations used (0 for CHOLMOD).
  int solve(const std::vector<double>& rhs, std::vector<double>& delta) {
    if (direct_) return solveDirect(rhs, delta);
    if (!finalised_) hierarchy_.finalise();
    finalised_ = true;  // until the next assembly
    const auto& op = hierarchy_.op(0);
    if (multigrid_)
      return registration_detail::conjugateGradients(
          op, rhs, delta, options_.pcg_relative_tolerance, options_.pcg_max_iterations,
          [&](const std::vector<double>& r, std::vector<double>& z) {
            hierarchy_.vcycle(r, z, options_.multigrid_sweeps);
          });
    return registration_detail::conjugateGradients(
        op, rhs, delta, options_.pcg_relative_tolerance, options_.pcg_max_iterations,
        [&](const std::vector<double>& r, std::vector<double>& z) { hierarchy_.blockJacobi(r, z); });
  }

 private:
  int solveDirect(const std::vector<double>& rhs, std::vector<double>& delta) {
    if (!finalised_) factorise();
    finalised_ = true;  // until the next assembly
    const Eigen::Map<const Eigen::VectorXd> b(rhs.data(), rhs.size());
    const Eigen::VectorXd x = cholmod_.solve(b);
    delta.assign(x.data(), x.data() + x.size());
    return 0;
  }
  void factorise() {
    const auto& op = hierarchy_.op(0);
    const int B = op.unknowns;
    const std::size_t nn = op.nodeCount();
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(nn * registration_detail::kStoredOffsets * B * B);
    // Lower triangle: the forward block (n, o) holds A(n, m) with m ≥ n; A(m, n) = its
    // transpose.
    for (std::size_t n = 0; n < nn; ++n)
      for (int o = 13; o < 27; ++o) {
        const long m = op.neighbour(n, o % 3 - 1, (o / 3) % 3 - 1, o / 9 - 1);
        if (m < 0) continue;
        const float* blk = &op.blocks[(n * registration_detail::kStoredOffsets + o - 13) * B * B];
        for (int r = 0; r < B; ++r)
          for (int c = 0; c < B; ++c)
            if (static_cast<std::size_t>(m) > n || r >= c)
              trip.emplace_back(m * B + r, n * B + c, blk[c * B + r]);
      }
    for (int c = 0; c < B; ++c) {
      const auto& scalar = op.scalar[op.scalar_of_component[c]];
      for (std::size_t n = 0; n < nn; ++n)
        for (registration_detail::SparseRowMajor::InnerIterator it(scalar, n); it; ++it)
          if (static_cast<std::size_t>(it.col()) <= n)
            trip.emplace_back(n * B + c, it.col() * B + c, it.value());
    }
    Eigen::SparseMatrix<double> a(p_.size(), p_.size());
    a.setFromTriplets(trip.begin(), trip.end());
    if (!analysed_) {
      cholmod_.analyzePattern(a);
      analysed_ = true;
    }
    cholmod_.factorize(a);
    if (cholmod_.info() != Eigen::Success) throw Error("registration: CHOLMOD factorisation failed");
  }

  const LevelProblem& p_;
  const RegistrationOptions& options_;
  bool direct_ = false, multigrid_ = false;
  bool assembled_ = false, finalised_ = false;
  registration_detail::NodeMultigrid hierarchy_;
  bool analysed_ = false;
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> cholmod_;
};

// Node values of `from` (on `from_level`'s grid, intensity in intensity units) at the
// nodes of `to_level`: exact, because trilinear grids nest when the spacing halves.
std::vector<double> prolongate(const std::vector<double>& from, const Level& from_level,
                               const Level& to_level, int B) {
  ControlGridTransform scratch;
  scratch.grid = from_level.grid;
  std::vector<double> out(to_level.grid.voxelCount() * B);
  const auto& s = to_level.nodes;
  for (int k = 0; k < s[2]; ++k)
    for (int j = 0; j < s[1]; ++j)
      for (int i = 0; i < s[0]; ++i) {
        const Vec3 idx(double(i) * to_level.grid.spacing[0] / from_level.grid.spacing[0],
                       double(j) * to_level.grid.spacing[1] / from_level.grid.spacing[1],
                       double(k) * to_level.grid.spacing[2] / from_level.grid.spacing[2]);
        const std::size_t n = to_level.grid.linearIndex(i, j, k);
        const auto& fs = from_level.nodes;
        int i0[3];
        double t[3];
        for (int a = 0; a < 3; ++a) {
          const double x = std::clamp(idx[a], 0.0, double(fs[a] - 1));
          i0[a] = std::min(static_cast<int>(x), std::max(fs[a] - 2, 0));
          t[a] = fs[a] > 1 ? x - i0[a] : 0.0;
        }
        for (int c = 0; c < B; ++c) out[n * B + c] = 0;
        for (int corner = 0; corner < 8; ++corner) {
          const int d[3] = {corner & 1, (corner >> 1) & 1, (corner >> 2) & 1};
          double w = 1;
          bool skip = false;
          for (int a = 0; a < 3; ++a) {
            if (d[a] && fs[a] == 1) skip = true;
            w *= d[a] ? t[a] : 1 - t[a];
          }
          if (skip || w == 0) continue;
          const std::size_t m = from_level.grid.linearIndex(i0[0] + d[0], i0[1] + d[1], i0[2] + d[2]);
          for (int c = 0; c < B; ++c) out[n * B + c] += w * from[m * B + c];
        }
      }
  return out;
}

void requireUsable(const ImageF& image, const std::string& name) {
  if (image.empty()) throw InvalidInput(name, "is empty");
  if (image.components != 1) throw InvalidInput(name, "must be a scalar image");
  const std::string g = image.geometry.validate();
  if (!g.empty()) throw InvalidInput(name, g);
  if (hasNonFinite(image)) throw InvalidInput(name, "has NaN or infinite voxels");
  for (int a = 0; a < image.geometry.dimension; ++a)
    if (image.geometry.size[a] < 4)
      throw InvalidInput(name, "needs at least 4 voxels along every axis");
}

void requireMask(const LabelImage* mask, const ImageF& image, const std::string& name) {
  if (!mask) return;
  if (!mask->geometry.sameGrid(image.geometry))
    throw InvalidInput(name, "is not on its image's grid");
  if (std::none_of(mask->data.begin(), mask->data.end(), [](std::uint8_t v) { return v != 0; }))
    throw InvalidInput(name, "is empty");
}

}  // namespace

void validateRegistrationInputs(const ImageF& reference, const ImageF& floating,
                                const RegistrationMasks& masks) {
  requireUsable(reference, "reference image");
  requireUsable(floating, "floating image");
  if (reference.geometry.dimension != floating.geometry.dimension)
    throw InvalidInput("floating image", "is " + std::to_string(floating.geometry.dimension) +
                                             "D but the reference is " +
                                             std::to_string(reference.geometry.dimension) + "D");
  requireMask(masks.reference, reference, "reference mask");
  requireMask(masks.floating, floating, "floating mask");
}

std::string RegistrationOptions::validate() const {
  if (!(lambda > 0) || !std::isfinite(lambda)) return "lambda must be a positive number";
  if (!(field_penalty >= 0) || !std::isfinite(field_penalty)) return "field_penalty must be a non-negative number";
  if (!std::isfinite(grid_start) || grid_start == 0) return "grid_start must be non-zero (mm, or negative voxels)";
  if (!std::isfinite(grid_final) || grid_final == 0) return "grid_final must be non-zero (mm, or negative voxels)";
  if (!(intensity_smoothness > 0)) return "intensity_smoothness must be positive";
  if (!(tolerance_mm > 0)) return "tolerance_mm must be positive";
  if (!(objective_tolerance >= 0 && objective_tolerance < 1))
    return "objective_tolerance must be in [0, 1)";
  if (max_iterations < 1) return "max_iterations must be at least 1";
  if (!(pyramid_smoothing >= 0) || !(final_smoothing_mm >= 0)) return "smoothing must be >= 0";
  if (pcg_max_iterations < 1) return "pcg_max_iterations must be at least 1";
  if (!(pcg_relative_tolerance > 0 && pcg_relative_tolerance < 1))
    return "pcg_relative_tolerance must be in (0, 1)";
  if (multigrid_sweeps < 1) return "multigrid_sweeps must be at least 1";
  if (pyramid_min_step < 1 || pyramid_min_step > 2) return "pyramid_min_step must be 1 or 2";
  if (!(reuse_system_voxels >= 0)) return "reuse_system_voxels must be >= 0";
  return {};
}

std::string RegistrationSummary::briefReport() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(3);
  for (std::size_t l = 0; l < levels.size(); ++l) {
    const auto& L = levels[l];
    s << "level " << l << ": grid " << L.grid_spacing_mm.transpose() << " mm, " << L.nodes[0]
      << "x" << L.nodes[1] << "x" << L.nodes[2] << " nodes, ";
    if (L.solver.empty()) {
      s << "skipped (no overlap)\n";
      continue;
    }
    s << L.iterations << " iterations (" << (L.converged ? "converged" : "not converged")
      << "), " << L.solver;
    if (!L.preconditioner.empty()) s << "+" << L.preconditioner;
    if (L.solver_iterations) s << " " << L.solver_iterations << " its";
    s << ", rms " << (L.rms_residual.empty() ? 0.0 : L.rms_residual.front()) << " -> "
      << (L.rms_residual.empty() ? 0.0 : L.rms_residual.back()) << ", " << L.time_s << " s\n";
  }
  s << "rms residual " << initial_rms_residual << " -> " << final_rms_residual << ", overlap "
    << overlap_fraction << ", " << (converged ? "converged" : "not converged") << ", " << time_s
    << " s";
  if (overlap_lost)
    s << "\nwarning: the overlap became empty at level " << overlap_lost_level
      << " (the transform maps the reference outside the floating image or its mask); the"
         " result is not a registration";
  return s.str();
}

RegistrationResult registerImages(const ImageF& reference, const ImageF& floating,
                                  const RegistrationOptions& options,
                                  const RegistrationMasks& masks,
                                  const ControlGridTransform* initial,
                                  const ProgressCallback& progress) {
  const auto start = Clock::now();
  if (const std::string msg = options.validate(); !msg.empty())
    throw InvalidOption("registration", msg);
  validateRegistrationInputs(reference, floating, masks);

  requireUsable(floating, "floating image");

  const std::vector<Level> levels = planLevels(reference.geometry, options);
  const int dims = reference.geometry.dimension;
  const int B = dims + (options.intensity ? 1 : 0);
  RegistrationResult result;
  auto& summary = result.summary;
  std::vector<double> values;  // node values, intensity component in intensity units
  for (std::size_t l = 0; l < levels.size(); ++l) {
    const auto level_start = Clock::now();
    const Level& level = levels[l];
    if (summary.overlap_lost) {  // nothing left to fit: carry the field to the final grid
      values = prolongate(values, levels[l - 1], level, B);
      LevelSummary skipped;
      skipped.grid_spacing_mm = level.grid.spacing;
      skipped.nodes = level.nodes;
      skipped.working_size = level.working.size;
      skipped.smoothing_mm = level.smoothing_mm;
      summary.levels.push_back(skipped);
      continue;
    }
    LevelProblem problem(level, reference, floating, masks, initial, options);
    values = l == 0 ? std::vector<double>(problem.size(), 0.0)
                    : prolongate(values, levels[l - 1], level, B);
    LevelSolver solver(problem, options);
    LevelSummary ls;
    ls.grid_spacing_mm = level.grid.spacing;
    ls.nodes = level.nodes;
    ls.working_size = level.working.size;
    ls.smoothing_mm = level.smoothing_mm;
    ls.solver = solver.name();
    ls.preconditioner = solver.preconditioner();
    ls.multigrid_levels = solver.multigridLevels();

    // Solver units: the intensity unknown is s/σ.
    std::vector<double> x = values;
    double rms = problem.linearise(x);
    if (l == 0) {
      summary.initial_rms_residual = rms;
      if (problem.validCount() == 0)
        throw InvalidInput("floating image", "does not overlap the reference (or its mask)");
    }
    // The previous level's field maps every sample out of F (or its mask): there is no
    // data term left, so any further "convergence" would be meaningless.
    auto overlapLost = [&] {
      if (problem.validCount() > 0) return false;
      summary.overlap_lost = true;
      summary.overlap_lost_level = static_cast<int>(l);
      return true;
    };
    if (overlapLost()) {
      ls.rms_residual.push_back(rms);
      ls.time_s = secondsSince(level_start);
      summary.levels.push_back(ls);
      continue;
    }
    const double sigma = options.intensity ? problem.chooseIntensityScale() : 1.0;
    if (options.intensity) {
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) x[n * B + dims] /= sigma;
      rms = problem.linearise(x, /*resample=*/false);
    }
    ls.intensity_scale = options.intensity ? sigma : 0.0;
    std::vector<double> rhs, delta, reg;
    double lambda = 0, epsilon = 0, first_decrease = 0;
    double min_voxel_mm = std::numeric_limits<double>::infinity();
    for (int a = 0; a < dims; ++a)
      if (level.working.size[a] > 1) min_voxel_mm = std::min(min_voxel_mm, level.working.spacing[a]);
    double penalty = 0;  // α·d, the field penalty's weight at this level
    auto objective = [&](double r, const std::vector<double>& v) {
      reg.assign(v.size(), 0.0);
      problem.addRegulariser(lambda, v, reg);
      return 0.5 * r * r * problem.validCount() + 0.5 * dot(v, reg) + 0.5 * penalty * dot(v, v);
    };
    for (int it = 0; it < options.max_iterations; ++it) {
      reportProgress(progress, (l + double(it) / options.max_iterations) / levels.size(),
                     "registration level " + std::to_string(l + 1) + "/" +
                         std::to_string(levels.size()));
      ls.rms_residual.push_back(rms);
      // After a step below reuse_system_voxels the system's image gradients have moved by a
      // fraction of a voxel: keep TᵀT, recompute Tᵀr (the fixed point does not change).
      const bool reuse = it > 0 && ls.max_update_mm.back() <= options.reuse_system_voxels * min_voxel_mm;
      solver.assemble(rhs, !reuse);
      ls.reused_systems += reuse;
      if (it == 0) {
        const double d = solver.meanDataDiagonal();
        const double dref = d > 0 ? d : 1.0;
        lambda = options.lambda * dref / problem.laplacianDiagonalMean();
        penalty = options.field_penalty * dref;
        // The ridge keeps the system definite where neither term reaches; the penalty is
        // the same diagonal, with its gradient on the right-hand side below.
        epsilon = 1e-6 * dref + penalty;
        ls.lambda_effective = lambda;
        solver.setRegularisation(lambda, epsilon);
      }
      reg.assign(x.size(), 0.0);
      problem.addRegulariser(lambda, x, reg);
      for (std::size_t i = 0; i < rhs.size(); ++i) rhs[i] -= reg[i] + penalty * x[i];
      ls.solver_iterations += solver.solve(rhs, delta);
      double max_update = 0;
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) {
        double u2 = 0;
        for (int c = 0; c < dims; ++c) u2 += delta[n * B + c] * delta[n * B + c];
        max_update = std::max(max_update, std::sqrt(u2));
      }
      // Gauss-Newton step with backtracking on the objective ½|r|² + ½λ xᵀ(ΔᵀΔ⊗W)x.
      const double before = objective(rms, x);
      ls.objective.push_back(before);
      double step = 1.0;
      for (std::size_t i = 0; i < x.size(); ++i) x[i] += delta[i];
      rms = problem.linearise(x);
      while (objective(rms, x) > before && step > 0.1) {
        step *= 0.5;
        for (std::size_t i = 0; i < x.size(); ++i) x[i] -= step * delta[i];
        rms = problem.linearise(x);
      }
      ls.max_update_mm.push_back(step * max_update);
      const double after = objective(rms, x);
      ++ls.iterations;
      // A step that empties the overlap lowers the objective (no residual left) but fits
      // nothing: stop, and say so instead of reporting convergence.
      if (overlapLost()) break;
      if (after > before) {  // no descent along this step: at the minimum
        for (std::size_t i = 0; i < x.size(); ++i) x[i] -= step * delta[i];
        rms = problem.linearise(x);
        ls.converged = true;
        break;
      }
      // Stalled: this step gained little against the level's first one (a slow drift of
      // weakly determined nodes, not convergence of the fit; docs/registration.md).
      if (it == 0) first_decrease = before - after;
      if (step * max_update < options.tolerance_mm ||
          (it > 0 && before - after <= options.objective_tolerance * first_decrease)) {
        ls.converged = true;
        break;
      }
    }
    ls.rms_residual.push_back(rms);
    ls.objective.push_back(objective(rms, x));
    values = x;
    if (options.intensity)
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) values[n * B + dims] *= sigma;
    if (l + 1 == levels.size() || summary.overlap_lost) {
      summary.final_rms_residual = rms;
      summary.overlap_fraction = double(problem.validCount()) / problem.voxelCount();
    }
    ls.time_s = secondsSince(level_start);
    summary.levels.push_back(ls);
  }
  summary.converged = !summary.overlap_lost &&
                      std::all_of(summary.levels.begin(), summary.levels.end(),
                                  [](const LevelSummary& s) { return s.converged; });

  const Level& last = levels.back();
  auto& t = result.transform;
  t = ControlGridTransform::identity(last.grid);
  if (options.intensity) t.intensity_model = options.intensity_model;
  for (std::size_t n = 0; n < t.displacement_mm.size(); ++n) {
    Vec3 u = Vec3::Zero();
    for (int a = 0; a < dims; ++a) u += last.grid.direction.col(a) * values[n * B + a];
    if (options.intensity) t.intensity_offset[n] = values[n * B + dims];
    if (initial) {
      const Vec3 p = last.grid.indexToPhysical(Vec3(n % last.nodes[0], (n / last.nodes[0]) % last.nodes[1],
                                                    n / (std::size_t(last.nodes[0]) * last.nodes[1])));
      u += initial->displacementAt(p);
      t.intensity_offset[n] += initial->intensityOffsetAt(p);
    }
    t.displacement_mm[n] = u;
  }
  summary.time_s = secondsSince(start);
  reportProgress(progress, 1.0, "registration done");
  return result;
}

SeriesRegistrationResult registerSeries(const ImageSeries& series, int reference_frame,
                                        const RegistrationOptions& options,
                                        const LabelImage* mask, const ProgressCallback& progress) {
  const int frames = static_cast<int>(series.frameCount());
  if (frames == 0) throw InvalidInput("series", "has no frames");
  if (reference_frame < 0 || reference_frame >= frames)
    throw InvalidOption("reference_frame", "out of range 0.." + std::to_string(frames - 1));
  SeriesRegistrationResult out;
  out.reference_frame = reference_frame;
  out.transforms.resize(frames);
  out.summaries.resize(frames);
  const ImageF& ref = series.frames[reference_frame];
  RegistrationMasks masks{mask, nullptr};
  int done = 0;
  auto visit = [&](int t, const ControlGridTransform* start) {
    auto sub = [&](double f, std::string_view stage) {
      return !progress || progress((done + f) / std::max(frames - 1, 1), stage);
    };
    RegistrationResult r = registerImages(ref, series.frames[t], options, masks, start, sub);
    out.transforms[t] = std::move(r.transform);
    out.summaries[t] = std::move(r.summary);
    ++done;
  };
  for (int t = reference_frame + 1; t < frames; ++t)
    visit(t, t - 1 == reference_frame ? nullptr : &out.transforms[t - 1]);
  for (int t = reference_frame - 1; t >= 0; --t)
    visit(t, t + 1 == reference_frame ? nullptr : &out.transforms[t + 1]);
  // The reference frame maps to itself: the identity on the grid the others use.
  const ImageGeometry grid = frames > 1 ? out.transforms[reference_frame == 0 ? 1 : 0].grid
                                        : planLevels(ref.geometry, options).back().grid;
  out.transforms[reference_frame] = ControlGridTransform::identity(grid);
  reportProgress(progress, 1.0, "series registration done");
  return out;
}

}  // namespace arteria
