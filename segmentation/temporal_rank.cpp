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

namespace {

// DᵀD for the second divided differences at the times `t` (empty: 0, 1, …, n − 1), scaled
// by the mean spacing squared so that μ does not depend on the time unit.
Eigen::MatrixXd secondDifferencePenalty(Eigen::Index n, const std::vector<double>& t) {
  auto at = [&](Eigen::Index i) { return t.empty() ? static_cast<double>(i) : t[static_cast<std::size_t>(i)]; };
  const double h = (at(n - 1) - at(0)) / static_cast<double>(n - 1);
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(n - 2, n);
  for (Eigen::Index i = 0; i + 2 < n; ++i) {
    const double h0 = at(i + 1) - at(i), h1 = at(i + 2) - at(i + 1), scale = 2 * h * h / (h0 + h1);
    d(i, i) = scale / h0;
    d(i, i + 1) = -scale * (1 / h0 + 1 / h1);
    d(i, i + 2) = scale / h1;
  }
  return d.transpose() * d;
}

}  // namespace

Eigen::VectorXd whittakerGcv(const Eigen::VectorXd& y, const std::vector<double>& time_s, double* dof) {
  const Eigen::Index n = y.size();
  if (n < 4) throw InvalidInput("temporal smoothing", "at least 4 values are needed");
  if (!time_s.empty()) {
    if (static_cast<Eigen::Index>(time_s.size()) != n)
      throw InvalidInput("temporal smoothing", "one time per frame expected");
    for (std::size_t i = 1; i < time_s.size(); ++i)
      if (!(time_s[i] > time_s[i - 1])) throw InvalidInput("temporal smoothing", "frame times must increase");
  }
  // H(μ) = Q (I + μΛ)⁻¹ Qᵀ with DᵀD = QΛQᵀ: one eigen-decomposition serves every μ.
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(secondDifferencePenalty(n, time_s));
  if (eigen.info() != Eigen::Success) throw InvalidInput("temporal smoothing", "penalty did not decompose");
  // The penalty's null space (constants, lines) has eigenvalues of rounding size, which a
  // large μ would turn into a change of the mean: they are zero.
  Eigen::VectorXd lambda = eigen.eigenvalues();
  const double cut = 1e-10 * lambda.cwiseAbs().maxCoeff();
  for (Eigen::Index i = 0; i < n; ++i)
    if (lambda[i] < cut) lambda[i] = 0;
  const Eigen::VectorXd qy = eigen.eigenvectors().transpose() * y;
  double best = INFINITY, best_mu = 0;
  for (int step = -30; step <= 60; ++step) {
    const double mu = std::pow(10.0, 0.1 * step);
    double rss = 0, trace = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double h = 1 / (1 + mu * lambda[i]);
      rss += ((1 - h) * qy[i]) * ((1 - h) * qy[i]);
      trace += h;
    }
    const double gcv = static_cast<double>(n) * rss / ((n - trace) * (n - trace));
    if (gcv < best) best = gcv, best_mu = mu;
  }
  Eigen::VectorXd h(n);
  for (Eigen::Index i = 0; i < n; ++i) h[i] = 1 / (1 + best_mu * lambda[i]);
  if (dof) *dof = h.sum();
  return eigen.eigenvectors() * h.cwiseProduct(qy);
}

TemporalRankSummary truncateTemporalRank(std::vector<std::vector<Vec3>>& frames,
                                         const TemporalRankOptions& options, const std::vector<double>& time_s) {
  if (auto p = options.validate(); !p.empty()) throw InvalidOption("--temporal-rank", p);
  TemporalRankSummary summary;
  const Eigen::Index f_count = static_cast<Eigen::Index>(frames.size());
  if (f_count < 2 || options.rank == 0) return summary;
  if (auto p = options.validate(frames.size()); !p.empty()) throw InvalidOption("--temporal-rank", p);
  if (!time_s.empty() && time_s.size() != frames.size())
    throw InvalidInput("surface series", "one time per frame expected");
  // Times that do not increase (a series without a frame interval) count as equally spaced.
  const bool timed = !time_s.empty() && std::adjacent_find(time_s.begin(), time_s.end(),
                                                           [](double a, double b) { return !(b > a); }) == time_s.end();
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

  const Eigen::MatrixXd u = eigen.eigenvectors().rightCols(rank);  // F × rank, largest last
  Eigen::MatrixXd course = u;  // each mode's time course, smoothed
  if (options.smooth_modes && f_count >= std::max(4, options.min_frames))
    for (Eigen::Index j = rank - 1; j >= 0; --j) {
      double dof = 0;
      course.col(j) = whittakerGcv(u.col(j), timed ? time_s : std::vector<double>{}, &dof);
      summary.mode_dof.push_back(dof);
    }
  const Eigen::MatrixXd kept = course * (u.transpose() * x);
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
