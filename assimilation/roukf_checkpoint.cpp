// Checkpoint and restart of a whole estimation (HDF5 through core/hdf5.hpp). Layout:
//   /roukf/state (n), /roukf/basis_transposed (p × n = Lᵀ), /roukf/reduced_covariance (p × p)
//   /history/time (N, s), /history/theta (N × p), /history/theta_covariance (N × p × p),
//   /history/analysed (N, 0/1)
//   root attributes: format, time (s), steps, analyses, sigma_points, state_size, parameters
#include "assimilation/roukf.hpp"

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/hdf5.hpp"

#include <fmt/format.h>

namespace arteria::assimilation {

namespace {
constexpr const char* kFormat = "arteria-roukf-checkpoint-1";
}

void RoukfFilter::writeCheckpoint(const std::filesystem::path& file) const {
  writeAtomically(file, [&](const std::filesystem::path& tmp) {
    H5File h5(tmp, H5File::Mode::Create);
    const auto n = static_cast<std::size_t>(n_), p = static_cast<std::size_t>(p_);
    h5.write("roukf/state", {n}, x_.data());
    h5.write("roukf/basis_transposed", {p, n}, L_.data());  // column-major L = row-major Lᵀ
    h5.write("roukf/reduced_covariance", {p, p}, Uinv_.data());
    const std::size_t N = history_.size();
    std::vector<double> times(N), thetas(N * p), covariances(N * p * p);
    std::vector<std::int32_t> analysed(N);
    for (std::size_t k = 0; k < N; ++k) {
      times[k] = history_[k].time;
      analysed[k] = history_[k].analysed ? 1 : 0;
      std::copy_n(history_[k].theta.data(), p, thetas.data() + k * p);
      std::copy_n(history_[k].theta_covariance.data(), p * p, covariances.data() + k * p * p);
    }
    if (N > 0) {
      h5.write("history/time", {N}, times.data());
      h5.write("history/theta", {N, p}, thetas.data());
      h5.write("history/theta_covariance", {N, p, p}, covariances.data());
      h5.write("history/analysed", {N}, analysed.data());
    }
    h5.setAttribute("format", kFormat);
    h5.setAttribute("time", time_);
    h5.setAttribute("steps", double(summary_.steps));
    h5.setAttribute("analyses", double(summary_.analyses));
    h5.setAttribute("sigma_points", toString(options_.sigma_points));
    h5.setAttribute("state_size", double(n_));
    h5.setAttribute("parameters", double(p_));
  });
}

void RoukfFilter::readCheckpoint(const std::filesystem::path& file) {
  const H5File h5(file, H5File::Mode::Read);
  const std::string subject = file.string();
  if (h5.attributeString("format") != kFormat)
    throw InvalidInput(subject, "not an arteria ROUKF checkpoint");
  const int n = static_cast<int>(h5.attributeDouble("state_size"));
  const int p = static_cast<int>(h5.attributeDouble("parameters"));
  const std::string points = h5.attributeString("sigma_points");
  if (n != n_ || p != p_ || points != toString(options_.sigma_points))
    throw InvalidInput(subject, fmt::format("checkpoint of a model with n = {}, p = {}, {} sigma "
                                            "points; this filter has n = {}, p = {}, {}",
                                            n, p, points, n_, p_,
                                            toString(options_.sigma_points)));
  auto read = [&](const std::string& name, std::size_t expected) {
    H5Array<double> a = h5.readDouble(name);
    if (a.values.size() != expected)
      throw InvalidInput(subject, fmt::format("{} has {} values, expected {}", name,
                                              a.values.size(), expected));
    return a.values;
  };
  const auto N_ = static_cast<std::size_t>(n), P = static_cast<std::size_t>(p);
  const auto x = read("roukf/state", N_);
  const auto L = read("roukf/basis_transposed", N_ * P);
  const auto U = read("roukf/reduced_covariance", P * P);
  std::vector<RoukfRecord> history;
  if (h5.has("history/time")) {
    const auto times = h5.readDouble("history/time").values;
    const std::size_t count = times.size();
    const auto thetas = read("history/theta", count * P);
    const auto covariances = read("history/theta_covariance", count * P * P);
    const auto analysed = h5.readInt("history/analysed").values;
    if (analysed.size() != count) throw InvalidInput(subject, "history/analysed has a wrong size");
    for (std::size_t k = 0; k < count; ++k) {
      RoukfRecord r;
      r.time = times[k];
      r.theta = Eigen::Map<const Eigen::VectorXd>(thetas.data() + k * P, p);
      r.theta_covariance = Eigen::Map<const Eigen::MatrixXd>(covariances.data() + k * P * P, p, p);
      r.analysed = analysed[k] != 0;
      history.push_back(std::move(r));
    }
  }
  x_ = Eigen::Map<const Eigen::VectorXd>(x.data(), n);
  L_ = Eigen::Map<const Eigen::MatrixXd>(L.data(), n, p);
  Uinv_ = Eigen::Map<const Eigen::MatrixXd>(U.data(), p, p);
  time_ = h5.attributeDouble("time");
  summary_.steps = static_cast<int>(h5.attributeDouble("steps"));
  summary_.analyses = static_cast<int>(h5.attributeDouble("analyses"));
  history_ = std::move(history);
  sampled_ = false;  // the next step samples from what was read
}

}  // namespace arteria::assimilation
