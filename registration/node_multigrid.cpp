#include "registration/node_multigrid.hpp"

#include <Eigen/Cholesky>

#include "core/error.hpp"

namespace arteria::registration_detail {
namespace {

using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;

// out[row·B + c] = Σ_col M(row, col) in[col·B + c], rows in parallel, each in a fixed order.
void applyPerComponent(const SparseRowMajor& m, const std::vector<double>& in,
                       std::vector<double>& out, int b) {
  out.resize(static_cast<std::size_t>(m.rows()) * b);
  tbb::parallel_for(Eigen::Index{0}, m.rows(), [&](Eigen::Index row) {
    double acc[4] = {0, 0, 0, 0};
    for (SparseRowMajor::InnerIterator it(m, row); it; ++it)
      for (int c = 0; c < b; ++c) acc[c] += it.value() * in[it.col() * b + c];
    for (int c = 0; c < b; ++c) out[row * b + c] = acc[c];
  });
}

// 1D trilinear prolongation from n/2 + 1 coarse nodes (coarse I on fine 2I).
std::vector<std::vector<std::pair<int, double>>> prolongation1d(int fine, bool coarsen) {
  std::vector<std::vector<std::pair<int, double>>> p(fine);
  for (int i = 0; i < fine; ++i) {
    if (!coarsen)
      p[i] = {{i, 1.0}};
    else if (i % 2 == 0)
      p[i] = {{i / 2, 1.0}};
    else
      p[i] = {{i / 2, 0.5}, {i / 2 + 1, 0.5}};
  }
  return p;
}

// Largest |offset| along any axis among the couplings of a node matrix on a box.
int stencilRadius(const SparseRowMajor& m, const std::array<int, 3>& nodes) {
  int radius = 0;
  for (Eigen::Index row = 0; row < m.rows(); ++row)
    for (SparseRowMajor::InnerIterator it(m, row); it; ++it) {
      const long a = row, b = it.col();
      const long dx = a % nodes[0] - b % nodes[0];
      const long dy = (a / nodes[0]) % nodes[1] - (b / nodes[0]) % nodes[1];
      const long dz = a / (long(nodes[0]) * nodes[1]) - b / (long(nodes[0]) * nodes[1]);
      radius = std::max<int>(radius, std::max({std::abs(dx), std::abs(dy), std::abs(dz)}));
    }
  return radius;
}

}  // namespace

SparseRowMajor mirroredLaplacianSquared(const std::array<int, 3>& s,
                                        const std::array<double, 3>& weight) {
  const long count = long(s[0]) * s[1] * s[2];
  const long stride[3] = {1, s[0], long(s[0]) * s[1]};
  std::vector<Eigen::Triplet<double>> trip;
  for (long n = 0; n < count; ++n) {
    const int idx[3] = {int(n % s[0]), int((n / s[0]) % s[1]), int(n / stride[2])};
    for (int a = 0; a < 3; ++a) {
      if (s[a] < 2 || weight[a] == 0) continue;
      long lo = idx[a] > 0 ? n - stride[a] : -1, hi = idx[a] < s[a] - 1 ? n + stride[a] : -1;
      if (lo < 0) lo = hi;
      if (hi < 0) hi = lo;
      trip.emplace_back(n, lo, weight[a]);
      trip.emplace_back(n, hi, weight[a]);
      trip.emplace_back(n, n, -2 * weight[a]);
    }
  }
  Eigen::SparseMatrix<double> delta(count, count);
  delta.setFromTriplets(trip.begin(), trip.end());
  return SparseRowMajor(delta.transpose() * delta);
}

long NodeOperator::neighbour(std::size_t n, int dx, int dy, int dz) const {
  const auto& s = nodes;
  const int i = n % s[0], j = (n / s[0]) % s[1], k = n / (std::size_t(s[0]) * s[1]);
  const int ii = i + dx, jj = j + dy, kk = k + dz;
  if (ii < 0 || jj < 0 || kk < 0 || ii >= s[0] || jj >= s[1] || kk >= s[2]) return -1;
  return (static_cast<long>(kk) * s[1] + jj) * s[0] + ii;
}

namespace {

// The row product with the block size fixed at compile time: this loop is most of the
// solver's time, and a constant B lets the compiler unroll and vectorise the blocks; the
// AVX2/FMA clone (chosen at run time where the CPU has it) roughly halves it again.
template <int B>
struct RowKernel {
  [[gnu::target_clones("arch=x86-64-v3", "default")]] static void run(
      const NodeOperator& op, std::size_t n, const double* x, double* out) {
    constexpr int bb = B * B;
    const auto& s = op.nodes;
    const int i = n % s[0], j = (n / s[0]) % s[1], k = n / (std::size_t(s[0]) * s[1]);
    const long sy = s[0], sz = long(s[0]) * s[1];
    const float* blocks = op.blocks.data();
    double acc[B] = {};
    const int z0 = k > 0 ? -1 : 0, z1 = k + 1 < s[2] ? 1 : 0;
    const int y0 = j > 0 ? -1 : 0, y1 = j + 1 < s[1] ? 1 : 0;
    const int x0 = i > 0 ? -1 : 0, x1 = i + 1 < s[0] ? 1 : 0;
    for (int dz = z0; dz <= z1; ++dz)
      for (int dy = y0; dy <= y1; ++dy)
        for (int dx = x0; dx <= x1; ++dx) {
          const int o = 9 * (dz + 1) + 3 * (dy + 1) + (dx + 1);
          const std::size_t m = n + dz * sz + dy * sy + dx;
          const double* xm = x + m * B;
          // Blocks are symmetric (see NodeOperator::blocks), so the backward block — the
          // transpose of the neighbour's forward one — is that block itself, and both
          // read it along contiguous rows.
          const float* blk = blocks + (o >= 13 ? n * kStoredOffsets + (o - 13)
                                               : m * kStoredOffsets + (13 - o)) * bb;
          for (int c = 0; c < B; ++c)
            for (int r = 0; r < B; ++r) acc[r] += blk[c * B + r] * xm[c];
        }
    if (op.scalar.size() == 1) {
      const SparseRowMajor& m = op.scalar[0];
      const double* value = m.valuePtr();
      const int* col = m.innerIndexPtr();
      for (int e = m.outerIndexPtr()[n]; e < m.outerIndexPtr()[n + 1]; ++e) {
        const double* xm = x + std::size_t(col[e]) * B;
        for (int c = 0; c < B; ++c) acc[c] += value[e] * xm[c];
      }
    } else {
      for (int c = 0; c < B; ++c)
        for (SparseRowMajor::InnerIterator it(op.scalar[op.scalar_of_component[c]], n); it; ++it)
          acc[c] += it.value() * x[it.col() * B + c];
    }
    for (int c = 0; c < B; ++c) out[c] = acc[c];
  }
};

}  // namespace

void NodeOperator::applyRow(std::size_t n, const double* x, double* out) const {
  switch (unknowns) {
    case 1: return RowKernel<1>::run(*this, n, x, out);
    case 2: return RowKernel<2>::run(*this, n, x, out);
    case 3: return RowKernel<3>::run(*this, n, x, out);
    case 4: return RowKernel<4>::run(*this, n, x, out);
    default: throw Error("registration: unsupported number of unknowns per node");
  }
}

void NodeOperator::apply(const std::vector<double>& x, std::vector<double>& y) const {
  y.resize(size());
  tbb::parallel_for(std::size_t{0}, nodeCount(),
                    [&](std::size_t n) { applyRow(n, x.data(), &y[n * unknowns]); });
}

NodeMultigrid::NodeMultigrid(const std::array<int, 3>& fine_nodes, int unknowns,
                             const SparseRowMajor& fine_regulariser, int max_levels) {
  NodeOperator fine;
  fine.nodes = fine_nodes;
  fine.unknowns = unknowns;
  ops_.push_back(fine);
  factor_.push_back({1, 1, 1});
  fine_regulariser_ = &fine_regulariser;
  regulariser_.emplace_back();  // level 0 is *fine_regulariser_, not copied
  SparseRowMajor identity(fine.nodeCount(), fine.nodeCount());
  identity.setIdentity();
  mass_.push_back(identity);
  while (ops_.back().size() > static_cast<std::size_t>(kCoarsestUnknowns) &&
         levels() < max_levels) {
    const auto nf = ops_.back().nodes;
    std::array<int, 3> nc = nf, f = factor_.back();
    bool coarsen[3] = {false, false, false};
    for (int a = 0; a < 3; ++a)
      if (nf[a] >= 3) {
        coarsen[a] = true;
        nc[a] = nf[a] / 2 + 1;
        f[a] *= 2;
      }
    if (!coarsen[0] && !coarsen[1] && !coarsen[2]) break;
    const auto px = prolongation1d(nf[0], coarsen[0]), py = prolongation1d(nf[1], coarsen[1]),
               pz = prolongation1d(nf[2], coarsen[2]);
    std::vector<Eigen::Triplet<double>> trip;
    for (int k = 0; k < nf[2]; ++k)
      for (int j = 0; j < nf[1]; ++j)
        for (int i = 0; i < nf[0]; ++i) {
          const long row = (long(k) * nf[1] + j) * nf[0] + i;
          for (auto [K, wz] : pz[k])
            for (auto [J, wy] : py[j])
              for (auto [I, wx] : px[i])
                trip.emplace_back(row, (long(K) * nc[1] + J) * nc[0] + I, wx * wy * wz);
        }
    NodeOperator coarse;
    coarse.nodes = nc;
    coarse.unknowns = unknowns;
    SparseRowMajor p(ops_.back().nodeCount(), coarse.nodeCount());
    p.setFromTriplets(trip.begin(), trip.end());
    SparseRowMajor r = p.transpose();
    // (Pᵀ G) P rather than Pᵀ (G P): the intermediate then has coarse rows, 1/8 of them.
    const SparseRowMajor& g_fine = ops_.size() == 1 ? fine_regulariser : regulariser_.back();
    SparseRowMajor g = SparseRowMajor(r * g_fine) * p;
    SparseRowMajor m = SparseRowMajor(r * mass_.back()) * p;
    // Nodes of one Gauss-Seidel colour (period 3 per axis) must not couple.
    if (stencilRadius(g, nc) > 2 || stencilRadius(m, nc) > 2)
      throw Error("registration: coarse regulariser wider than the colouring allows");
    prolong_.push_back(std::move(p));
    restrict_.push_back(std::move(r));
    regulariser_.push_back(std::move(g));
    mass_.push_back(std::move(m));
    ops_.push_back(coarse);
    factor_.push_back(f);
  }
  diag_inverse_.resize(ops_.size());
  scratch_.resize(ops_.size());
}

void NodeMultigrid::setRegularisation(double lambda, double epsilon,
                                      const std::array<double, 4>& weight) {
  for (std::size_t l = 0; l < ops_.size(); ++l) {
    NodeOperator& op = ops_[l];
    op.scalar.clear();
    std::vector<double> distinct;
    for (int c = 0; c < op.unknowns; ++c) {
      auto it = std::find(distinct.begin(), distinct.end(), weight[c]);
      if (it == distinct.end()) {
        distinct.push_back(weight[c]);
        const SparseRowMajor& g = l == 0 ? *fine_regulariser_ : regulariser_[l];
        op.scalar.push_back(SparseRowMajor(lambda * weight[c] * g + epsilon * mass_[l]));
        it = distinct.end() - 1;
      }
      op.scalar_of_component[c] = static_cast<int>(it - distinct.begin());
    }
  }
}

void NodeMultigrid::finalise() {
  for (std::size_t l = 0; l < ops_.size(); ++l) {
    const NodeOperator& op = ops_[l];
    const int b = op.unknowns, bb = b * b;
    diag_inverse_[l].resize(op.nodeCount() * bb);
    tbb::parallel_for(std::size_t{0}, op.nodeCount(), [&](std::size_t n) {
      SmallMatrix d(b, b);
      const float* blk = &op.blocks[n * kStoredOffsets * bb];
      for (int r = 0; r < b; ++r)
        for (int c = 0; c < b; ++c) d(r, c) = blk[r * b + c];
      for (int c = 0; c < b; ++c) d(c, c) += op.scalar[op.scalar_of_component[c]].coeff(n, n);
      const SmallMatrix inv = d.llt().solve(SmallMatrix::Identity(b, b));
      for (int r = 0; r < b; ++r)
        for (int c = 0; c < b; ++c) diag_inverse_[l][n * bb + r * b + c] = inv(r, c);
    });
  }
  const NodeOperator& op = ops_.back();
  const std::size_t size = op.size();
  coarsest_direct_ = size <= static_cast<std::size_t>(kCoarsestUnknowns);
  if (!coarsest_direct_) return;
  const int b = op.unknowns;
  Eigen::MatrixXd dense(size, size);
  std::vector<double> unit(size, 0.0), column(size);
  for (std::size_t c = 0; c < size; ++c) {  // small: at most kCoarsestUnknowns columns
    unit[c] = 1.0;
    for (std::size_t n = 0; n < op.nodeCount(); ++n) op.applyRow(n, unit.data(), &column[n * b]);
    unit[c] = 0.0;
    dense.col(c) = Eigen::Map<const Eigen::VectorXd>(column.data(), size);
  }
  coarsest_.compute(dense);
  if (coarsest_.info() != Eigen::Success)
    throw Error("registration: coarsest multigrid level is not positive definite");
}

void NodeMultigrid::sweep(int level, const std::vector<double>& b, std::vector<double>& x,
                          bool forward) const {
  const NodeOperator& op = ops_[level];
  const int nb = op.unknowns, bb = nb * nb;
  const auto& s = op.nodes;
  // Planes (z) one after another; within a plane, rows (y) in three colours: rows of one
  // colour are 3 apart, beyond the stencil radius (2), so they update in parallel, each
  // row in memory order. The backward sweep reverses every order, which makes it the
  // adjoint of the forward one. Plane by plane keeps the previous plane's blocks (which
  // hold this plane's backward couplings) in cache.
  const std::size_t row = s[0], plane = std::size_t(s[0]) * s[1];
  const int period = s[1] > 1 ? 3 : 1;
  const double* inv = diag_inverse_[level].data();
  auto update = [&](std::size_t n) {
    double ax[4], res[4];
    op.applyRow(n, x.data(), ax);
    for (int c = 0; c < nb; ++c) res[c] = b[n * nb + c] - ax[c];
    for (int r = 0; r < nb; ++r) {
      double d = 0;
      for (int c = 0; c < nb; ++c) d += inv[n * bb + r * nb + c] * res[c];
      x[n * nb + r] += d;
    }
  };
  for (int step_k = 0; step_k < s[2]; ++step_k) {
    const int k = forward ? step_k : s[2] - 1 - step_k;
    for (int step = 0; step < period; ++step) {
      const int colour = forward ? step : period - 1 - step;
      const int rows = (s[1] - colour + period - 1) / period;
      tbb::parallel_for(0, rows, [&](int r) {
        const std::size_t first = k * plane + (colour + std::size_t(r) * period) * row;
        if (forward)
          for (std::size_t n = first; n < first + row; ++n) update(n);
        else
          for (std::size_t n = first + row; n-- > first;) update(n);
      });
    }
  }
}

void NodeMultigrid::cycle(int level, const std::vector<double>& b, std::vector<double>& x,
                          int sweeps) const {
  const NodeOperator& op = ops_[level];
  if (level + 1 == levels() && coarsest_direct_) {
    const Eigen::VectorXd sol = coarsest_.solve(Eigen::Map<const Eigen::VectorXd>(b.data(), b.size()));
    x.assign(sol.data(), sol.data() + sol.size());
    return;
  }
  x.assign(op.size(), 0.0);
  for (int s = 0; s < sweeps; ++s) sweep(level, b, x, true);
  if (level + 1 == levels()) {  // no coarser grid: smoothing only, still symmetric
    for (int s = 0; s < sweeps; ++s) sweep(level, b, x, false);
    return;
  }
  auto& [ax, bc, xc, correction, rc, ec] = scratch_[level];
  op.apply(x, ax);
  tbb::parallel_for(std::size_t{0}, ax.size(), [&](std::size_t i) { ax[i] = b[i] - ax[i]; });
  applyPerComponent(restrict_[level], ax, bc, op.unknowns);
  cycle(level + 1, bc, xc, sweeps);
  // W-cycle: a second coarse cycle on the coarse residual. Trilinear transfer is too
  // low-order for the biharmonic regulariser (orders 2 + 2 ≯ 4), so one coarse visit per
  // level lets the convergence degrade with the grid size; coarse levels have 1/8 of the
  // nodes, so the second visit costs little.
  if (level + 2 < levels()) {
    ops_[level + 1].apply(xc, rc);
    for (std::size_t i = 0; i < rc.size(); ++i) rc[i] = bc[i] - rc[i];
    cycle(level + 1, rc, ec, sweeps);
    for (std::size_t i = 0; i < xc.size(); ++i) xc[i] += ec[i];
  }
  applyPerComponent(prolong_[level], xc, correction, op.unknowns);
  tbb::parallel_for(std::size_t{0}, x.size(), [&](std::size_t i) { x[i] += correction[i]; });
  for (int s = 0; s < sweeps; ++s) sweep(level, b, x, false);
}

void NodeMultigrid::vcycle(const std::vector<double>& r, std::vector<double>& z, int sweeps) const {
  cycle(0, r, z, sweeps);
}

void NodeMultigrid::blockJacobi(const std::vector<double>& r, std::vector<double>& z) const {
  const NodeOperator& op = ops_[0];
  const int nb = op.unknowns, bb = nb * nb;
  z.resize(op.size());
  const double* inv = diag_inverse_[0].data();
  tbb::parallel_for(std::size_t{0}, op.nodeCount(), [&](std::size_t n) {
    for (int p = 0; p < nb; ++p) {
      double s = 0;
      for (int q = 0; q < nb; ++q) s += inv[n * bb + p * nb + q] * r[n * nb + q];
      z[n * nb + p] = s;
    }
  });
}

}  // namespace arteria::registration_detail
