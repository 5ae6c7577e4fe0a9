#include "segmentation/temporal_rank.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace arteria::segmentation {

std::string TemporalRankOptions::validate() const {
  if (rank < kAuto) return "temporal rank must be auto (-1), 0 or positive";
  if (!(threshold_over_median > 0)) return "temporal rank threshold must be positive";
  if (min_frames < 3) return "temporal rank: at least 3 frames are needed for auto";
  return {};
}

std::string TemporalRankOptions::validate(std::size_t frames) const {
  if (auto p = validate(); !p.empty()) return p;
  const long most = static_cast<long>(frames) - 1;
  if (rank > most)
    return std::to_string(rank) + " modes asked of " + std::to_string(frames) + " frames (at most " +
           std::to_string(most) + ")";
  return {};
}

TemporalRankSummary truncateTemporalRank(std::vector<std::vector<Vec3>>& frames,
                                         const TemporalRankOptions& options) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("--temporal-rank", p);
  TemporalRankSummary summary;
  const Eigen::Index f_count = static_cast<Eigen::Index>(frames.size());
  if (f_count < 2 || options.rank == 0) return summary;
  if (auto p = options.validate(frames.size()); !p.empty()) throw InvalidOption("--temporal-rank", p);
  const std::size_t nodes = frames[0].size();
  for (const auto& frame : frames)
    if (frame.size() != nodes) throw InvalidInput("surface series", "frames of different node counts");
  const Eigen::Index m = static_cast<Eigen::Index>(3 * nodes);

  // X: one row per frame, centred on the temporal mean.
  Eigen::MatrixXd x(f_count, m);
  for (Eigen::Index f = 0; f < f_count; ++f)
    for (std::size_t n = 0; n < nodes; ++n) x.row(f).segment<3>(3 * n) = frames[f][n].transpose();
  const Eigen::RowVectorXd mean = x.colwise().mean();
  x.rowwise() -= mean;

  // The temporal modes are the eigenvectors of the small frames × frames Gram matrix
  // X Xᵀ (singular values² as eigenvalues), so nothing of size (3N)² is formed.
  const Eigen::MatrixXd gram = x * x.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(gram);
  if (eigen.info() != Eigen::Success) throw InvalidInput("surface series", "temporal modes did not converge");
  for (Eigen::Index i = f_count - 1; i >= 0; --i)
    summary.singular_values_mm.push_back(std::sqrt(std::max(0.0, eigen.eigenvalues()[i])));

  int rank = options.rank;
  if (rank == TemporalRankOptions::kAuto) {
    if (f_count < options.min_frames) return summary;
    // The median of the f − 1 non-trivial singular values (centring removes one).
    std::vector<double> s(summary.singular_values_mm.begin(), summary.singular_values_mm.end() - 1);
    std::sort(s.begin(), s.end());
    const std::size_t h = s.size() / 2;
    const double median = s.size() % 2 ? s[h] : 0.5 * (s[h - 1] + s[h]);
    rank = 1;
    while (rank < f_count - 1 && summary.singular_values_mm[rank] > options.threshold_over_median * median)
      ++rank;
  }
  summary.rank = rank;
  summary.applied = true;

  const Eigen::MatrixXd u = eigen.eigenvectors().rightCols(rank);  // F × rank
  const Eigen::MatrixXd kept = u * (u.transpose() * x);
  double sum = 0;
  for (Eigen::Index f = 0; f < f_count; ++f)
    for (std::size_t n = 0; n < nodes; ++n) {
      const Vec3 p = (mean.segment<3>(3 * n) + kept.row(f).segment<3>(3 * n)).transpose();
      const double change = (p - frames[f][n]).norm();
      sum += change;
      summary.max_change_mm = std::max(summary.max_change_mm, change);
      frames[f][n] = p;
    }
  summary.mean_change_mm = sum / static_cast<double>(f_count * static_cast<Eigen::Index>(nodes));
  return summary;
}

}  // namespace arteria::segmentation
