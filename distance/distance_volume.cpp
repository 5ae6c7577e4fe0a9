#include "distance/distance_volume.hpp"

#include <tbb/blocked_range2d.h>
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

constexpr int kBlock = 8;  // voxels per block edge: the unit of work and of far-field culling

struct BlockCounts {
  std::size_t exact = 0, clamped = 0;
};

// Fills one block. Voxels are visited row by row, each query hinted with the previous
// voxel's closest triangle (a tight bound, so little of the tree is visited; the hint does
// not change the answer). For the winding-number rule the sign is carried along a row while
// the step is shorter than the known distance: the ball of that radius holds no surface, so
// both voxels lie on the same side of it.
BlockCounts fillBlock(const SignedDistanceField::Impl& f, const ImageGeometry& g, const Mat3& m,
                      double band, const std::array<int, 3>& lo, const std::array<int, 3>& hi,
                      ImageF& out) {
  BlockCounts counts;
  const bool narrow = std::isfinite(band);
  const Vec3 centre_index(0.5 * (lo[0] + hi[0] - 1), 0.5 * (lo[1] + hi[1] - 1), 0.5 * (lo[2] + hi[2] - 1));
  const Vec3 centre = g.origin + m * centre_index;
  const double half_diagonal = 0.5 * (m * Vec3(hi[0] - lo[0] - 1, hi[1] - lo[1] - 1, hi[2] - lo[2] - 1)).norm();
  const std::size_t voxels = static_cast<std::size_t>(hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
  const SignRule rule = f.rule;

  double centre_distance = INFINITY;
  if (narrow || rule == SignRule::WindingNumber) {
    const double bound = narrow ? band + half_diagonal : INFINITY;
    const ClosestHit hit = f.closest(centre, bound * bound);
    if (hit.triangle >= 0) centre_distance = std::sqrt(hit.squared_distance);
  }
  if (narrow && centre_distance > band + half_diagonal) {
    bool negative = false;
    if (rule == SignRule::WindingNumber) negative = f.insideByWinding(centre);
    if (rule == SignRule::Pseudonormal) negative = f.negative(centre, f.closest(centre));
    const float value = static_cast<float>(negative ? -band : band);
    for (int k = lo[2]; k < hi[2]; ++k)
      for (int j = lo[1]; j < hi[1]; ++j)
        for (int i = lo[0]; i < hi[0]; ++i) out.at(i, j, k) = value;
    counts.clamped = voxels;
    return counts;
  }
  // A block whose centre is farther from the surface than its corners has one sign.
  const bool block_sign = rule == SignRule::WindingNumber && centre_distance > half_diagonal;
  const bool block_negative = block_sign && f.insideByWinding(centre);
  const double step = g.spacing[0];
  int hint = -1;
  for (int k = lo[2]; k < hi[2]; ++k)
    for (int j = lo[1]; j < hi[1]; ++j) {
      bool previous_negative = false;
      double previous_clear = -1;  // known surface-free radius around the previous voxel
      for (int i = lo[0]; i < hi[0]; ++i) {
        const Vec3 p = g.origin + m * Vec3(i, j, k);
        double d;
        bool negative = false;
        if (rule == SignRule::Pseudonormal) {
          const ClosestHit hit = f.closest(p, INFINITY, hint);
          hint = hit.triangle;
          d = std::sqrt(hit.squared_distance);
          negative = f.negative(p, hit);
        } else {
          const ClosestHit hit = f.closest(p, narrow ? band * band : INFINITY, hint);
          if (hit.triangle >= 0) hint = hit.triangle;
          d = hit.triangle >= 0 ? std::sqrt(hit.squared_distance) : INFINITY;
          const double clear = std::min(d, narrow ? band : d);
          if (rule == SignRule::WindingNumber && d > 0) {
            if (block_sign)
              negative = block_negative;
            else if (previous_clear >= 0 && step < std::max(previous_clear, clear))
              negative = previous_negative;
            else
              negative = f.insideByWinding(p);
          }
          previous_clear = clear;
          previous_negative = negative;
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
  return counts;
}

}  // namespace

ImageF signedDistanceVolume(const SignedDistanceField& field, const ImageGeometry& grid,
                            const DistanceVolumeOptions& options, DistanceVolumeSummary* summary,
                            const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (const std::string why = grid.validate(); !why.empty()) throw InvalidInput("grid", why);
  if (const std::string why = options.validate(); !why.empty()) throw InvalidOption("DistanceVolumeOptions", why);
  ImageF out(grid, 1, 0.0f);
  const Mat3 m = grid.indexToPhysicalMatrix();
  std::array<int, 3> blocks;
  for (int a = 0; a < 3; ++a) blocks[a] = (grid.size[a] + kBlock - 1) / kBlock;
  std::vector<BlockCounts> counts(static_cast<std::size_t>(blocks[0]) * blocks[1] * blocks[2]);
  for (int kb = 0; kb < blocks[2]; ++kb) {
    reportProgress(progress, static_cast<double>(kb) / blocks[2], "distance volume");
    tbb::parallel_for(tbb::blocked_range2d<int>(0, blocks[1], 0, blocks[0]),
                      [&](const tbb::blocked_range2d<int>& r) {
                        for (int jb = r.rows().begin(); jb != r.rows().end(); ++jb)
                          for (int ib = r.cols().begin(); ib != r.cols().end(); ++ib) {
                            const std::array<int, 3> lo{ib * kBlock, jb * kBlock, kb * kBlock};
                            const std::array<int, 3> hi{std::min(grid.size[0], lo[0] + kBlock),
                                                        std::min(grid.size[1], lo[1] + kBlock),
                                                        std::min(grid.size[2], lo[2] + kBlock)};
                            counts[(static_cast<std::size_t>(kb) * blocks[1] + jb) * blocks[0] + ib] =
                                fillBlock(field.impl(), grid, m, options.band_mm, lo, hi, out);
                          }
                    });
  }
  reportProgress(progress, 1.0, "distance volume");
  if (summary) {
    *summary = {};
    summary->sign = field.signRule();
    for (const BlockCounts& c : counts) summary->exact_voxels += c.exact, summary->clamped_voxels += c.clamped;
    summary->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return out;
}

}  // namespace arteria
