#include "registration/node_multigrid.hpp"

#include <gtest/gtest.h>

#include <tbb/task_arena.h>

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

}  // namespace
}  // namespace arteria::registration_detail
