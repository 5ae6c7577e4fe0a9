#include "registration/registration.hpp"

#include <Eigen/CholmodSupport>
#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include "core/error.hpp"

namespace arteria {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Sum of f(i) for i in [0, n) in fixed chunks summed in a fixed order: the same bits at any
// thread count.
template <class F>
double deterministicSum(std::size_t n, F&& f) {
  constexpr std::size_t chunk = 4096;
  const std::size_t chunks = (n + chunk - 1) / chunk;
  std::vector<double> partial(chunks, 0.0);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    double s = 0;
    const std::size_t end = std::min(n, (c + 1) * chunk);
    for (std::size_t i = c * chunk; i < end; ++i) s += f(i);
    partial[c] = s;
  });
  double total = 0;
  for (double p : partial) total += p;
  return total;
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
      // Grid g times coarser than the final one; images sampled every g/2 voxels, so a
      // coarse cell still sees at least 4 samples per axis.
      const int g = 1 << std::min(halvings[a], max_halvings - l);
      const int h = g * final_vox[a];
      L.factor[a] = std::max(1, g / 2);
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
  // residual over the overlap. `x` holds node values in solver units.
  double linearise(const std::vector<double>& x) {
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
            row[a] = static_cast<float>(0.5 * (ref_grad_[v * dims_ + a] + gf));
          }
          if (options_.intensity) row[dims_] = static_cast<float>(-sigma_);
          residual_[v] = static_cast<float>(reference_[v] - warped_[v] + offset_[v]);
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
    sigma_ = valid_count_ && g2 > 0 ? std::sqrt(g2 / (dims_ * double(valid_count_))) : 1.0;
    return sigma_;
  }
  double intensityScale() const { return sigma_; }

  // Tᵀr and the node-block diagonal of TᵀT.
  void assembleGradient(std::vector<double>& b, std::vector<double>& diag_blocks) const {
    const int B = unknowns_;
    b.assign(size(), 0.0);
    diag_blocks.assign(node_count_ * B * B, 0.0);
    forVoxelsBySlab([&](std::size_t v, const std::size_t* nodes, const double* w, int corners) {
      const float* a = &rows_[v * B];
      const double r = residual_[v];
      for (int c = 0; c < corners; ++c) {
        double* bn = &b[nodes[c] * B];
        double* dn = &diag_blocks[nodes[c] * B * B];
        const double w2 = w[c] * w[c];
        for (int p = 0; p < B; ++p) {
          bn[p] += w[c] * a[p] * r;
          for (int q = 0; q < B; ++q) dn[p * B + q] += w2 * a[p] * a[q];
        }
      }
    });
  }

  // y = TᵀT x (matrix-free).
  void applyData(const std::vector<double>& x, std::vector<double>& y) const {
    const int B = unknowns_;
    y.assign(size(), 0.0);
    forVoxelsBySlab([&](std::size_t v, const std::size_t* nodes, const double* w, int corners) {
      const float* a = &rows_[v * B];
      double t = 0;
      for (int c = 0; c < corners; ++c) {
        const double* xn = &x[nodes[c] * B];
        double s = 0;
        for (int p = 0; p < B; ++p) s += a[p] * xn[p];
        t += w[c] * s;
      }
      for (int c = 0; c < corners; ++c) {
        double* yn = &y[nodes[c] * B];
        const double wt = w[c] * t;
        for (int p = 0; p < B; ++p) yn[p] += wt * a[p];
      }
    });
  }

  // TᵀT in node blocks: for node n and stencil offset o (27), a B×B block.
  std::vector<double> assembleBlocks() const {
    const int B = unknowns_;
    std::vector<double> blocks(node_count_ * 27 * B * B, 0.0);
    forVoxelsBySlab([&](std::size_t v, const std::size_t* nodes, const double* w, int corners,
                        const int* bits) {
      const float* a = &rows_[v * B];
      for (int c1 = 0; c1 < corners; ++c1)
        for (int c2 = 0; c2 < corners; ++c2) {
          const int dx = (bits[c2] & 1) - (bits[c1] & 1);
          const int dy = ((bits[c2] >> 1) & 1) - ((bits[c1] >> 1) & 1);
          const int dz = ((bits[c2] >> 2) & 1) - ((bits[c1] >> 2) & 1);
          const int o = (dz + 1) * 9 + (dy + 1) * 3 + (dx + 1);
          double* blk = &blocks[(nodes[c1] * 27 + o) * B * B];
          const double ww = w[c1] * w[c2];
          for (int p = 0; p < B; ++p)
            for (int q = 0; q < B; ++q) blk[p * B + q] += ww * a[p] * a[q];
        }
    });
    return blocks;
  }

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

  // Visits every valid voxel with its corner nodes and weights. Slabs of control cells
  // along the outermost axis run in two colours (even, then odd): slabs of one colour
  // share no node, so they scatter without locks, and each node's sums happen in the same
  // order at any thread count.
  template <class F>
  void forVoxelsBySlab(F&& f) const {
    const auto& g = level_.working;
    const AxisTable& sa = axis_[slab_axis_];
    const int slabs = std::max(sa.nodes - 1, 1);
    for (int colour = 0; colour < 2; ++colour) {
      const int count = (slabs - colour + 1) / 2;
      tbb::parallel_for(0, count, [&](int s_idx) {
        const int slab = 2 * s_idx + colour;
        std::size_t nodes[8];
        double w[8];
        int bits[8];
        for (int z = 0; z < sa.voxels; ++z) {
          if (sa.cell[z] != slab) continue;
          const int kmin = slab_axis_ == 2 ? z : 0, kmax = slab_axis_ == 2 ? z + 1 : g.size[2];
          const int jmin = slab_axis_ == 1 ? z : 0, jmax = slab_axis_ == 1 ? z + 1 : g.size[1];
          for (int k = kmin; k < kmax; ++k)
            for (int j = jmin; j < jmax; ++j)
              for (int i = 0; i < g.size[0]; ++i) {
                const std::size_t v = g.linearIndex(i, j, k);
                if (!valid_[v]) continue;
                int corners = 0;
                forCorners(i, j, k, [&](std::size_t n, double wt, int b) {
                  nodes[corners] = n;
                  w[corners] = wt;
                  bits[corners++] = b;
                });
                if constexpr (std::is_invocable_v<F, std::size_t, const std::size_t*,
                                                  const double*, int, const int*>)
                  f(v, nodes, w, corners, bits);
                else
                  f(v, nodes, w, corners);
              }
        }
      });
    }
  }

  void buildWorkingImages(const ImageF& reference, const ImageF& floating,
                          const RegistrationMasks& masks, const ControlGridTransform* initial) {
    const auto& w = level_.working;
    const double sigma = level_.smoothing_mm;
    const ImageF ref_s = sigma > 0 ? gaussianSmooth(reference, sigma) : ImageF{};
    const ImageF& r = sigma > 0 ? ref_s : reference;
    if (sigma > 0) {
      floating_smoothed_ = gaussianSmooth(floating, sigma);
      floating_ = &floating_smoothed_;
    } else {
      floating_ = &floating;
    }
    flo_mask_ = masks.floating;
    reference_.resize(voxel_count_);
    ref_mask_.resize(voxel_count_);
    const auto& f = level_.factor;
    for (int k = 0; k < w.size[2]; ++k)
      for (int j = 0; j < w.size[1]; ++j)
        for (int i = 0; i < w.size[0]; ++i) {
          const std::size_t v = w.linearIndex(i, j, k);
          reference_[v] = r.at(i * f[0], j * f[1], k * f[2]);
          ref_mask_[v] = !masks.reference || masks.reference->at(i * f[0], j * f[1], k * f[2]);
        }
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
    std::vector<Eigen::Triplet<double>> trip;
    for (std::size_t n = 0; n < node_count_; ++n) {
      for (int a = 0; a < dims_; ++a) {
        if (s[a] < 2) continue;
        const double wa = std::pow(hmin / level_.grid.spacing[a], 2);
        const int d[3] = {a == 0, a == 1, a == 2};
        long lo = neighbour(n, -d[0], -d[1], -d[2]);
        long hi = neighbour(n, d[0], d[1], d[2]);
        if (lo < 0) lo = hi;
        if (hi < 0) hi = lo;
        trip.emplace_back(n, lo, wa);
        trip.emplace_back(n, hi, wa);
        trip.emplace_back(n, n, -2 * wa);
      }
    }
    Eigen::SparseMatrix<double> delta(node_count_, node_count_);
    delta.setFromTriplets(trip.begin(), trip.end());
    lap2_ = Eigen::SparseMatrix<double, Eigen::RowMajor>(delta.transpose() * delta);
    double sum = 0;
    for (std::size_t n = 0; n < node_count_; ++n) sum += lap2_.coeff(n, n);
    lap2_diag_mean_ = sum / node_count_;
  }

  const Level& level_;
  const RegistrationOptions& options_;
  int dims_ = 3, unknowns_ = 4, slab_axis_ = 2;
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

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  return deterministicSum(a.size(), [&](std::size_t i) { return a[i] * b[i]; });
}

// Solves (TᵀT + λ ΔᵀΔ⊗W + εI) δ = rhs for one level's iterations.
class LevelSolver {
 public:
  LevelSolver(const LevelProblem& problem, const RegistrationOptions& options)
      : p_(problem), options_(options) {
    const bool small = static_cast<long>(problem.size()) <= options.direct_max_unknowns;
    direct_ = options.solver == LinearSolver::Cholmod ||
              (options.solver == LinearSolver::Auto && small);
  }
  const char* name() const { return direct_ ? "cholmod" : "pcg"; }

  // Returns PCG iterations used (0 for CHOLMOD).
  int solve(double lambda, double epsilon, const std::vector<double>& diag_blocks,
            const std::vector<double>& rhs, std::vector<double>& delta) {
    return direct_ ? solveDirect(lambda, epsilon, rhs, delta)
                   : solvePcg(lambda, epsilon, diag_blocks, rhs, delta);
  }

 private:
  int solveDirect(double lambda, double epsilon, const std::vector<double>& rhs,
                  std::vector<double>& delta) {
    const int B = p_.unknowns();
    const std::size_t nn = p_.nodeCount();
    const std::vector<double> blocks = p_.assembleBlocks();
    std::vector<Eigen::Triplet<double>> trip;
    trip.reserve(nn * 14 * B * B);
    for (std::size_t n = 0; n < nn; ++n)
      for (int o = 0; o < 27; ++o) {
        const long m = p_.neighbour(n, o % 3 - 1, (o / 3) % 3 - 1, o / 9 - 1);
        if (m < 0 || static_cast<std::size_t>(m) < n) continue;
        const double* blk = &blocks[(n * 27 + o) * B * B];
        for (int r = 0; r < B; ++r)
          for (int c = 0; c < B; ++c)
            if (static_cast<std::size_t>(m) > n || r >= c)
              trip.emplace_back(m * B + r, n * B + c, blk[c * B + r]);
      }
    const auto& lap2 = p_.laplacianSquared();
    for (std::size_t n = 0; n < nn; ++n)
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(lap2, n); it; ++it) {
        if (static_cast<std::size_t>(it.col()) > n) continue;  // lower: row n >= col
        for (int c = 0; c < B; ++c)
          trip.emplace_back(n * B + c, it.col() * B + c,
                            lambda * p_.componentWeight(c) * it.value() +
                                (static_cast<std::size_t>(it.col()) == n ? epsilon : 0.0));
      }
    Eigen::SparseMatrix<double> a(p_.size(), p_.size());
    a.setFromTriplets(trip.begin(), trip.end());
    if (!analysed_) {
      cholmod_.analyzePattern(a);
      analysed_ = true;
    }
    cholmod_.factorize(a);
    if (cholmod_.info() != Eigen::Success) throw Error("registration: CHOLMOD factorisation failed");
    const Eigen::Map<const Eigen::VectorXd> b(rhs.data(), rhs.size());
    const Eigen::VectorXd x = cholmod_.solve(b);
    delta.assign(x.data(), x.data() + x.size());
    return 0;
  }

  int solvePcg(double lambda, double epsilon, const std::vector<double>& diag_blocks,
               const std::vector<double>& rhs, std::vector<double>& x) {
    const int B = p_.unknowns();
    const std::size_t nn = p_.nodeCount(), n = p_.size();
    const auto& lap2 = p_.laplacianSquared();
    // Node-block Jacobi preconditioner: inverse of each node's B×B diagonal block.
    std::vector<double> inv(nn * B * B);
    tbb::parallel_for(std::size_t{0}, nn, [&](std::size_t node) {
      Eigen::MatrixXd blk = Eigen::Map<const Eigen::MatrixXd>(&diag_blocks[node * B * B], B, B);
      const double l = lap2.coeff(node, node);
      for (int c = 0; c < B; ++c) blk(c, c) += lambda * p_.componentWeight(c) * l + epsilon;
      Eigen::Map<Eigen::MatrixXd>(&inv[node * B * B], B, B) = blk.llt().solve(Eigen::MatrixXd::Identity(B, B));
    });
    auto precondition = [&](const std::vector<double>& r, std::vector<double>& z) {
      z.resize(n);
      tbb::parallel_for(std::size_t{0}, nn, [&](std::size_t node) {
        const double* m = &inv[node * B * B];
        for (int p = 0; p < B; ++p) {
          double s = 0;
          for (int q = 0; q < B; ++q) s += m[q * B + p] * r[node * B + q];
          z[node * B + p] = s;
        }
      });
    };
    // Where a node's cells hold many voxels (coarser grids at full resolution), the
    // explicit 27-block rows are far cheaper to apply than the voxel loop.
    const bool explicit_blocks = p_.voxelCount() > 16 * nn;
    std::vector<double> blocks;
    if (explicit_blocks) blocks = p_.assembleBlocks();
    auto applyBlocks = [&](const std::vector<double>& v, std::vector<double>& y) {
      y.assign(n, 0.0);
      tbb::parallel_for(std::size_t{0}, nn, [&](std::size_t node) {
        double* yn = &y[node * B];
        for (int o = 0; o < 27; ++o) {
          const long m = p_.neighbour(node, o % 3 - 1, (o / 3) % 3 - 1, o / 9 - 1);
          if (m < 0) continue;
          const double* blk = &blocks[(node * 27 + o) * B * B];
          const double* vm = &v[m * B];
          for (int r = 0; r < B; ++r)
            for (int c = 0; c < B; ++c) yn[r] += blk[r * B + c] * vm[c];
        }
      });
    };
    auto apply = [&](const std::vector<double>& v, std::vector<double>& y) {
      if (explicit_blocks)
        applyBlocks(v, y);
      else
        p_.applyData(v, y);
      p_.addRegulariser(lambda, v, y);
      tbb::parallel_for(std::size_t{0}, n, [&](std::size_t i) { y[i] += epsilon * v[i]; });
    };
    x.assign(n, 0.0);
    std::vector<double> r = rhs, z, q, ap;
    precondition(r, z);
    q = z;
    double rz = dot(r, z);
    const double stop = options_.pcg_relative_tolerance * std::sqrt(dot(rhs, rhs));
    int it = 0;
    while (it < options_.pcg_max_iterations) {
      ++it;
      apply(q, ap);
      const double qap = dot(q, ap);
      if (!(qap > 0)) break;
      const double alpha = rz / qap;
      tbb::parallel_for(std::size_t{0}, n, [&](std::size_t i) {
        x[i] += alpha * q[i];
        r[i] -= alpha * ap[i];
      });
      if (std::sqrt(dot(r, r)) <= stop) break;
      precondition(r, z);
      const double rz_new = dot(r, z);
      const double beta = rz_new / rz;
      rz = rz_new;
      tbb::parallel_for(std::size_t{0}, n, [&](std::size_t i) { q[i] = z[i] + beta * q[i]; });
    }
    return it;
  }

  const LevelProblem& p_;
  const RegistrationOptions& options_;
  bool direct_ = false;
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
  if (!std::isfinite(grid_start) || grid_start == 0) return "grid_start must be non-zero (mm, or negative voxels)";
  if (!std::isfinite(grid_final) || grid_final == 0) return "grid_final must be non-zero (mm, or negative voxels)";
  if (!(intensity_smoothness > 0)) return "intensity_smoothness must be positive";
  if (!(tolerance_mm > 0)) return "tolerance_mm must be positive";
  if (max_iterations < 1) return "max_iterations must be at least 1";
  if (!(pyramid_smoothing >= 0) || !(final_smoothing_mm >= 0)) return "smoothing must be >= 0";
  if (pcg_max_iterations < 1 || !(pcg_relative_tolerance > 0)) return "PCG limits must be positive";
  return {};
}

std::string RegistrationSummary::briefReport() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(3);
  for (std::size_t l = 0; l < levels.size(); ++l) {
    const auto& L = levels[l];
    s << "level " << l << ": grid " << L.grid_spacing_mm.transpose() << " mm, " << L.nodes[0]
      << "x" << L.nodes[1] << "x" << L.nodes[2] << " nodes, " << L.iterations << " iterations ("
      << (L.converged ? "converged" : "not converged") << "), " << L.solver;
    if (L.solver_iterations) s << " " << L.solver_iterations << " its";
    s << ", rms " << (L.rms_residual.empty() ? 0.0 : L.rms_residual.front()) << " -> "
      << (L.rms_residual.empty() ? 0.0 : L.rms_residual.back()) << ", " << L.time_s << " s\n";
  }
  s << "rms residual " << initial_rms_residual << " -> " << final_rms_residual << ", overlap "
    << overlap_fraction << ", " << (converged ? "converged" : "not converged") << ", " << time_s
    << " s";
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

    // Solver units: the intensity unknown is s/σ.
    std::vector<double> x = values;
    double rms = problem.linearise(x);
    if (l == 0) {
      summary.initial_rms_residual = rms;
      if (problem.validCount() == 0)
        throw InvalidInput("floating image", "does not overlap the reference (or its mask)");
    }
    const double sigma = options.intensity ? problem.chooseIntensityScale() : 1.0;
    if (options.intensity) {
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) x[n * B + dims] /= sigma;
      rms = problem.linearise(x);
    }
    ls.intensity_scale = options.intensity ? sigma : 0.0;
    std::vector<double> rhs, diag, delta, reg;
    double lambda = 0, epsilon = 0;
    auto objective = [&](double r, const std::vector<double>& v) {
      reg.assign(v.size(), 0.0);
      problem.addRegulariser(lambda, v, reg);
      return 0.5 * r * r * problem.validCount() + 0.5 * dot(v, reg);
    };
    for (int it = 0; it < options.max_iterations; ++it) {
      reportProgress(progress, (l + double(it) / options.max_iterations) / levels.size(),
                     "registration level " + std::to_string(l + 1) + "/" +
                         std::to_string(levels.size()));
      ls.rms_residual.push_back(rms);
      problem.assembleGradient(rhs, diag);
      if (it == 0) {
        double dsum = deterministicSum(problem.nodeCount(), [&](std::size_t n) {
          double s = 0;
          for (int c = 0; c < dims; ++c) s += diag[n * B * B + c * B + c];
          return s;
        });
        const double d = dsum / (problem.nodeCount() * dims);
        const double dref = d > 0 ? d : 1.0;
        lambda = options.lambda * dref / problem.laplacianDiagonalMean();
        epsilon = 1e-6 * dref;
        ls.lambda_effective = lambda;
      }
      reg.assign(x.size(), 0.0);
      problem.addRegulariser(lambda, x, reg);
      for (std::size_t i = 0; i < rhs.size(); ++i) rhs[i] -= reg[i];
      ls.solver_iterations += solver.solve(lambda, epsilon, diag, rhs, delta);
      double max_update = 0;
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) {
        double u2 = 0;
        for (int c = 0; c < dims; ++c) u2 += delta[n * B + c] * delta[n * B + c];
        max_update = std::max(max_update, std::sqrt(u2));
      }
      // Gauss-Newton step with backtracking on the objective ½|r|² + ½λ xᵀ(ΔᵀΔ⊗W)x.
      const double before = objective(rms, x);
      double step = 1.0;
      for (std::size_t i = 0; i < x.size(); ++i) x[i] += delta[i];
      rms = problem.linearise(x);
      while (objective(rms, x) > before && step > 0.1) {
        step *= 0.5;
        for (std::size_t i = 0; i < x.size(); ++i) x[i] -= step * delta[i];
        rms = problem.linearise(x);
      }
      ls.max_update_mm.push_back(step * max_update);
      ++ls.iterations;
      if (objective(rms, x) > before) {  // no descent along this step: at the minimum
        for (std::size_t i = 0; i < x.size(); ++i) x[i] -= step * delta[i];
        rms = problem.linearise(x);
        ls.converged = true;
        break;
      }
      if (step * max_update < options.tolerance_mm) {
        ls.converged = true;
        break;
      }
    }
    ls.rms_residual.push_back(rms);
    values = x;
    if (options.intensity)
      for (std::size_t n = 0; n < problem.nodeCount(); ++n) values[n * B + dims] *= sigma;
    if (l + 1 == levels.size()) {
      summary.final_rms_residual = rms;
      summary.overlap_fraction = double(problem.validCount()) / problem.voxelCount();
    }
    ls.time_s = secondsSince(level_start);
    summary.levels.push_back(ls);
  }
  summary.converged = std::all_of(summary.levels.begin(), summary.levels.end(),
                                  [](const LevelSummary& s) { return s.converged; });

  const Level& last = levels.back();
  auto& t = result.transform;
  t = ControlGridTransform::identity(last.grid);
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
