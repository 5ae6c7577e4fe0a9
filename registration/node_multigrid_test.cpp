#include "registration/node_multigrid.hpp"

#include <gtest/gtest.h>

#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>
#include <iostream>
#include <random>

namespace arteria::registration_detail {
namespace {

SparseRowMajor biharmonic(const std::array<int, 3>& s) {
  return mirroredLaplacianSquared(s, {1.0, 1.0, 1.0});
}

// A random "image": sample points with positions in fine-node units and random rows a.
struct Sample {
  double position[3];
  double a[4];
};

std::vector<Sample> randomSamples(const std::array<int, 3>& s, int per_cell, double scale,
                                  std::mt19937& rng) {
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform;
  std::vector<Sample> out;
  const long cells = long(std::max(s[0] - 1, 1)) * std::max(s[1] - 1, 1) * std::max(s[2] - 1, 1);
  for (long c = 0; c < cells * per_cell; ++c) {
    Sample p{};
    for (int q = 0; q < 3; ++q) p.position[q] = s[q] > 1 ? uniform(rng) * (s[q] - 1) : 0.0;
    for (double& v : p.a) v = scale * normal(rng);
    out.push_back(p);
  }
  return out;
}

// TᵀT of the samples on a grid `factor` times coarser than the fine one: with nested
// trilinear grids this is exactly the Galerkin product of the fine TᵀT, as in the
// registration.
void assembleData(NodeOperator& op, const std::vector<Sample>& samples,
                  const std::array<int, 3>& factor) {
  const int B = op.unknowns, bb = B * B;
  const auto& s = op.nodes;
  op.blocks.assign(op.nodeCount() * kStoredOffsets * bb, 0.0f);
  for (const Sample& p : samples) {
    int cell[3];
    double t[3];
    for (int q = 0; q < 3; ++q) {
      const double x = p.position[q] / factor[q];
      cell[q] = std::min(int(x), std::max(s[q] - 2, 0));
      t[q] = s[q] > 1 ? x - cell[q] : 0.0;
    }
    std::vector<std::pair<int, double>> corners;  // (corner bits, weight)
    for (int c = 0; c < 8; ++c) {
      const int d[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
      if ((d[0] && s[0] < 2) || (d[1] && s[1] < 2) || (d[2] && s[2] < 2)) continue;
      double w = 1;
      for (int q = 0; q < 3; ++q) w *= d[q] ? t[q] : 1 - t[q];
      corners.emplace_back(c, w);
    }
    for (auto [c1, w1] : corners)
      for (auto [c2, w2] : corners) {
        const int dx = (c2 & 1) - (c1 & 1), dy = ((c2 >> 1) & 1) - ((c1 >> 1) & 1),
                  dz = ((c2 >> 2) & 1) - ((c1 >> 2) & 1);
        const int o = 9 * (dz + 1) + 3 * (dy + 1) + (dx + 1);
        if (o < 13) continue;
        const std::size_t n1 = (std::size_t(cell[2] + ((c1 >> 2) & 1)) * s[1] + cell[1] +
                                ((c1 >> 1) & 1)) * s[0] + cell[0] + (c1 & 1);
        float* blk = &op.blocks[(n1 * kStoredOffsets + o - 13) * bb];
        for (int q = 0; q < B; ++q)
          for (int r = 0; r < B; ++r) blk[q * B + r] += float(w1 * w2 * p.a[q] * p.a[r]);
      }
  }
}

struct Problem {
  SparseRowMajor regulariser;
  NodeMultigrid mg;
  Problem(const std::array<int, 3>& nodes, int B, double lambda, int max_levels, unsigned seed,
          double data_scale = 1.0)
      : regulariser(biharmonic(nodes)), mg(nodes, B, regulariser, max_levels) {
    std::mt19937 rng(seed);
    const auto samples = randomSamples(nodes, 6, data_scale, rng);
    for (int l = 0; l < mg.levels(); ++l) assembleData(mg.op(l), samples, mg.spacingFactor(l));
    mg.setRegularisation(lambda, 1e-6, {1.0, 1.0, 1.0, 0.5});
    mg.finalise();
  }
};

std::vector<double> randomVector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<double> v(n);
  for (double& x : v) x = normal(rng);
  return v;
}

// The operators as they used to be formed, by Eigen's triplets and sparse products: the
// row-by-row construction must give the same patterns and the same bits.
SparseRowMajor eigenLaplacianSquared(const std::array<int, 3>& s, const std::array<double, 3>& weight) {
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

SparseRowMajor eigenProlongation(const std::array<int, 3>& nf, const std::array<int, 3>& nc) {
  std::vector<Eigen::Triplet<double>> trip;
  auto p1 = [](int fine, bool coarsen, int i) {
    std::vector<std::pair<int, double>> p;
    if (!coarsen) p = {{i, 1.0}};
    else if (i % 2 == 0) p = {{i / 2, 1.0}};
    else p = {{i / 2, 0.5}, {i / 2 + 1, 0.5}};
    (void)fine;
    return p;
  };
  for (int k = 0; k < nf[2]; ++k)
    for (int j = 0; j < nf[1]; ++j)
      for (int i = 0; i < nf[0]; ++i)
        for (auto [K, wz] : p1(nf[2], nc[2] != nf[2], k))
          for (auto [J, wy] : p1(nf[1], nc[1] != nf[1], j))
            for (auto [I, wx] : p1(nf[0], nc[0] != nf[0], i))
              trip.emplace_back((long(k) * nf[1] + j) * nf[0] + i, (long(K) * nc[1] + J) * nc[0] + I,
                                wx * wy * wz);
  SparseRowMajor p(long(nf[0]) * nf[1] * nf[2], long(nc[0]) * nc[1] * nc[2]);
  p.setFromTriplets(trip.begin(), trip.end());
  return p;
}

void expectSameBits(const SparseRowMajor& a, const SparseRowMajor& b) {
  ASSERT_EQ(a.rows(), b.rows());
  ASSERT_EQ(a.nonZeros(), b.nonZeros());
  for (Eigen::Index r = 0; r <= a.rows(); ++r)
    ASSERT_EQ(a.outerIndexPtr()[r], b.outerIndexPtr()[r]) << "row " << r;
  for (Eigen::Index e = 0; e < a.nonZeros(); ++e) {
    ASSERT_EQ(a.innerIndexPtr()[e], b.innerIndexPtr()[e]) << "entry " << e;
    ASSERT_EQ(std::memcmp(a.valuePtr() + e, b.valuePtr() + e, sizeof(double)), 0)
        << "entry " << e << ": " << a.valuePtr()[e] << " vs " << b.valuePtr()[e];
  }
}

// Isotropic weights (dyadic entries, exact in any order), the anisotropic weights of
// (h_min / h_a)² (where the order of the sums matters), 2D, thin and odd/even boxes.
TEST(NodeMultigrid, OperatorsEqualTheSparseProductsBitForBit) {
  const std::vector<std::pair<std::array<int, 3>, std::array<double, 3>>> cases = {
      {{9, 8, 7}, {1.0, 1.0, 1.0}},
      {{11, 6, 9}, {1.0, std::pow(1.6 / 3.0, 2), std::pow(1.6 / 2.0, 2)}},
      {{10, 13, 1}, {std::pow(1.0 / 1.3, 2), 1.0, 0.0}},
      {{2, 7, 3}, {0.7, 1.0, 0.3}},
  };
  for (const auto& [nodes, weight] : cases) {
    SCOPED_TRACE(testing::Message() << nodes[0] << "x" << nodes[1] << "x" << nodes[2]);
    const SparseRowMajor g = mirroredLaplacianSquared(nodes, weight);
    expectSameBits(g, eigenLaplacianSquared(nodes, weight));
    NodeMultigrid mg(nodes, 2, g);
    mg.setRegularisation(3.7, 1e-3, {1.0, 0.3, 1.0, 1.0});
    SparseRowMajor eg = g, em(g.rows(), g.cols());
    em.setIdentity();
    for (int l = 0; l < mg.levels(); ++l) {
      SCOPED_TRACE(testing::Message() << "level " << l);
      if (l > 0) {
        const SparseRowMajor p = eigenProlongation(mg.nodes(l - 1), mg.nodes(l));
        const SparseRowMajor r = p.transpose();
        eg = SparseRowMajor(SparseRowMajor(r * eg) * p);
        em = SparseRowMajor(SparseRowMajor(r * em) * p);
      }
      const NodeOperator& op = mg.op(l);
      ASSERT_EQ(op.scalar.size(), 2u);
      expectSameBits(op.scalar[0], SparseRowMajor(3.7 * 1.0 * eg + 1e-3 * em));
      expectSameBits(op.scalar[1], SparseRowMajor(3.7 * 0.3 * eg + 1e-3 * em));
    }
  }
}

TEST(NodeOperator, ApplyMatchesAssembledSymmetricMatrix) {
  Problem p({5, 4, 3}, 4, 3.0, 1, 1);
  const NodeOperator& op = p.mg.op(0);
  const std::size_t n = op.size();
  Eigen::MatrixXd dense(n, n);
  std::vector<double> e(n, 0.0), col;
  for (std::size_t c = 0; c < n; ++c) {
    e[c] = 1;
    op.apply(e, col);
    e[c] = 0;
    dense.col(c) = Eigen::Map<Eigen::VectorXd>(col.data(), n);
  }
  EXPECT_LT((dense - dense.transpose()).norm(), 1e-5 * dense.norm());
  EXPECT_GT(dense.ldlt().vectorD().minCoeff(), 0.0);
}

TEST(NodeMultigrid, HierarchyHalvesTheGridAndNests) {
  const SparseRowMajor g = biharmonic({33, 17, 2});
  NodeMultigrid mg({33, 17, 2}, 4, g);
  ASSERT_GE(mg.levels(), 3);
  EXPECT_EQ(mg.nodes(1), (std::array<int, 3>{17, 9, 2}));
  EXPECT_EQ(mg.spacingFactor(1), (std::array<int, 3>{2, 2, 1}));
  EXPECT_EQ(mg.nodes(2), (std::array<int, 3>{9, 5, 2}));
  EXPECT_LE(mg.op(mg.levels() - 1).size(), std::size_t(NodeMultigrid::kCoarsestUnknowns));
}

TEST(NodeMultigrid, VCycleIsSymmetric) {
  Problem p({13, 11, 9}, 4, 50.0, 64, 2);
  const std::size_t n = p.mg.op(0).size();
  const auto u = randomVector(n, 3), v = randomVector(n, 4);
  std::vector<double> mu, mv;
  p.mg.vcycle(u, mu);
  p.mg.vcycle(v, mv);
  const double a = dot(v, mu), b = dot(u, mv);
  EXPECT_NEAR(a, b, 1e-9 * std::abs(a));
  EXPECT_GT(dot(u, mu), 0.0);
}

// The point of the multigrid: the smooth (biharmonic) modes that block Jacobi needs many
// iterations for are handled on the coarse grids, so PCG converges in a few iterations
// that barely grow with the grid size (λ = 200 as the registration's default; data terms
// of two strengths).
TEST(NodeMultigrid, PcgConvergesInFewIterationsWhereJacobiDoesNot) {
  for (double data : {0.0, 3.0}) {
    int previous = 0;
    for (int size : {9, 17, 33}) {
      Problem p({size, size, size}, 4, 200.0, 64, 5, data);
      const NodeOperator& op = p.mg.op(0);
      const auto b = randomVector(op.size(), 6);
      std::vector<double> x_mg, x_jacobi;
      const int mg_its = conjugateGradients(op, b, x_mg, 1e-6, 300,
                                            [&](const auto& r, auto& z) { p.mg.vcycle(r, z); });
      const int jacobi_its = conjugateGradients(
          op, b, x_jacobi, 1e-6, 120, [&](const auto& r, auto& z) { p.mg.blockJacobi(r, z); });
      std::vector<double> ax;
      op.apply(x_mg, ax);
      double res = 0;
      for (std::size_t i = 0; i < ax.size(); ++i) res += (ax[i] - b[i]) * (ax[i] - b[i]);
      EXPECT_LE(std::sqrt(res), 1.01e-6 * std::sqrt(dot(b, b)));
      std::cout << "data " << data << ", " << size << "^3 nodes: multigrid " << mg_its
                << " iterations, block Jacobi " << jacobi_its << "\n";
      EXPECT_LE(mg_its, 25);
      if (size > 9) {
        EXPECT_GT(jacobi_its, 4 * mg_its);
      }
      if (previous) {
        EXPECT_LE(mg_its, previous + 4);  // nearly independent of the size
      }
      previous = mg_its;
    }
  }
}

// Different component weights (the intensity unknown's κ) give a second scalar matrix.
TEST(NodeMultigrid, BitIdenticalAtAnyThreadCount) {
  auto solve = [](int threads) {
    tbb::task_arena arena(threads);
    std::vector<double> x;
    arena.execute([&] {
      Problem p({17, 13, 11}, 4, 200.0, 64, 7, 2.0);
      const auto b = randomVector(p.mg.op(0).size(), 8);
      conjugateGradients(p.mg.op(0), b, x, 1e-8, 100,
                         [&](const auto& r, auto& z) { p.mg.vcycle(r, z); });
    });
    return x;
  };
  EXPECT_EQ(solve(1), solve(4));
}

// Equal component weights (the default): one scalar matrix, whose rows the products read
// by kind. They must give the bits the sparse rows give, also on the Galerkin levels and
// in 2D, and the multigrid PCG must stay the same at any thread count.
TEST(NodeMultigrid, RowKindsGiveTheSparseRowsBits) {
  for (const std::array<int, 3>& nodes : {std::array<int, 3>{19, 15, 13}, std::array<int, 3>{33, 21, 1}}) {
    SparseRowMajor g = biharmonic(nodes);
    NodeMultigrid mg(nodes, 4, g, 64);
    std::mt19937 rng(3);
    const auto samples = randomSamples(nodes, 6, 1.0, rng);
    for (int l = 0; l < mg.levels(); ++l) assembleData(mg.op(l), samples, mg.spacingFactor(l));
    mg.setRegularisation(50.0, 1e-6, {1.0, 1.0, 1.0, 1.0});
    mg.finalise();
    ASSERT_FALSE(mg.op(0).scalar_rows.empty());
    EXPECT_LT(mg.op(0).scalar_rows[0].begin.size(), 200u);  // 5 kinds per axis, at most
    for (int l = 0; l < mg.levels(); ++l) {
      NodeOperator& op = mg.op(l);
      const auto x = randomVector(op.size(), 11 + l);
      std::vector<double> by_kind, by_row;
      op.apply(x, by_kind);
      const auto kinds = op.scalar_rows;
      op.scalar_rows.clear();
      op.apply(x, by_row);
      op.scalar_rows = kinds;
      ASSERT_EQ(by_kind.size(), by_row.size());
      EXPECT_EQ(std::memcmp(by_kind.data(), by_row.data(), by_row.size() * sizeof(double)), 0)
          << "level " << l;
    }
    auto solve = [&](int threads) {
      tbb::task_arena arena(threads);
      std::vector<double> x;
      arena.execute([&] {
        const auto b = randomVector(mg.op(0).size(), 8);
        conjugateGradients(mg.op(0), b, x, 1e-8, 100,
                           [&](const auto& r, auto& z) { mg.vcycle(r, z); });
      });
      return x;
    };
    EXPECT_EQ(solve(1), solve(2));
  }
}

}  // namespace
}  // namespace arteria::registration_detail
