// Linear algebra for the registration's per-iteration system on a box of control nodes
// (docs/registration.md, "Solvers"): the symmetric block operator
//
//     A = D + Σ_c e_c e_cᵀ ⊗ (λ w_c G + ε M)
//
// with D the data term TᵀT (27-node stencil of B×B blocks, B unknowns per node), G the
// regulariser ΔᵀΔ, M the identity (or its Galerkin image on coarse grids) and w_c the
// per-component regulariser weight; and a geometric multigrid V-cycle on the nested
// trilinear control grids, used as the preconditioner of conjugate gradients.
//
// Internal to registration/ (not installed API); it has its own unit tests because the
// V-cycle must be symmetric and must actually reduce the error for PCG to be correct.
#pragma once

#include <Eigen/Dense>
#include <Eigen/SparseCore>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

namespace arteria::registration_detail {

using SparseRowMajor = Eigen::SparseMatrix<double, Eigen::RowMajor>;
// A 1D transfer between nested grids: per node of one grid, (node, weight) of the other.
using Transfer1d = std::vector<std::vector<std::pair<int, double>>>;

// ΔᵀΔ on a box of nodes, Δ = Σ_a weight_a (x[n+a] − 2 x[n] + x[n−a]) in grid units over
// the axes with ≥ 2 nodes, a missing neighbour mirrored (so only constants are in the null
// space). Stencil radius 2.
SparseRowMajor mirroredLaplacianSquared(const std::array<int, 3>& nodes,
                                        const std::array<double, 3>& weight);

// Stencil offsets 0..26 are (dx, dy, dz) ∈ {-1,0,1}³ with o = 9(dz+1) + 3(dy+1) + (dx+1);
// o ≥ 13 (self and the 13 "forward" neighbours, whose linear index is not smaller) are
// stored; a backward block is the transpose of the forward block stored at the neighbour.
inline constexpr int kStoredOffsets = 14;

// std::allocator whose vector::resize leaves new elements uninitialised: the assembly of
// the blocks zeroes them itself, in parallel (registration.cpp).
template <class T>
struct UninitialisedAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = UninitialisedAllocator<U>;
  };
  UninitialisedAllocator() = default;
  template <class U>
  UninitialisedAllocator(const UninitialisedAllocator<U>&) {}
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
using BlockStorage = std::vector<float, UninitialisedAllocator<float>>;

struct NodeOperator {
  std::array<int, 3> nodes{1, 1, 1};
  int unknowns = 4;  // B
  // nodeCount × 14 × B×B, row-major blocks: block (n, o) couples node n's equations to
  // the unknowns of node n + offset(13 + o). Float halves the memory and bandwidth of the
  // largest array (245 MiB at 65³ nodes); its rounding (1e-7) is far below the solver
  // tolerance, and the matrix stays exactly symmetric because each pair is stored once.
  // Every block must itself be symmetric, as the data term's are (each voxel adds
  // w_n w_m a aᵀ to block (n, m)): the products use a block for its transpose.
  BlockStorage blocks;
  // Scalar node matrices, one per distinct component weight: λ w_c G + ε M.
  std::vector<SparseRowMajor> scalar;
  std::array<int, 4> scalar_of_component{0, 0, 0, 0};
  // The same matrices by row kind (compressRows): rows equal to the bit in their column
  // offsets and values — all interior rows of a grid's stencil — are stored once, so the
  // products read a kind index per node instead of ~25 (column, value) pairs (300 of the
  // ~1200 bytes a row product reads at 65³ nodes). Empty where a matrix has too many
  // kinds; then the products read `scalar` (the same values in the same order).
  struct RowKinds {
    std::vector<std::uint32_t> kind;  // per row
    std::vector<int> begin;           // per kind, its first entry; kinds + 1 values
    std::vector<long> offset;         // column − row
    std::vector<double> value;
  };
  std::vector<RowKinds> scalar_rows;

  std::size_t nodeCount() const {
    return static_cast<std::size_t>(nodes[0]) * nodes[1] * nodes[2];
  }
  std::size_t size() const { return nodeCount() * unknowns; }
  // y = A x (parallel over nodes, each row summed in a fixed order).
  void apply(const std::vector<double>& x, std::vector<double>& y) const;
  // (A x) restricted to node n's B equations, into out[0..B).
  void applyRow(std::size_t n, const double* x, double* out) const;
  // Neighbour of n by stencil offset (dx, dy, dz), or -1 outside the box.
  long neighbour(std::size_t n, int dx, int dy, int dz) const;
};

// The multigrid hierarchy for one fine grid. Level 0 is the fine grid; each coarser level
// halves every axis that has at least 3 nodes (coarse node I sits on fine node 2I, so
// n_coarse = n_fine / 2 + 1 and the trilinear grids nest exactly), until the level has at
// most `kCoarsestUnknowns` unknowns, where a dense Cholesky factor solves exactly (or
// until `max_levels`; a last level too large for the dense factor is only smoothed).
class NodeMultigrid {
 public:
  static constexpr int kCoarsestUnknowns = 160;

  // `fine_regulariser` is G on the fine grid (scalar, node stencil radius ≤ 2 per axis),
  // referenced, not copied (it is the largest matrix here: 82 MiB at 65³ nodes), so it must
  // outlive the hierarchy; coarse G and M are Galerkin products Pᵀ G P, Pᵀ M P with the
  // trilinear prolongation P.
  NodeMultigrid(const std::array<int, 3>& fine_nodes, int unknowns,
                const SparseRowMajor& fine_regulariser, int max_levels = 64);

  int levels() const { return static_cast<int>(ops_.size()); }
  const std::array<int, 3>& nodes(int level) const { return ops_[level].nodes; }
  // Fine control spacings per coarse spacing along each axis at `level` (a power of 2).
  const std::array<int, 3>& spacingFactor(int level) const { return factor_[level]; }
  NodeOperator& op(int level) { return ops_[level]; }
  const NodeOperator& op(int level) const { return ops_[level]; }

  // Sets λ w_c G + ε M on every level.
  void setRegularisation(double lambda, double epsilon, const std::array<double, 4>& weight);
  // After the data blocks of every level are filled: inverts the node diagonal blocks
  // (block Jacobi / Gauss-Seidel) and factorises the coarsest level.
  void finalise();

  // z = W-cycle(r) ≈ A⁻¹ r (node_multigrid.cpp says why W): `sweeps` block Gauss-Seidel
  // sweeps (planes in order, rows of a plane in three colours, each row sequential)
  // before and, in the reverse order, after the coarse correction, so the preconditioner
  // is symmetric; deterministic at any thread count.
  void vcycle(const std::vector<double>& r, std::vector<double>& z, int sweeps = 1) const;
  // z = (node diagonal blocks of A)⁻¹ r on the fine level.
  void blockJacobi(const std::vector<double>& r, std::vector<double>& z) const;

 private:
  // `residual`, if given, receives b − A x at the returned x: the callers' next step,
  // formed inside the last sweep plane by plane while that plane's blocks are in cache
  // (the same row products on the same x, so the same bits as a separate product).
  void cycle(int level, const std::vector<double>& b, std::vector<double>& x, int sweeps,
             std::vector<double>* residual = nullptr) const;
  void sweep(int level, const std::vector<double>& b, std::vector<double>& x, bool forward,
             std::vector<double>* residual = nullptr) const;

  std::vector<NodeOperator> ops_;
  std::vector<std::array<int, 3>> factor_;
  const SparseRowMajor* fine_regulariser_ = nullptr;
  std::vector<SparseRowMajor> regulariser_, mass_;  // G (from level 1), M per level
  // Per gap between levels, per axis: the 1D prolongation P_a (fine node → its coarse
  // nodes and weights) and its transpose (coarse node → fine nodes), each list in increasing
  // order; P = P_z ⊗ P_y ⊗ P_x is applied from them, never stored.
  std::vector<std::array<Transfer1d, 3>> prolong_, restrict_;
  std::vector<std::vector<double>> diag_inverse_;   // per level, nodeCount × B×B
  Eigen::LLT<Eigen::MatrixXd> coarsest_;
  bool coarsest_direct_ = false;
  // Per-level work vectors of the cycle, kept between calls: fresh multi-MiB vectors per
  // cycle cost more in page faults than the arithmetic on the coarse levels.
  struct Scratch {
    std::vector<double> residual, coarse_rhs, coarse_x, correction, coarse_residual, coarse_e;
  };
  mutable std::vector<Scratch> scratch_;
};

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

inline double dot(const std::vector<double>& a, const std::vector<double>& b) {
  return deterministicSum(a.size(), [&](std::size_t i) { return a[i] * b[i]; });
}

// Solves A x = b by conjugate gradients from x = 0 until |r| ≤ tol·|b| or `max_iterations`;
// `precondition(r, z)` must be symmetric positive definite. Returns the iterations used.
template <class Preconditioner>
int conjugateGradients(const NodeOperator& a, const std::vector<double>& b,
                       std::vector<double>& x, double relative_tolerance, int max_iterations,
                       Preconditioner&& precondition) {
  const std::size_t n = b.size();
  x.assign(n, 0.0);
  std::vector<double> r = b, z, q, aq;
  precondition(r, z);
  q = z;
  double rz = dot(r, z);
  const double stop = relative_tolerance * std::sqrt(dot(b, b));
  int it = 0;
  while (it < max_iterations && std::sqrt(dot(r, r)) > stop) {
    ++it;
    a.apply(q, aq);
    const double qaq = dot(q, aq);
    if (!(qaq > 0)) break;
    const double alpha = rz / qaq;
    tbb::parallel_for(std::size_t{0}, n, [&](std::size_t i) {
      x[i] += alpha * q[i];
      r[i] -= alpha * aq[i];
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

}  // namespace arteria::registration_detail
