#include "registration/node_multigrid.hpp"

#include <Eigen/Cholesky>

#include <cstdint>
#include <cstring>
#include <unordered_map>

#include "core/error.hpp"

namespace arteria::registration_detail {
namespace {

using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;

// One row being formed by fromRows: entries in increasing column order, at most
// `capacity` of them.
struct RowOut {
  int* col;
  double* value;
  int capacity, count = 0;
  void add(int c, double v) {
    if (count == capacity) throw Error("registration: node matrix row longer than its bound");
    col[count] = c;
    value[count++] = v;
  }
};

// A row-major matrix from its rows: row(n, out) adds row n's entries (at most `max_row`).
// Why not triplets or sparse-matrix products: the operators here have up to 7 M entries
// (ΔᵀΔ at 65³ nodes) and Eigen forms them sequentially through sorted intermediates; here
// rows are formed independently, in parallel, once each. Each row is written into its own
// slot of max_row entries of the matrix's storage, then the slots are closed up in order
// (a row never moves past its own slot, so nothing unread is overwritten). Why not a
// buffer beside the result: touching fresh memory costs more than forming the rows here
// (page faults), and the slots are all but full (the bound is the interior row's length).
template <class Row>
SparseRowMajor fromRows(long rows, long cols, int max_row, Row&& row) {
  SparseRowMajor m(rows, cols);
  m.resizeNonZeros(rows * max_row);
  int* outer = m.outerIndexPtr();
  int* inner = m.innerIndexPtr();
  double* value = m.valuePtr();
  tbb::parallel_for(long{0}, rows, [&](long n) {
    RowOut out{inner + n * max_row, value + n * max_row, max_row};
    row(n, out);
    outer[n + 1] = out.count;
  });
  for (long n = 0; n < rows; ++n) {
    const int count = outer[n + 1];
    outer[n + 1] = outer[n] + count;
    std::copy(inner + n * max_row, inner + n * max_row + count, inner + outer[n]);
    std::copy(value + n * max_row, value + n * max_row + count, value + outer[n]);
  }
  m.resizeNonZeros(outer[rows]);  // shrinks the size only, no reallocation
  return m;
}

// Calls f(dx, dy, dz, value) for the stored entries of row n (at node (i, j, k)) of a node
// matrix on a box of `s` nodes, in storage order; the couplings must reach at most 2 nodes
// along each axis (else throws). Walking the 5³ box in (dz, dy, dx) order visits the
// in-box neighbours in increasing linear index, i.e. in storage order, so the offsets are
// found without dividing column indices.
template <class F>
void forStencilRow(const SparseRowMajor& m, const std::array<int, 3>& s, long n, int i, int j,
                   int k, F&& f) {
  const long sy = s[0], sz = long(s[0]) * s[1];
  const int* col = m.innerIndexPtr();
  const double* value = m.valuePtr();
  int e = m.outerIndexPtr()[n];
  const int end = m.outerIndexPtr()[n + 1];
  for (int dz = std::max(-2, -k); dz <= std::min(2, s[2] - 1 - k); ++dz)
    for (int dy = std::max(-2, -j); dy <= std::min(2, s[1] - 1 - j); ++dy)
      for (int dx = std::max(-2, -i); dx <= std::min(2, s[0] - 1 - i); ++dx)
        if (e < end && col[e] == n + dz * sz + dy * sy + dx) f(dx, dy, dz, value[e++]);
  if (e != end) throw Error("registration: node matrix wider than the colouring allows");
}

// Node (i, j, k) of linear index n on a box, for row loops.
std::array<int, 3> nodeIndex(long n, const std::array<int, 3>& s) {
  return {int(n % s[0]), int((n / s[0]) % s[1]), int(n / (long(s[0]) * s[1]))};
}

// 1D trilinear prolongation from n/2 + 1 coarse nodes (coarse I on fine 2I): per fine
// node, its coarse nodes and weights in increasing order.
Transfer1d prolongation1d(int fine, bool coarsen) {
  Transfer1d p(fine);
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

// Its transpose: per coarse node, its fine nodes and weights in increasing order.
Transfer1d transpose1d(const Transfer1d& p, int coarse) {
  Transfer1d r(coarse);
  for (int i = 0; i < int(p.size()); ++i)
    for (auto [c, w] : p[i]) r[c].emplace_back(i, w);
  return r;
}

// out = T in per component for the 3D transfer T = T_z ⊗ T_y ⊗ T_x (the prolongation P or
// its transpose) given by its 1D rows: row n of the `rows` box sums over its nodes of the
// `cols` box in increasing linear index (the order the sparse P and Pᵀ once had), with the
// weight (t_x t_y) t_z. Lines of the box in parallel.
void applyTransfer(const std::array<Transfer1d, 3>& t, const std::array<int, 3>& rows,
                   const std::array<int, 3>& cols, const std::vector<double>& in,
                   std::vector<double>& out, int b) {
  out.resize(std::size_t(rows[0]) * rows[1] * rows[2] * b);
  tbb::parallel_for(0, rows[1] * rows[2], [&](int line) {
    const int j = line % rows[1], k = line / rows[1];
    for (int i = 0; i < rows[0]; ++i) {
      double acc[4] = {0, 0, 0, 0};
      for (auto [K, wz] : t[2][k])
        for (auto [J, wy] : t[1][j])
          for (auto [I, wx] : t[0][i]) {
            const double w = wx * wy * wz;
            const double* x = &in[((std::size_t(K) * cols[1] + J) * cols[0] + I) * b];
            for (int c = 0; c < b; ++c) acc[c] += w * x[c];
          }
      double* y = &out[(std::size_t(line) * rows[0] + i) * b];
      for (int c = 0; c < b; ++c) y[c] = acc[c];
    }
  });
}

// Pᵀ X P for the trilinear prolongation P (fine × coarse), X a node matrix on the fine box
// of stencil radius ≤ 2; the result has radius ≤ 2 on the coarse box. Row I is formed as
// Eigen's (Pᵀ X) P formed it — t = Σ_k P(k, I) X(k, ·) over the fine k in increasing
// order, then Σ_j t(j) P(j, ·) over the j in increasing order, every structurally reached
// entry kept — so the entries are the same sums in the same order, bit for bit, for any
// weights (isotropic grids have dyadic entries, where any order would do; the anisotropic
// Laplacian weights do not).
SparseRowMajor galerkinProduct(const SparseRowMajor& x, const std::array<Transfer1d, 3>& p,
                               const std::array<Transfer1d, 3>& r,
                               const std::array<int, 3>& nf, const std::array<int, 3>& nc) {
  // Each fine row is read by up to 8 coarse rows: find its entries' offsets (in the 5³ box
  // around the row's node) once.
  std::vector<std::uint8_t> offset(x.nonZeros());
  std::vector<std::uint8_t> reach(x.rows());  // per row, the radius per axis, 2 bits each
  tbb::parallel_for(long{0}, long(x.rows()), [&](long k) {
    const auto [i, j, kk] = nodeIndex(k, nf);
    int e = x.outerIndexPtr()[k];
    int radius[3] = {0, 0, 0};
    forStencilRow(x, nf, k, i, j, kk, [&](int dx, int dy, int dz, double) {
      offset[e++] = static_cast<std::uint8_t>(25 * (dz + 2) + 5 * (dy + 2) + dx + 2);
      radius[0] = std::max(radius[0], std::abs(dx));
      radius[1] = std::max(radius[1], std::abs(dy));
      radius[2] = std::max(radius[2], std::abs(dz));
    });
    reach[k] = static_cast<std::uint8_t>(radius[0] | radius[1] << 2 | radius[2] << 4);
  });
  // The coarse rows' length bound (fromRows's slots): X's radius r per axis becomes
  // ⌈(r + 1) / 2⌉ on a coarsened axis (fine couplings within 2I ± (1 + r)), r on the others.
  int max_row = 1;
  for (int a = 0; a < 3; ++a) {
    int r = 0;
    for (std::uint8_t q : reach) r = std::max(r, (q >> (2 * a)) & 3);
    max_row *= 2 * (nc[a] != nf[a] ? (r + 2) / 2 : r) + 1;
  }
  // 5³-box offset → 7³-box offset.
  std::array<int, 125> to7;
  for (int o = 0; o < 125; ++o) to7[o] = 49 * (o / 25 - 2) + 7 * (o / 5 % 5 - 2) + o % 5 - 2;
  return fromRows(
      long(nc[0]) * nc[1] * nc[2], long(nc[0]) * nc[1] * nc[2], max_row, [&](long row, RowOut& out) {
        const auto I = nodeIndex(row, nc);
        // The fine nodes under row I lie within ±1 of f = 2I (or I on an axis that is not
        // coarsened) per axis, their couplings within ±2 of those: t lives on the 7³ box
        // around f, the coarse row on the 5³ box around I.
        std::array<int, 3> f;
        for (int a = 0; a < 3; ++a) f[a] = nc[a] != nf[a] ? 2 * I[a] : I[a];
        double t[343];
        bool t_set[343] = {};
        for (auto [kz, wz] : r[2][I[2]])
          for (auto [ky, wy] : r[1][I[1]])
            for (auto [kx, wx] : r[0][I[0]]) {
              const double pk = wx * wy * wz;
              const long k = (long(kz) * nf[1] + ky) * nf[0] + kx;
              const int base = 49 * (kz - f[2] + 3) + 7 * (ky - f[1] + 3) + kx - f[0] + 3;
              for (int e = x.outerIndexPtr()[k]; e < x.outerIndexPtr()[k + 1]; ++e) {
                const int b = base + to7[offset[e]];
                const double v = x.valuePtr()[e] * pk;
                t[b] = t_set[b] ? t[b] + v : v;
                t_set[b] = true;
              }
            }
        double c[125];
        bool c_set[125] = {};
        for (int b = 0; b < 343; ++b) {
          if (!t_set[b]) continue;
          const int jx = f[0] + b % 7 - 3, jy = f[1] + b / 7 % 7 - 3, jz = f[2] + b / 49 - 3;
          for (auto [Jz, wz] : p[2][jz])
            for (auto [Jy, wy] : p[1][jy])
              for (auto [Jx, wx] : p[0][jx]) {
                const int cx = Jx - I[0] + 2, cy = Jy - I[1] + 2, cz = Jz - I[2] + 2;
                if (cx < 0 || cy < 0 || cz < 0 || cx > 4 || cy > 4 || cz > 4)
                  throw Error("registration: coarse regulariser wider than the colouring allows");
                const int o = 25 * cz + 5 * cy + cx;
                const double v = wx * wy * wz * t[b];
                c[o] = c_set[o] ? c[o] + v : v;
                c_set[o] = true;
              }
        }
        for (int o = 0; o < 125; ++o)
          if (c_set[o])
            out.add(((I[2] + o / 25 - 2) * nc[1] + I[1] + o / 5 % 5 - 2) * nc[0] + I[0] + o % 5 - 2,
                    c[o]);
      });
}

// out = α G + β M on G's pattern (M's pattern is part of it: the mass's couplings are those of
// the prolongation, which G's diagonal already reaches), entries α g + β m as Eigen's
// sparse sum formed them. Rows in parallel, pattern copied with them (not by copying G:
// first writes to fresh memory, page faults, are most of the cost, and this spreads them).
void regularised(const SparseRowMajor& g, double alpha, const SparseRowMajor& m, double beta,
                 SparseRowMajor& out) {
  out.resize(g.rows(), g.cols());
  out.resizeNonZeros(g.nonZeros());
  std::copy(g.outerIndexPtr(), g.outerIndexPtr() + g.rows() + 1, out.outerIndexPtr());
  tbb::parallel_for(Eigen::Index{0}, g.rows(), [&](Eigen::Index row) {
    SparseRowMajor::InnerIterator mi(m, row);
    for (int e = g.outerIndexPtr()[row]; e < g.outerIndexPtr()[row + 1]; ++e) {
      double v = alpha * g.valuePtr()[e];
      if (mi && mi.col() == g.innerIndexPtr()[e]) {
        v = v + beta * mi.value();
        ++mi;
      }
      out.innerIndexPtr()[e] = g.innerIndexPtr()[e];
      out.valuePtr()[e] = v;
    }
    if (mi) throw Error("registration: mass matrix couples nodes the regulariser does not");
  });
}

// The rows of `m` by kind (NodeOperator::RowKinds): a row's kind is the first earlier row
// with the same length, column offsets and value bits. Hashes in parallel, kinds assigned
// in row order. Gives up (empty) beyond `max_kinds` kinds.
NodeOperator::RowKinds compressRows(const SparseRowMajor& m, std::size_t max_kinds) {
  const long rows = m.rows();
  const int* outer = m.outerIndexPtr();
  const int* col = m.innerIndexPtr();
  const double* value = m.valuePtr();
  std::vector<std::uint64_t> hash(rows);
  tbb::parallel_for(long{0}, rows, [&](long n) {
    std::uint64_t h = 1469598103934665603ull;
    auto mix = [&](std::uint64_t v) { h = (h ^ v) * 1099511628211ull; };
    mix(std::uint64_t(outer[n + 1] - outer[n]));
    for (int e = outer[n]; e < outer[n + 1]; ++e) {
      mix(std::uint64_t(long(col[e]) - n));
      std::uint64_t bits;
      std::memcpy(&bits, &value[e], sizeof bits);
      mix(bits);
    }
    hash[n] = h;
  });
  NodeOperator::RowKinds k;
  k.kind.resize(rows);
  k.begin.push_back(0);
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> seen;
  auto same = [&](long n, std::uint32_t kind) {
    const int len = outer[n + 1] - outer[n];
    if (k.begin[kind + 1] - k.begin[kind] != len) return false;
    for (int q = 0; q < len; ++q) {
      const int e = outer[n] + q, f = k.begin[kind] + q;
      if (long(col[e]) - n != k.offset[f] ||
          std::memcmp(&value[e], &k.value[f], sizeof(double)) != 0)
        return false;
    }
    return true;
  };
  for (long n = 0; n < rows; ++n) {
    auto& candidates = seen[hash[n]];
    bool found = false;
    for (std::uint32_t c : candidates)
      if (same(n, c)) {
        k.kind[n] = c;
        found = true;
        break;
      }
    if (found) continue;
    const auto c = static_cast<std::uint32_t>(k.begin.size() - 1);
    if (c >= max_kinds) return {};
    for (int e = outer[n]; e < outer[n + 1]; ++e) {
      k.offset.push_back(long(col[e]) - n);
      k.value.push_back(value[e]);
    }
    k.begin.push_back(static_cast<int>(k.offset.size()));
    candidates.push_back(c);
    k.kind[n] = c;
  }
  return k;
}

}  // namespace

SparseRowMajor mirroredLaplacianSquared(const std::array<int, 3>& s,
                                        const std::array<double, 3>& weight) {
  const long count = long(s[0]) * s[1] * s[2];
  const long stride[3] = {1, s[0], long(s[0]) * s[1]};
  bool active[3];
  for (int a = 0; a < 3; ++a) active[a] = s[a] >= 2 && weight[a] != 0;
  // Row n of Δ as the triplets (n±a: w_a, n: −2 w_a per axis, a missing neighbour mirrored)
  // summed in their order: offsets (dx, dy, dz) ∈ {−1, 0, 1}, one axis at a time.
  struct Entry {
    int d[3];
    double value;
  };
  auto deltaRow = [&](const std::array<int, 3>& idx, Entry* out) {
    double diagonal = 0;
    bool first = true;
    int count_out = 0;
    Entry lower[3], upper[3];
    int lowers = 0, uppers = 0;
    for (int a = 0; a < 3; ++a) {
      if (!active[a]) continue;
      const bool lo = idx[a] > 0, hi = idx[a] < s[a] - 1;
      Entry e{{0, 0, 0}, lo && hi ? weight[a] : weight[a] + weight[a]};
      if (lo) {
        e.d[a] = -1;
        lower[lowers++] = e;
      }
      if (hi) {
        e.d[a] = 1;
        upper[uppers++] = e;
      }
      diagonal = first ? -2 * weight[a] : diagonal + -2 * weight[a];
      first = false;
    }
    // Increasing linear index: −z, −y, −x, self, +x, +y, +z.
    for (int q = lowers; q-- > 0;) out[count_out++] = lower[q];
    if (!first) out[count_out++] = Entry{{0, 0, 0}, diagonal};
    for (int q = 0; q < uppers; ++q) out[count_out++] = upper[q];
    return count_out;
  };
  // (ΔᵀΔ)(n, m) = Σ_k Δ(k, n) Δ(k, m) over k in increasing order (as Eigen's Δᵀ * Δ sums
  // it, so the entries are the same to the bit): k runs over row n's Δ neighbours (Δ's
  // pattern is symmetric), m over row k's entries, m − n within ±2 per axis.
  return fromRows(count, count, 25, [&](long n, RowOut& out) {
    const auto idx = nodeIndex(n, s);
    Entry row_n[7], row_k[7];
    const int entries_n = deltaRow(idx, row_n);
    double box[5][5][5];
    bool set[5][5][5] = {};
    for (int q = 0; q < entries_n; ++q) {
      const std::array<int, 3> k{idx[0] + row_n[q].d[0], idx[1] + row_n[q].d[1],
                                 idx[2] + row_n[q].d[2]};
      const int entries_k = deltaRow(k, row_k);
      double dkn = 0;  // Δ(k, n): the entry of row k at offset −d
      for (int e = 0; e < entries_k; ++e)
        if (row_k[e].d[0] == -row_n[q].d[0] && row_k[e].d[1] == -row_n[q].d[1] &&
            row_k[e].d[2] == -row_n[q].d[2])
          dkn = row_k[e].value;
      for (int e = 0; e < entries_k; ++e) {
        const int bx = row_n[q].d[0] + row_k[e].d[0] + 2, by = row_n[q].d[1] + row_k[e].d[1] + 2,
                  bz = row_n[q].d[2] + row_k[e].d[2] + 2;
        const double v = dkn * row_k[e].value;
        box[bz][by][bx] = set[bz][by][bx] ? box[bz][by][bx] + v : v;
        set[bz][by][bx] = true;
      }
    }
    for (int bz = 0; bz < 5; ++bz)
      for (int by = 0; by < 5; ++by)
        for (int bx = 0; bx < 5; ++bx)
          if (set[bz][by][bx])
            out.add(static_cast<int>(n + (bz - 2) * stride[2] + (by - 2) * stride[1] + bx - 2),
                    box[bz][by][bx]);
  });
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
    if (op.scalar.size() == 1 && !op.scalar_rows.empty()) {
      const NodeOperator::RowKinds& rk = op.scalar_rows[0];
      const std::uint32_t kind = rk.kind[n];
      for (int e = rk.begin[kind]; e < rk.begin[kind + 1]; ++e) {
        const double* xm = x + (long(n) + rk.offset[e]) * B;
        for (int c = 0; c < B; ++c) acc[c] += rk.value[e] * xm[c];
      }
    } else if (op.scalar.size() == 1) {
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
  // Eigen 3.4's SparseMatrix has no move constructor: a growing vector of them copies every
  // element, and push_back(std::move(m)) copies m, so these are reserved (a halving
  // hierarchy has fewer than 32 levels) and filled by swapping.
  for (auto* v : {&regulariser_, &mass_}) v->reserve(std::min(max_levels, 32));
  auto append = [](std::vector<SparseRowMajor>& v, SparseRowMajor& m) {
    v.emplace_back();
    v.back().swap(m);
  };
  regulariser_.emplace_back();  // level 0 is *fine_regulariser_, not copied
  mass_.emplace_back(fine.nodeCount(), fine.nodeCount());
  mass_.back().setIdentity();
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
    NodeOperator coarse;
    coarse.nodes = nc;
    coarse.unknowns = unknowns;
    std::array<Transfer1d, 3> p1, r1;
    for (int a = 0; a < 3; ++a) {
      p1[a] = prolongation1d(nf[a], coarsen[a]);
      r1[a] = transpose1d(p1[a], nc[a]);
    }
    // Galerkin products row by row (galerkinProduct); the coarse operators stay within
    // radius 2, so nodes of one Gauss-Seidel colour (period 3 per axis) do not couple.
    const SparseRowMajor& g_fine = ops_.size() == 1 ? fine_regulariser : regulariser_.back();
    SparseRowMajor g = galerkinProduct(g_fine, p1, r1, nf, nc);
    SparseRowMajor m = galerkinProduct(mass_.back(), p1, r1, nf, nc);
    prolong_.push_back(p1);
    restrict_.push_back(r1);
    append(regulariser_, g);
    append(mass_, m);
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
    op.scalar.reserve(op.unknowns);
    std::vector<double> distinct;
    for (int c = 0; c < op.unknowns; ++c) {
      auto it = std::find(distinct.begin(), distinct.end(), weight[c]);
      if (it == distinct.end()) {
        distinct.push_back(weight[c]);
        const SparseRowMajor& g = l == 0 ? *fine_regulariser_ : regulariser_[l];
        op.scalar.emplace_back();  // reserved: see the constructor on copies
        regularised(g, lambda * weight[c], mass_[l], epsilon, op.scalar.back());
        it = distinct.end() - 1;
      }
      op.scalar_of_component[c] = static_cast<int>(it - distinct.begin());
    }
    // By kind only with one matrix (the default: equal weights); a stencil has ~5 kinds
    // per axis, so a cap of an eighth of the rows only stops degenerate grids.
    op.scalar_rows.clear();
    if (op.scalar.size() == 1) {
      auto kinds = compressRows(op.scalar[0], std::max<std::size_t>(op.nodeCount() / 8, 1));
      if (!kinds.kind.empty()) op.scalar_rows.push_back(std::move(kinds));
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
                          bool forward, std::vector<double>* residual) const {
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
  // b − A x on plane k, once no later step of the sweep changes x within the stencil's
  // reach of it (radius 2: the two planes after it in sweep order are done).
  auto residualPlane = [&](int k) {
    tbb::parallel_for(0, s[1], [&](int r) {
      const std::size_t first = k * plane + std::size_t(r) * row;
      for (std::size_t n = first; n < first + row; ++n) {
        double ax[4];
        op.applyRow(n, x.data(), ax);
        for (int c = 0; c < nb; ++c) (*residual)[n * nb + c] = b[n * nb + c] - ax[c];
      }
    });
  };
  if (residual) residual->resize(op.size());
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
    if (residual && step_k >= 2) residualPlane(forward ? k - 2 : k + 2);
  }
  if (residual)
    for (int step_k = std::max(s[2] - 2, 0); step_k < s[2]; ++step_k)
      residualPlane(forward ? step_k : s[2] - 1 - step_k);
}

void NodeMultigrid::cycle(int level, const std::vector<double>& b, std::vector<double>& x,
                          int sweeps, std::vector<double>* residual) const {
  const NodeOperator& op = ops_[level];
  if (level + 1 == levels() && coarsest_direct_) {
    const Eigen::VectorXd sol = coarsest_.solve(Eigen::Map<const Eigen::VectorXd>(b.data(), b.size()));
    x.assign(sol.data(), sol.data() + sol.size());
    if (residual) {
      op.apply(x, *residual);
      for (std::size_t i = 0; i < residual->size(); ++i) (*residual)[i] = b[i] - (*residual)[i];
    }
    return;
  }
  x.assign(op.size(), 0.0);
  if (level + 1 == levels()) {  // no coarser grid: smoothing only, still symmetric
    for (int s = 0; s < sweeps; ++s) sweep(level, b, x, true);
    for (int s = 0; s < sweeps; ++s) sweep(level, b, x, false, s + 1 == sweeps ? residual : nullptr);
    return;
  }
  auto& [ax, bc, xc, correction, rc, ec] = scratch_[level];
  // ax = b − A x, formed by the last forward sweep.
  for (int s = 0; s < sweeps; ++s) sweep(level, b, x, true, s + 1 == sweeps ? &ax : nullptr);
  applyTransfer(restrict_[level], ops_[level + 1].nodes, op.nodes, ax, bc, op.unknowns);
  // W-cycle: a second coarse cycle on the coarse residual. Trilinear transfer is too
  // low-order for the biharmonic regulariser (orders 2 + 2 ≯ 4), so one coarse visit per
  // level lets the convergence degrade with the grid size; coarse levels have 1/8 of the
  // nodes, so the second visit costs little. Its residual rc = bc − A xc comes from the
  // first visit's last sweep.
  const bool second = level + 2 < levels();
  cycle(level + 1, bc, xc, sweeps, second ? &rc : nullptr);
  if (second) {
    cycle(level + 1, rc, ec, sweeps);
    for (std::size_t i = 0; i < xc.size(); ++i) xc[i] += ec[i];
  }
  applyTransfer(prolong_[level], op.nodes, ops_[level + 1].nodes, xc, correction, op.unknowns);
  tbb::parallel_for(std::size_t{0}, x.size(), [&](std::size_t i) { x[i] += correction[i]; });
  for (int s = 0; s < sweeps; ++s) sweep(level, b, x, false, s + 1 == sweeps ? residual : nullptr);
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
