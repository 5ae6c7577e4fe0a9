#include "assimilation/roukf.hpp"

#include "core/error.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <vector>

namespace arteria::assimilation {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Row-parallel loops over the n entries of a state. Every row is computed by one task in a
// fixed order over particles and columns, so the result does not depend on the split.
template <class F>
void forRows(Eigen::Index n, F&& f) {
  constexpr Eigen::Index kGrain = 1024;  // a block of particles and L stays in L2
  if (n <= kGrain) {
    f(Eigen::Index{0}, n);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<Eigen::Index>(0, n, kGrain),
                    [&](const tbb::blocked_range<Eigen::Index>& range) {
                      f(range.begin(), range.end());
                    });
}

// One output column as a weighted sum of input columns. Terms with a zero coefficient are
// dropped: the simplex points, and C I with C lower triangular, are about half zeros
// (I(i)_k = 0 for k < i − 1), which halves the algebra (canonical and star: more).
struct Combination {
  double* out = nullptr;
  const double* start = nullptr;  // added first if not null
  std::vector<double> coeff;
  std::vector<const double*> src;
};

Combination combination(double* out, const double* start, const Eigen::MatrixXd& in,
                        const double* coeff) {
  Combination c{out, start, {}, {}};
  for (Eigen::Index t = 0; t < in.cols(); ++t)
    if (coeff[t] != 0.0) {
      c.coeff.push_back(coeff[t]);
      c.src.push_back(in.col(t).data());
    }
  return c;
}

// out[j] = start[j] + Σ_t coeff[t] · src[t][j], t in increasing order, for j in [b, e).
// Rows go in chunks of 8 whose partial sums stay in registers (one load per multiply–add
// instead of three); every row's sum has the same order whatever the chunking.
void weightedSum(const Combination& c, Eigen::Index b, Eigen::Index e) {
  constexpr int kChunk = 8;
  const std::size_t terms = c.coeff.size();
  const double* coeff = c.coeff.data();
  const double* const* src = c.src.data();
  const double* start = c.start;
  double* o = c.out;
  Eigen::Index j = b;
  for (; j + kChunk <= e; j += kChunk) {
    double acc[kChunk];
    for (int q = 0; q < kChunk; ++q) acc[q] = start ? start[j + q] : 0.0;
    for (std::size_t t = 0; t < terms; ++t) {
      const double w = coeff[t];
      const double* x = src[t] + j;
      for (int q = 0; q < kChunk; ++q) acc[q] += w * x[q];
    }
    for (int q = 0; q < kChunk; ++q) o[j + q] = acc[q];
  }
  for (; j < e; ++j) {
    double acc = start ? start[j] : 0.0;
    for (std::size_t t = 0; t < terms; ++t) acc += coeff[t] * src[t][j];
    o[j] = acc;
  }
}

// out[k] = Σ_i coeff(i, k) · in(:, i) over rows [0, rows), row-parallel.
void combineColumns(const Eigen::MatrixXd& in, const Eigen::MatrixXd& coeff,
                    const std::vector<double*>& out, Eigen::Index rows, bool parallel) {
  std::vector<Combination> combos;
  for (Eigen::Index k = 0; k < coeff.cols(); ++k)
    combos.push_back(combination(out[static_cast<std::size_t>(k)], nullptr, in, coeff.col(k).data()));
  auto run = [&](Eigen::Index b, Eigen::Index e) {
    for (const Combination& c : combos) weightedSum(c, b, e);
  };
  if (parallel) forRows(rows, run);
  else run(0, rows);
}

// Column 0: the weights α (the mean); columns 1..p: α I(i)ᵀ (the basis).
Eigen::MatrixXd meanAndBasisWeights(const SigmaPoints& sigma) {
  Eigen::MatrixXd coeff(sigma.count(), sigma.dimension() + 1);
  coeff.col(0).setConstant(sigma.alpha);
  coeff.rightCols(sigma.dimension()) = sigma.alpha * sigma.points.transpose();
  return coeff;
}

}  // namespace

bool RoukfOptions::isValid(int p, std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (p < 1) return fail("the model has no parameters to estimate");
  if (prior_covariance.size() != 0 &&
      (prior_covariance.rows() != p || prior_covariance.cols() != p))
    return fail(fmt::format("prior covariance is {}×{}, the model has {} parameters",
                            prior_covariance.rows(), prior_covariance.cols(), p));
  if (initial_theta.size() != 0 && initial_theta.size() != p)
    return fail(fmt::format("initial θ has {} entries, the model has {} parameters",
                            initial_theta.size(), p));
  if (initial_theta.size() != 0 && !initial_theta.allFinite())
    return fail("initial θ is not finite");
  return true;
}

std::string RoukfSummary::briefReport() const {
  return fmt::format("ROUKF: {} steps, {} analyses, engine {} ({} workers), model {:.3f} s, "
                     "filter algebra {:.3f} s",
                     steps, analyses, engine, workers, model_seconds, filter_seconds);
}

RoukfFilter::RoukfFilter(const ModelFactory& factory, Ensemble& ensemble, RoukfOptions options)
    : model_(factory()), ensemble_(ensemble), options_(std::move(options)) {
  if (!model_) throw InvalidInput("model factory", "returned no model");
  n_ = static_cast<int>(model_->stateSize());
  p_ = static_cast<int>(model_->parameterCount());
  std::string why;
  if (!options_.isValid(p_, &why)) throw InvalidOption("roukf", why);
  if (p_ > n_) throw InvalidInput("model", fmt::format("{} parameters in a state of {}", p_, n_));

  Eigen::MatrixXd prior = options_.prior_covariance.size() ? options_.prior_covariance
                                                           : Eigen::MatrixXd::Identity(p_, p_);
  const double asymmetry = (prior - prior.transpose()).cwiseAbs().maxCoeff();
  Eigen::LLT<Eigen::MatrixXd> llt(prior);
  if (!prior.allFinite() || asymmetry > 1e-12 * prior.cwiseAbs().maxCoeff() ||
      llt.info() != Eigen::Success)
    throw InvalidInput("prior covariance", "not symmetric positive definite");

  sigma_ = makeSigmaPoints(options_.sigma_points, p_);
  time_ = model_->time();
  x_.resize(n_);
  model_->getState({x_.data(), static_cast<std::size_t>(n_)});
  if (options_.initial_theta.size()) x_.tail(p_) = options_.initial_theta;
  if (!x_.allFinite()) throw InvalidInput("model", "initial state is not finite");
  L_ = Eigen::MatrixXd::Zero(n_, p_);
  L_.bottomRows(p_).setIdentity();
  Uinv_ = prior;  // U0 = (P0θ)⁻¹
  summary_.engine = ensemble_.engine();
  summary_.workers = ensemble_.workers();
}

Eigen::MatrixXd RoukfFilter::thetaCovariance() const {
  const Eigen::MatrixXd Lt = L_.bottomRows(p_);
  Eigen::MatrixXd P = Lt * Uinv_ * Lt.transpose();
  return 0.5 * (P + P.transpose());
}

void RoukfFilter::sample(Eigen::MatrixXd& particles) const {
  Eigen::LLT<Eigen::MatrixXd> llt(Uinv_);
  if (llt.info() != Eigen::Success)
    throw Error(fmt::format("ROUKF: U⁻¹ lost positive definiteness at t = {} s", time_));
  const Eigen::MatrixXd C = llt.matrixL();
  const Eigen::MatrixXd S = C * sigma_.points;  // p × r: x(i) = x⁺ + L S(:, i)
  const int r = sigma_.count();
  if (particles.rows() != n_ || particles.cols() != r) particles.resize(n_, r);
  std::vector<Combination> combos;
  for (int i = 0; i < r; ++i)
    combos.push_back(combination(particles.col(i).data(), x_.data(), L_, S.col(i).data()));
  forRows(n_, [&](Eigen::Index b, Eigen::Index e) {
    for (const Combination& c : combos) weightedSum(c, b, e);
  });
}

void RoukfFilter::meanAndBasis(const Eigen::MatrixXd& particles) {
  const Eigen::MatrixXd coeff = meanAndBasisWeights(sigma_);
  std::vector<double*> out{x_.data()};
  for (int k = 0; k < p_; ++k) out.push_back(L_.col(k).data());
  combineColumns(particles, coeff, out, n_, true);
}

void RoukfFilter::correct(const Eigen::MatrixXd& Z, double time) {
  const Eigen::Index m = Z.rows();
  Eigen::MatrixXd zHL(m, p_ + 1);  // [z̄, HL]
  std::vector<double*> out;
  for (int k = 0; k <= p_; ++k) out.push_back(zHL.col(k).data());
  combineColumns(Z, meanAndBasisWeights(sigma_), out, m, false);

  const auto weight = model_->weight(time);
  if (!weight || weight->size() != static_cast<std::size_t>(m))
    throw InvalidInput("model", fmt::format("observation weight at t = {} s has size {}, the "
                                            "observation {}",
                                            time, weight ? weight->size() : 0, m));
  Eigen::VectorXd y(m);
  model_->data(time, {y.data(), static_cast<std::size_t>(m)});
  if (!y.allFinite()) throw InvalidInput("data", fmt::format("non-finite values at t = {} s", time));
  Eigen::MatrixXd WHL(m, p_);
  for (int k = 0; k < p_; ++k) weight->apply(zHL.col(k + 1).data(), WHL.col(k).data());

  // U = Id + HLᵀ W⁻¹ HL and b = HLᵀ W⁻¹ (y − z̄), with sums in a fixed order.
  Eigen::MatrixXd U = Eigen::MatrixXd::Identity(p_, p_);
  Eigen::VectorXd bvec(p_);
  for (int k = 0; k < p_; ++k) {
    for (int l = k; l < p_; ++l) {
      double s = 0;
      for (Eigen::Index j = 0; j < m; ++j) s += zHL(j, k + 1) * WHL(j, l);
      U(k, l) += s;
      if (l != k) U(l, k) = U(k, l);
    }
    double s = 0;
    for (Eigen::Index j = 0; j < m; ++j) s += WHL(j, k) * (y[j] - zHL(j, 0));
    bvec[k] = s;
  }
  Eigen::LLT<Eigen::MatrixXd> llt(U);
  if (llt.info() != Eigen::Success || !U.allFinite())
    throw Error(fmt::format("ROUKF: U is not positive definite at t = {} s (non-finite "
                            "observations?)",
                            time));
  const Eigen::VectorXd c = llt.solve(bvec);
  Uinv_ = llt.solve(Eigen::MatrixXd::Identity(p_, p_));
  const Eigen::Index first = options_.correct_parameters_only ? n_ - p_ : 0;
  forRows(n_ - first, [&](Eigen::Index b, Eigen::Index e) {
    for (Eigen::Index j = first + b; j < first + e; ++j) {
      double s = x_[j];
      for (int k = 0; k < p_; ++k) s += L_(j, k) * c[k];
      x_[j] = s;
    }
  });
}

void RoukfFilter::record(bool analysed) {
  history_.push_back({time_, theta(), thetaCovariance(), analysed});
}

void RoukfFilter::step(double time) {
  if (!(time > time_))
    throw InvalidInput("ROUKF", fmt::format("step to t = {} s, not after the current {} s", time,
                                            time_));
  auto start = Clock::now();
  sample(particles_);
  const bool has_data = model_->hasData(time);
  if (has_data) {
    const auto m = static_cast<Eigen::Index>(model_->observationSize(time));
    if (observations_.rows() != m || observations_.cols() != sigma_.count())
      observations_.resize(m, sigma_.count());
  }
  summary_.filter_seconds += secondsSince(start);

  start = Clock::now();
  ensemble_.propagate(time_, time, particles_, has_data ? &observations_ : nullptr);
  summary_.model_seconds += secondsSince(start);

  start = Clock::now();
  meanAndBasis(particles_);
  time_ = time;
  if (has_data) {
    correct(observations_, time);
    ++summary_.analyses;
  } else {
    Uinv_.setIdentity();
  }
  if (!theta().allFinite())
    throw Error(fmt::format("ROUKF: θ became non-finite at t = {} s (the model diverged?)", time));
  ++summary_.steps;
  record(has_data);
  summary_.filter_seconds += secondsSince(start);
}

void RoukfFilter::run(std::span<const double> times, const ProgressCallback& progress) {
  for (std::size_t k = 0; k < times.size(); ++k) {
    step(times[k]);
    reportProgress(progress, double(k + 1) / double(times.size()), "roukf");
  }
}

}  // namespace arteria::assimilation
