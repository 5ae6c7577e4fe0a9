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

// What a block hands to the next one along its row (blocks of a row are filled in order, so
// this is deterministic). For the winding-number rule a sign is carried between two points
// when their distance is below the surface-free radius known around either of them: the
// segment then cannot cross the surface.
struct Carry {
  bool valid = false;
  Vec3 point = Vec3::Zero();
  double clear = 0;  // no surface within this radius of `point`
  bool negative = false;
  int hint = -1;  // a nearby triangle, for the pseudonormal rule's unbounded queries
};

bool carried(const Carry& c, const Vec3& p, double clear) {
  return c.valid && (p - c.point).norm() < std::max(c.clear, clear);
}

// Leaf lists of fillBlock, kept between blocks to save allocations.
struct Scratch {
  std::vector<int> leaves;
  std::array<std::vector<SignedDistanceField::Impl::NearLeaf>, 8> sub_leaves;
};

// Fills one block; voxel queries are hinted with the previous voxel's closest triangle (a
// tight bound, so little of the tree is visited; the hint does not change the answer).
BlockCounts fillBlock(const SignedDistanceField::Impl& f, const ImageGeometry& g, const Mat3& m,
                      double band, const std::array<int, 3>& lo, const std::array<int, 3>& hi,
                      Carry& carry, Scratch& scratch, ImageF& out) {
  BlockCounts counts;
  const bool narrow = std::isfinite(band);
  const bool winding = f.rule == SignRule::WindingNumber;
  const Vec3 centre_index(0.5 * (lo[0] + hi[0] - 1), 0.5 * (lo[1] + hi[1] - 1),
                          0.5 * (lo[2] + hi[2] - 1));
  const Vec3 centre = g.origin + m * centre_index;
  const double half_diagonal =
      0.5 * (m * Vec3(hi[0] - lo[0] - 1, hi[1] - lo[1] - 1, hi[2] - lo[2] - 1)).norm();
  const std::size_t voxels =
      static_cast<std::size_t>(hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);

  // Known surface-free radius around the centre: its exact distance, or band + half_diagonal
  // when farther (then the whole block is beyond the band).
  double centre_clear;
  {
    const double bound = narrow ? band + half_diagonal : INFINITY;
    const ClosestHit hit = f.closest(centre, bound * bound, carry.hint);
    centre_clear = hit.triangle >= 0 ? std::sqrt(hit.squared_distance) : bound;
    if (hit.triangle >= 0) carry.hint = hit.triangle;
  }
  // Sign at the centre when the block holds no surface (exact for the winding rule).
  auto centreNegative = [&] {
    bool negative = false;
    if (winding) {
      negative = carried(carry, centre, centre_clear) ? carry.negative : f.insideByWinding(centre);
      carry = {true, centre, centre_clear, negative, carry.hint};
    } else if (f.rule == SignRule::Pseudonormal) {
      const ClosestHit hit = f.closest(centre, INFINITY, carry.hint);
      carry.hint = hit.triangle;
      negative = f.negative(centre, hit);
    }
    return negative;
  };
  if (narrow && centre_clear >= band + half_diagonal) {
    const float value = static_cast<float>(centreNegative() ? -band : band);
    for (int k = lo[2]; k < hi[2]; ++k)
      for (int j = lo[1]; j < hi[1]; ++j)
        for (int i = lo[0]; i < hi[0]; ++i) out.at(i, j, k) = value;
    counts.clamped = voxels;
    return counts;
  }
  // Every voxel is within centre_clear + half_diagonal of the surface, and needs its closest
  // triangle only up to `reach` (the band, when its bounded query does not need farther ones):
  // only leaves within reach + half_diagonal of the centre can hold it. Gathered once, they
  // replace a descent of the tree per voxel; when they are many (far from the surface without
  // a band) the descent is cheaper. Either way the answer is the same.
  // Pseudonormal rule: a block holding surface needs every voxel's own sign, beyond the band too.
  const bool bounded = narrow && (f.rule != SignRule::Pseudonormal || centre_clear > half_diagonal);
  const double reach =
      bounded ? std::min(band, centre_clear + half_diagonal) : centre_clear + half_diagonal;
  constexpr std::size_t kMaxGathered = 96;
  std::vector<int>& leaves = scratch.leaves;
  // Margins: relative for the distances, absolute (1e-12 of the coordinates) for the rounding
  // of voxel and centre positions; both far above either.
  const double position_margin =
      1e-12 * (centre.lpNorm<Eigen::Infinity>() + g.origin.lpNorm<Eigen::Infinity>());
  f.gatherLeaves(centre, (reach + half_diagonal) * (1 + 1e-9) + position_margin, leaves);
  const bool gathered = leaves.size() <= kMaxGathered;
  // Each 2^3 sub-block searches only the gathered leaves within its own reach (the same
  // argument one level down: its voxels are within half_diagonal - sub_half_diagonal... of
  // the block centre's bound), about a third of the block's near the band's edge.
  auto& sub_leaves = scratch.sub_leaves;
  std::array<bool, 8> sub_ready{};
  std::array<double, 8> sub_slack{};
  auto closest = [&](int i, int j, int k, const Vec3& p, double max_squared, int h) {
    if (!gathered) return f.closest(p, max_squared, h);
    const int si = (i - lo[0]) >> 1, sj = (j - lo[1]) >> 1, sk = (k - lo[2]) >> 1;
    const int s = (sk * 2 + sj) * 2 + si;
    if (!sub_ready[s]) {
      const std::array<int, 3> slo{lo[0] + 2 * si, lo[1] + 2 * sj, lo[2] + 2 * sk};
      const std::array<int, 3> shi{std::min(hi[0], slo[0] + 2), std::min(hi[1], slo[1] + 2),
                                   std::min(hi[2], slo[2] + 2)};
      const Vec3 sub_centre =
          g.origin + m * Vec3(0.5 * (slo[0] + shi[0] - 1), 0.5 * (slo[1] + shi[1] - 1),
                              0.5 * (slo[2] + shi[2] - 1));
      const double sub_half =
          0.5 * (m * Vec3(shi[0] - slo[0] - 1, shi[1] - slo[1] - 1, shi[2] - slo[2] - 1)).norm();
      // Every voxel of the sub-block is within centre_clear + |sub_centre - centre| + sub_half
      // of the surface.
      const double upper = centre_clear + (sub_centre - centre).norm() + sub_half;
      const double sub_reach = bounded ? std::min(band, upper) : upper;
      f.filterLeaves(sub_centre, (sub_reach + sub_half) * (1 + 1e-9) + position_margin, leaves,
                     sub_leaves[s]);
      sub_slack[s] = sub_half * (1 + 1e-9) + position_margin;
      sub_ready[s] = true;
    }
    return f.closestAmongNear(p, sub_leaves[s], sub_slack[s], max_squared, h);
  };
  const bool block_sign = winding && centre_clear > half_diagonal;
  const bool block_negative = block_sign && centreNegative();
  if (!block_sign) carry.valid = false;
  int hint = carry.hint;
  int centre_sign = -1;          // pseudonormal rule: centre's sign once needed (1: negative)
  Carry slice_start, row_start;  // first voxel of the previous slice / row, winding rule
  for (int k = lo[2]; k < hi[2]; ++k)
    for (int j = lo[1]; j < hi[1]; ++j) {
      Carry previous = j > lo[1] ? row_start : slice_start;
      for (int i = lo[0]; i < hi[0]; ++i) {
        const Vec3 p = g.origin + m * Vec3(i, j, k);
        double d;
        bool negative = false;
        if (f.rule == SignRule::Pseudonormal) {
          // In a block clear of the surface, voxels beyond the band take the centre's sign
          // (as in far blocks), so a bounded query suffices.
          const ClosestHit hit = closest(i, j, k, p, bounded ? band * band : INFINITY, hint);
          if (hit.triangle >= 0) {
            hint = hit.triangle;
            d = std::sqrt(hit.squared_distance);
            negative = f.negative(p, hit);
          } else {
            d = INFINITY;
            if (centre_sign < 0) centre_sign = centreNegative();
            negative = centre_sign == 1;
          }
        } else {
          const ClosestHit hit = closest(i, j, k, p, bounded ? band * band : INFINITY, hint);
          if (hit.triangle >= 0) hint = hit.triangle;
          d = hit.triangle >= 0 ? std::sqrt(hit.squared_distance) : INFINITY;
          const double clear = std::min(d, band);
          if (winding && d > 0) {
            if (block_sign)
              negative = block_negative;
            else if (carried(previous, p, clear))
              negative = previous.negative;
            else
              negative = f.insideByWinding(p);
          }
          previous = {true, p, clear, negative, -1};
          if (i == lo[0]) {
            row_start = previous;
            if (j == lo[1]) slice_start = previous;
          }
        }
        if (d > band) {
          out.at(i, j, k) = static_cast<float>(negative ? -band : band);
          ++counts.clamped;
        } else {
          out.at(i, j, k) = static_cast<float>(negative ? -d : d);
          ++counts.exact;
        }
      }
    }
  carry.hint = hint;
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
  constexpr int kSlabsPerLoop = 8;
  for (int kb0 = 0; kb0 < blocks[2]; kb0 += kSlabsPerLoop) {
    reportProgress(progress, static_cast<double>(kb0) / blocks[2], "distance volume");
    const int slabs = std::min(kSlabsPerLoop, blocks[2] - kb0);
    tbb::parallel_for(0, slabs * blocks[1], [&](int row) {
      const int kb = kb0 + row / blocks[1], jb = row % blocks[1];
      Carry carry;
      Scratch scratch;
      for (int ib = 0; ib < blocks[0]; ++ib) {
        const std::array<int, 3> lo{ib * kBlock, jb * kBlock, kb * kBlock};
        const std::array<int, 3> hi{std::min(grid.size[0], lo[0] + kBlock),
                                    std::min(grid.size[1], lo[1] + kBlock),
                                    std::min(grid.size[2], lo[2] + kBlock)};
        counts[(static_cast<std::size_t>(kb) * blocks[1] + jb) * blocks[0] + ib] =
            fillBlock(field.impl(), grid, m, options.band_mm, lo, hi, carry, scratch, out);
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
