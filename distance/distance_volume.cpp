#include "distance/distance_volume.hpp"

#include <tbb/parallel_for.h>

#include <chrono>
#include <vector>

#include "core/error.hpp"
#include "distance/mesh_distance_impl.hpp"

namespace arteria {

std::string DistanceVolumeOptions::validate() const {
  if (!(band_mm > 0)) return "band_mm must be > 0 (got " + std::to_string(band_mm) + ")";
  return {};
}

namespace {

constexpr int kBlock = 4;  // voxels per block edge: the unit of far-field culling

struct BlockCounts {
  std::size_t exact = 0, clamped = 0;
};

// A point whose sign is known, with the radius of a ball around it free of surface. Where the
// sign is constant off the surface (the winding number of a closed surface; the pseudonormal
// sign of a closed, consistently oriented one) it passes between two such points when their
// balls cover the segment joining them: |p - q| < clear_p + clear_q.
struct SignedPoint {
  bool valid = false;
  Vec3 point = Vec3::Zero();
  double clear = 0;
  bool negative = false;
};

// `margin` covers the rounding of the positions; the relative one that of the distances.
bool passes(const SignedPoint& from, const Vec3& p, double clear, double margin) {
  return from.valid && (p - from.point).norm() * (1 + 1e-9) + margin < from.clear + clear;
}

// What a block hands the next one along its row (the blocks of a row are filled in order, so
// this is deterministic).
struct RowState {
  SignedPoint last;                                // a signed point of the previous block
  std::array<SignedPoint, kBlock * kBlock> face;   // its voxels at i = hi - 1, by (j, k)
  int hint = -1;                                   // a nearby triangle (cell), for tree queries
};

// A point with no surface within `clear` mm: the centre of a superblock of blocks.
struct ClearBall {
  Vec3 centre = Vec3::Zero();
  double clear = -INFINITY;
};

// Per-task buffers, kept between blocks to save allocations.
struct Scratch {
  std::vector<int> leaves, candidates, near;
  SignedDistanceField::Impl::CandidateBounds bounds;
  std::array<double, kBlock * kBlock * kBlock> squared;
  std::array<int, kBlock * kBlock * kBlock> packed;  // closest packed triangle, -1: beyond reach
  std::array<SignedPoint, kBlock * kBlock * kBlock> sign;
};

BlockCounts fillBlock(const SignedDistanceField::Impl& f, const ImageGeometry& g, const Mat3& m,
                      double band, bool carry_signs, const ClearBall& far,
                      const std::array<int, 3>& lo,
                      const std::array<int, 3>& hi, RowState& row, Scratch& scratch,
                      ImageF& out) {
  BlockCounts counts;
  const bool narrow = std::isfinite(band);
  const bool winding = f.rule == SignRule::WindingNumber;
  const bool pseudonormal = f.rule == SignRule::Pseudonormal;
  auto position = [&](int i, int j, int k) -> Vec3 { return g.origin + m * Vec3(i, j, k); };
  const Vec3 centre_index(0.5 * (lo[0] + hi[0] - 1), 0.5 * (lo[1] + hi[1] - 1),
                          0.5 * (lo[2] + hi[2] - 1));
  const Vec3 centre = g.origin + m * centre_index;
  const double half_diagonal =
      0.5 * (m * Vec3(hi[0] - lo[0] - 1, hi[1] - lo[1] - 1, hi[2] - lo[2] - 1)).norm();
  const std::size_t voxels =
      static_cast<std::size_t>(hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
  // Margins: relative for the distances, absolute (1e-12 of the coordinates) for the rounding
  // of voxel and centre positions; both far above either.
  const double position_margin =
      1e-12 * (centre.lpNorm<Eigen::Infinity>() + g.origin.lpNorm<Eigen::Infinity>());

  // Known surface-free radius around the centre: its exact distance, or a lower bound of at
  // least band + half_diagonal when farther (then the whole block is beyond the band). Far from
  // the surface the bound of the enclosing superblock suffices (distances are 1-Lipschitz).
  double centre_clear =
      far.clear - (centre - far.centre).norm() * (1 + 1e-9) - position_margin;
  int centre_packed = -1;
  if (!(narrow && centre_clear >= band + half_diagonal)) {
    const double bound = narrow ? band + half_diagonal : INFINITY;
    const ClosestHit hit = f.closest(centre, bound * bound, row.hint);
    centre_clear = hit.triangle >= 0 ? std::sqrt(hit.squared_distance) : bound;
    if (hit.triangle >= 0) row.hint = hit.triangle, centre_packed = f.packed_index[hit.triangle];
  }
  // Sign at the centre, for voxels of a block without surface (exact for the winding rule).
  int centre_sign = -1;  // 1: negative, once known
  auto centreNegative = [&] {
    if (centre_sign < 0) {
      bool negative = false;
      if (carry_signs && passes(row.last, centre, centre_clear, position_margin)) {
        negative = row.last.negative;
      } else if (winding) {
        negative = f.insideByWinding(centre);
      } else if (pseudonormal) {
        const ClosestHit hit = f.closest(centre, INFINITY, row.hint);
        row.hint = hit.triangle;
        negative = f.negative(centre, hit);
      }
      centre_sign = negative;
    }
    return centre_sign == 1;
  };
  auto handOn = [&] {
    if (carry_signs && centre_sign >= 0) row.last = {true, centre, centre_clear, centre_sign == 1};
  };
  if (narrow && centre_clear >= band + half_diagonal) {
    const float value = static_cast<float>(centreNegative() ? -band : band);
    for (int k = lo[2]; k < hi[2]; ++k)
      for (int j = lo[1]; j < hi[1]; ++j)
        for (int i = lo[0]; i < hi[0]; ++i) out.at(i, j, k) = value;
    counts.clamped = voxels;
    for (SignedPoint& s : row.face) s.valid = false;
    handOn();
    return counts;
  }

  // Distances. Every voxel is within centre_clear + half_diagonal of the surface, and needs
  // its closest triangle only up to `reach` (the band, when its bounded query does not need
  // farther ones): only triangles within reach + half_diagonal of the centre can be it.
  // Pseudonormal rule: a block holding surface needs every voxel's own sign, beyond the band too.
  const bool bounded = narrow && (!pseudonormal || centre_clear > half_diagonal);
  const double reach =
      bounded ? std::min(band, centre_clear + half_diagonal) : centre_clear + half_diagonal;
  const double max_squared = bounded ? band * band : INFINITY;
  auto local = [&](int i, int j, int k) {
    return ((k - lo[2]) * kBlock + (j - lo[1])) * kBlock + (i - lo[0]);
  };
  // Gathered once per block, they replace a descent of the tree per voxel; when they are many
  // (far from the surface without a band) the descent is cheaper. Either way the answer is the
  // same.
  constexpr std::size_t kMaxGathered = 96;
  std::vector<int>& leaves = scratch.leaves;
  f.gatherLeaves(centre, (reach + half_diagonal) * (1 + 1e-9) + position_margin, leaves);
  if (leaves.size() <= kMaxGathered && centre_packed >= 0) {
    // The block's candidate triangles: within reach + half_diagonal of the centre by their
    // bounding cylinders.
    std::vector<int>& candidates = scratch.candidates;
    candidates.clear();
    {
      const double radius = (reach + half_diagonal) * (1 + 1e-9) + position_margin;
      const double scale = centre.lpNorm<Eigen::Infinity>();
      for (const int leaf : leaves) {
        const BvhNode& n = f.node(leaf);
        for (int t = n.first; t < n.first + n.count; ++t)
          if (cylinderDistanceSquared(f.packed_bound[t], centre, scale) <= radius * radius)
            candidates.push_back(t);
      }
    }
    scratch.bounds.assign(f, candidates);
    // Sub-blocks of 2^3 voxels, one per SIMD lane (lanes beyond the grid repeat a voxel). A
    // sub-block keeps the candidates within ub + r of its centre, ub bounding its voxels'
    // distances (to the centre's closest triangle, and the reach), r its radius: every triangle
    // that can be a voxel's closest, so the lanes' answers are closest()'s.
    using Impl = SignedDistanceField::Impl;
    constexpr int kLanes = Impl::kLanes;
    for (int k0 = lo[2]; k0 < hi[2]; k0 += 2)
      for (int j0 = lo[1]; j0 < hi[1]; j0 += 2)
        for (int i0 = lo[0]; i0 < hi[0]; i0 += 2) {
          std::array<Vec3, kLanes> p;
          std::array<int, kLanes> voxel;
          Vec3 sub_centre = Vec3::Zero();
          for (int l = 0; l < kLanes; ++l) {
            const int i = i0 + (l & 1), j = j0 + ((l >> 1) & 1), k = k0 + (l >> 2);
            const bool inside = i < hi[0] && j < hi[1] && k < hi[2];
            voxel[l] = inside ? local(i, j, k) : -1;
            p[l] = inside ? position(i, j, k) : position(i0, j0, k0);
            sub_centre += p[l] / kLanes;
          }
          double radius = 0;
          for (const Vec3& q : p) radius = std::max(radius, (q - sub_centre).norm());
          Impl::LaneClosest best;
          best.squared_distance.fill(INFINITY);
          best.packed.fill(-1);
          f.closestOfLanes(p, std::span<const int>(&centre_packed, 1), best);
          double upper = 0;
          for (int l = 0; l < kLanes; ++l) {
            upper = std::max(upper, std::min(std::sqrt(best.squared_distance[l]), reach));
            if (best.squared_distance[l] > max_squared)
              best.squared_distance[l] = max_squared, best.packed[l] = -1;
          }
          scratch.bounds.near(sub_centre, (upper + radius) * (1 + 1e-9) + position_margin,
                              scratch.near);
          f.closestOfLanes(p, scratch.near, best);
          for (int l = 0; l < kLanes; ++l)
            if (voxel[l] >= 0) {
              scratch.squared[voxel[l]] = best.squared_distance[l];
              scratch.packed[voxel[l]] = best.packed[l];
            }
        }
  } else {
    for (int k = lo[2]; k < hi[2]; ++k)
      for (int j = lo[1]; j < hi[1]; ++j)
        for (int i = lo[0]; i < hi[0]; ++i) {
          const ClosestHit hit = f.closest(position(i, j, k), max_squared, row.hint);
          const int v = local(i, j, k);
          scratch.squared[v] = hit.squared_distance;
          scratch.packed[v] = hit.triangle >= 0 ? f.packed_index[hit.triangle] : -1;
          if (hit.triangle >= 0) row.hint = hit.triangle;
        }
  }

  // Signs. Winding rule: the centre's for a block within its surface-free ball, else passed on
  // from a signed neighbour (the previous voxel along i, j or k, the previous block's last
  // column or signed point) whose ball meets the voxel's, else evaluated. Pseudonormal rule:
  // the closest feature's, or the centre's beyond the band.
  const bool block_sign = winding && centre_clear > half_diagonal;
  for (int k = lo[2]; k < hi[2]; ++k)
    for (int j = lo[1]; j < hi[1]; ++j)
      for (int i = lo[0]; i < hi[0]; ++i) {
        const int v = local(i, j, k);
        const Vec3 p = position(i, j, k);
        const bool hit = scratch.packed[v] >= 0;
        const double d = hit ? std::sqrt(scratch.squared[v]) : INFINITY;
        const double clear = std::min(d, band);
        bool negative = false;
        if (pseudonormal) {
          negative = hit ? f.negative(p, f.hitOn(p, scratch.packed[v])) : centreNegative();
        } else if (winding && d > 0) {
          if (block_sign) {
            negative = centreNegative();
          } else {
            const SignedPoint* from[4] = {
                i > lo[0] ? &scratch.sign[local(i - 1, j, k)]
                          : &row.face[(k - lo[2]) * kBlock + (j - lo[1])],
                j > lo[1] ? &scratch.sign[local(i, j - 1, k)] : nullptr,
                k > lo[2] ? &scratch.sign[local(i, j, k - 1)] : nullptr, &row.last};
            const SignedPoint* source = nullptr;
            for (const SignedPoint* s : from)
              if (s && passes(*s, p, clear, position_margin)) {
                source = s;
                break;
              }
            negative = source ? source->negative : f.insideByWinding(p);
          }
        }
        scratch.sign[v] = {d > 0, p, clear, negative};
        if (d > band) {
          out.at(i, j, k) = static_cast<float>(negative ? -band : band);
          ++counts.clamped;
        } else {
          out.at(i, j, k) = static_cast<float>(negative ? -d : d);
          ++counts.exact;
        }
      }
  if (carry_signs) {
    // The last column goes on to the next block, and its voxel farthest from the surface (or
    // the centre, if signed) as the point for the next block's centre.
    const SignedPoint* farthest = nullptr;
    for (int k = lo[2]; k < hi[2]; ++k)
      for (int j = lo[1]; j < hi[1]; ++j) {
        const SignedPoint& s = scratch.sign[local(hi[0] - 1, j, k)];
        row.face[(k - lo[2]) * kBlock + (j - lo[1])] = s;
        if (s.valid && (!farthest || s.clear > farthest->clear)) farthest = &s;
      }
    if (farthest) row.last = *farthest;
    handOn();
  }
  return counts;
}

}  // namespace

ImageF signedDistanceVolume(const SignedDistanceField& field, const ImageGeometry& grid,
                            const DistanceVolumeOptions& options, DistanceVolumeSummary* summary,
                            const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (const std::string why = grid.validate(); !why.empty()) throw InvalidInput("grid", why);
  if (const std::string why = options.validate(); !why.empty())
    throw InvalidOption("DistanceVolumeOptions", why);
  ImageF out(grid, 1, 0.0f);
  const Mat3 m = grid.indexToPhysicalMatrix();
  std::array<int, 3> blocks;
  for (int a = 0; a < 3; ++a) blocks[a] = (grid.size[a] + kBlock - 1) / kBlock;
  std::vector<BlockCounts> counts(static_cast<std::size_t>(blocks[0]) * blocks[1] * blocks[2]);
  // One task per row of blocks, filled in order (the carry makes the row sequential). Rows of
  // several slabs share one parallel loop: a loop's end waits for its slowest row, and on a
  // shared machine a preempted thread makes every wait long.
  const SignedDistanceField::Impl& f = field.impl();
  // Far from the surface, one query per superblock of kSuper^3 blocks spares its blocks theirs:
  // looking band + its diagonal far, it finds either no surface or a distance that bounds every
  // block centre's from below.
  constexpr int kSuper = 4;
  std::array<int, 3> supers;
  for (int a = 0; a < 3; ++a) supers[a] = (blocks[a] + kSuper - 1) / kSuper;
  auto superblock = [&](int ib, int jb, int kb) {
    return (static_cast<std::size_t>(kb / kSuper) * supers[1] + jb / kSuper) * supers[0] +
           ib / kSuper;
  };
  std::vector<ClearBall> balls(static_cast<std::size_t>(supers[0]) * supers[1] * supers[2]);
  if (std::isfinite(options.band_mm)) {
    tbb::parallel_for(std::size_t{0}, balls.size(), [&](std::size_t s) {
      const int si = static_cast<int>(s % supers[0]), sj = static_cast<int>(s / supers[0] % supers[1]),
                sk = static_cast<int>(s / supers[0] / supers[1]);
      Vec3 lo, hi;
      for (int a = 0; a < 3; ++a) {
        const int b = (a == 0 ? si : a == 1 ? sj : sk) * kSuper * kBlock;
        lo[a] = b;
        hi[a] = std::min(grid.size[a], b + kSuper * kBlock) - 1;
      }
      const Vec3 centre = grid.origin + m * (0.5 * (lo + hi));
      const double bound = options.band_mm + (m * (hi - lo)).norm();
      const ClosestHit hit = f.closest(centre, bound * bound);
      balls[s] = {centre, hit.triangle >= 0 ? std::sqrt(hit.squared_distance) : bound};
    });
  }
  constexpr int kSlabsPerLoop = 8;
  // Signs pass between voxels only where they are constant off the surface: the winding number
  // (its rule is meant for closed surfaces), and the pseudonormal sign of a closed, consistently
  // oriented surface.
  const bool carry_signs =
      f.rule == SignRule::WindingNumber ||
      (f.rule == SignRule::Pseudonormal && f.topology.closed() && f.topology.consistentlyOriented());
  for (int kb0 = 0; kb0 < blocks[2]; kb0 += kSlabsPerLoop) {
    reportProgress(progress, static_cast<double>(kb0) / blocks[2], "distance volume");
    const int slabs = std::min(kSlabsPerLoop, blocks[2] - kb0);
    tbb::parallel_for(0, slabs * blocks[1], [&](int row) {
      const int kb = kb0 + row / blocks[1], jb = row % blocks[1];
      RowState state;
      Scratch scratch;
      for (int ib = 0; ib < blocks[0]; ++ib) {
        const std::array<int, 3> lo{ib * kBlock, jb * kBlock, kb * kBlock};
        const std::array<int, 3> hi{std::min(grid.size[0], lo[0] + kBlock),
                                    std::min(grid.size[1], lo[1] + kBlock),
                                    std::min(grid.size[2], lo[2] + kBlock)};
        counts[(static_cast<std::size_t>(kb) * blocks[1] + jb) * blocks[0] + ib] =
            fillBlock(f, grid, m, options.band_mm, carry_signs,
                      balls[superblock(ib, jb, kb)], lo, hi, state, scratch, out);
      }
    });
  }
  reportProgress(progress, 1.0, "distance volume");
  if (summary) {
    *summary = {};
    summary->sign = field.signRule();
    for (const BlockCounts& c : counts)
      summary->exact_voxels += c.exact, summary->clamped_voxels += c.clamped;
    summary->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return out;
}

}  // namespace arteria
