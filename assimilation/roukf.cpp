#include "assimilation/roukf.hpp"

#include "core/error.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <immintrin.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

namespace arteria::assimilation {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// The rows of a state go in fixed blocks of kBlock: a block of the r particle columns, of
// x⁺ and of L (r · kBlock doubles each) stays in L1/L2 while it is combined. Every row is
// computed by one task in a fixed order over particles and columns, and the block
// boundaries do not depend on the thread count, so neither do the results.
constexpr Eigen::Index kBlock = 256;

// f(b, e) for every block [b, e) of [0, n), in parallel.
template <class F>
void forBlocks(Eigen::Index n, F&& f) {
  const Eigen::Index blocks = (n + kBlock - 1) / kBlock;
  auto run = [&](Eigen::Index first, Eigen::Index last) {
    for (Eigen::Index q = first; q < last; ++q) f(q * kBlock, std::min(n, (q + 1) * kBlock));
  };
  constexpr Eigen::Index kBlocksPerTask = 16;
  if (blocks <= kBlocksPerTask) {
    run(0, blocks);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<Eigen::Index>(0, blocks, kBlocksPerTask),
                    [&](const tbb::blocked_range<Eigen::Index>& range) {
                      run(range.begin(), range.end());
                    });
}

// The non-zero coefficients of one output column as a weighted sum of input columns, in
// increasing input order. The simplex points, and C I with C lower triangular, are about
// half zeros (I(i)_k = 0 for k < i − 1), which halves the multiply–adds.
struct Terms {
  std::vector<Eigen::Index> input;
  std::vector<double> coeff;
};

// One Terms per column of `coeff` (inputs × outputs).
std::vector<Terms> nonZeroTerms(const Eigen::MatrixXd& coeff) {
  std::vector<Terms> terms(static_cast<std::size_t>(coeff.cols()));
  for (Eigen::Index k = 0; k < coeff.cols(); ++k)
    for (Eigen::Index t = 0; t < coeff.rows(); ++t)
      if (coeff(t, k) != 0.0) {
        terms[static_cast<std::size_t>(k)].input.push_back(t);
        terms[static_cast<std::size_t>(k)].coeff.push_back(coeff(t, k));
      }
  return terms;
}

// Rows [j, rows) of weightedSum one by one (the remainder of the vector loops).
void weightedSumRows(const Terms& terms, const double* start, const double* in,
                     Eigen::Index ld_in, double* out, Eigen::Index j, Eigen::Index rows) {
  for (; j < rows; ++j) {
    double acc = start ? start[j] : 0.0;
    for (std::size_t t = 0; t < terms.coeff.size(); ++t)
      acc += terms.coeff[t] * in[terms.input[t] * ld_in + j];
    out[j] = acc;
  }
}

// weightedSumRows with AVX, 16 rows at a time in four 4-lane registers (one load per
// multiply–add; the loop is instruction-bound once a block is in L1). Lane for lane the same
// multiplications and additions in the same order as the scalar loop (no fused
// multiply–add), so the same bits whatever the vector width or the chunking.
__attribute__((target("avx"))) void weightedSumAvx(const Terms& terms, const double* start,
                                                   const double* in, Eigen::Index ld_in,
                                                   double* out, Eigen::Index rows) {
  constexpr int kWide = 16;
  const std::size_t count = terms.coeff.size();
  Eigen::Index j = 0;
  for (; j + kWide <= rows; j += kWide) {
    __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
    if (start) {
      a0 = _mm256_loadu_pd(start + j);
      a1 = _mm256_loadu_pd(start + j + 4);
      a2 = _mm256_loadu_pd(start + j + 8);
      a3 = _mm256_loadu_pd(start + j + 12);
    }
    for (std::size_t t = 0; t < count; ++t) {
      const __m256d w = _mm256_set1_pd(terms.coeff[t]);
      const double* x = in + terms.input[t] * ld_in + j;
      a0 = _mm256_add_pd(a0, _mm256_mul_pd(w, _mm256_loadu_pd(x)));
      a1 = _mm256_add_pd(a1, _mm256_mul_pd(w, _mm256_loadu_pd(x + 4)));
      a2 = _mm256_add_pd(a2, _mm256_mul_pd(w, _mm256_loadu_pd(x + 8)));
      a3 = _mm256_add_pd(a3, _mm256_mul_pd(w, _mm256_loadu_pd(x + 12)));
    }
    _mm256_storeu_pd(out + j, a0);
    _mm256_storeu_pd(out + j + 4, a1);
    _mm256_storeu_pd(out + j + 8, a2);
    _mm256_storeu_pd(out + j + 12, a3);
  }
  weightedSumRows(terms, start, in, ld_in, out, j, rows);
}

// The same with AVX-512, 32 rows in four 8-lane registers. (Written out with intrinsics like
// the AVX one: one template over GCC's generic vector types, inlined into target-specific
// functions, compiled to wrong code with GCC 12.)
__attribute__((target("avx512f"))) void weightedSumAvx512(const Terms& terms, const double* start,
                                                         const double* in, Eigen::Index ld_in,
                                                         double* out, Eigen::Index rows) {
  constexpr int kWide = 32;
  const std::size_t count = terms.coeff.size();
  Eigen::Index j = 0;
  for (; j + kWide <= rows; j += kWide) {
    __m512d a0 = _mm512_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
    if (start) {
      a0 = _mm512_loadu_pd(start + j);
      a1 = _mm512_loadu_pd(start + j + 8);
      a2 = _mm512_loadu_pd(start + j + 16);
      a3 = _mm512_loadu_pd(start + j + 24);
    }
    for (std::size_t t = 0; t < count; ++t) {
      const __m512d w = _mm512_set1_pd(terms.coeff[t]);
      const double* x = in + terms.input[t] * ld_in + j;
      a0 = _mm512_add_pd(a0, _mm512_mul_pd(w, _mm512_loadu_pd(x)));
      a1 = _mm512_add_pd(a1, _mm512_mul_pd(w, _mm512_loadu_pd(x + 8)));
      a2 = _mm512_add_pd(a2, _mm512_mul_pd(w, _mm512_loadu_pd(x + 16)));
      a3 = _mm512_add_pd(a3, _mm512_mul_pd(w, _mm512_loadu_pd(x + 24)));
    }
    _mm512_storeu_pd(out + j, a0);
    _mm512_storeu_pd(out + j + 8, a1);
    _mm512_storeu_pd(out + j + 16, a2);
    _mm512_storeu_pd(out + j + 24, a3);
  }
  weightedSumAvx(terms, start ? start + j : nullptr, in + j, ld_in, out + j, rows - j);
}

const bool kHaveAvx512 = __builtin_cpu_supports("avx512f");
const bool kHaveAvx = __builtin_cpu_supports("avx");

// out = start + Σ_t coeff_t · in(:, t) over `rows` rows (start null: 0), the terms in order;
// out may be start (each chunk of start is read before that chunk of out is written).
// Without AVX (CPUs before 2011) the scalar loop, slower but the same bits.
void weightedSum(const Terms& terms, const double* start, const double* in, Eigen::Index ld_in,
                 double* out, Eigen::Index rows) {
  if (kHaveAvx512) weightedSumAvx512(terms, start, in, ld_in, out, rows);
  else if (kHaveAvx) weightedSumAvx(terms, start, in, ld_in, out, rows);
  else weightedSumRows(terms, start, in, ld_in, out, 0, rows);
}

// Output 0 of `terms` to `first`, output k ≥ 1 to rest + (k − 1) · ld_rest: the mean and
// basis [x⁻, L] (or [z̄, HL]) of the columns of `in`.
void combine(const std::vector<Terms>& terms, const double* in, Eigen::Index ld_in, double* first,
             double* rest, Eigen::Index ld_rest, Eigen::Index rows) {
  for (std::size_t k = 0; k < terms.size(); ++k)
    weightedSum(terms[k], nullptr, in, ld_in,
                k == 0 ? first : rest + static_cast<Eigen::Index>(k - 1) * ld_rest, rows);
}

// Sampling of `rows` rows: particle i = x + L S(:, i). The one routine both the first
// sampling and the fused pass use, so that they agree bit for bit.
void sampleRows(const std::vector<Terms>& S, const double* x, const double* L, Eigen::Index ld_L,
                double* particles, Eigen::Index ld_particles, Eigen::Index rows) {
  for (std::size_t i = 0; i < S.size(); ++i)
    weightedSum(S[i], x, L, ld_L, particles + static_cast<Eigen::Index>(i) * ld_particles, rows);
}

// S = chol(U⁻¹) I (p × r) as non-zero terms per particle: x(i) = x⁺ + L S(:, i). False if
// U⁻¹ is not positive definite.
bool samplingTerms(const Eigen::MatrixXd& Uinv, const SigmaPoints& sigma, std::vector<Terms>& S) {
  Eigen::LLT<Eigen::MatrixXd> llt(Uinv);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::MatrixXd C = llt.matrixL();
  S = nonZeroTerms(C * sigma.points);
  return true;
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

void RoukfFilter::sample() {
  std::vector<Terms> S;
  if (!samplingTerms(Uinv_, sigma_, S))
    throw Error(fmt::format("ROUKF: U⁻¹ lost positive definiteness at t = {} s", time_));
  if (particles_.rows() != n_ || particles_.cols() != sigma_.count())
    particles_.resize(n_, sigma_.count());
  forBlocks(n_, [&](Eigen::Index b, Eigen::Index e) {
    sampleRows(S, x_.data() + b, L_.data() + b, n_, particles_.data() + b, n_, e - b);
  });
  sampled_ = true;
}

// One pass over the propagated particles, block by block: x⁻ and L, x⁺ = x⁻ + L c (the rows
// `first` on, none without data), and the next step's particles x⁺ + L S(:, i) in place
// of the propagated ones. The particles are read once and written once, x⁺ and L written
// once; everything else stays in L1/L2.
void RoukfFilter::update(const Eigen::VectorXd& c) {
  const std::vector<Terms> mean_basis = nonZeroTerms(meanAndBasisWeights(sigma_));
  std::vector<Terms> S;
  const bool resample = samplingTerms(Uinv_, sigma_, S);  // otherwise the next step reports it
  const Eigen::Index first =
      c.size() == 0 ? n_ : (options_.correct_parameters_only ? n_ - p_ : 0);
  Terms correction;  // x⁺ = x⁻ + Σ_k c_k L(:, k), every k (zeros too), in order
  for (Eigen::Index k = 0; k < c.size(); ++k) {
    correction.input.push_back(k);
    correction.coeff.push_back(c[k]);
  }
  double* particles = particles_.data();
  forBlocks(n_, [&](Eigen::Index b, Eigen::Index e) {
    double* x = x_.data() + b;
    double* L = L_.data() + b;
    combine(mean_basis, particles + b, n_, x, L, n_, e - b);
    const Eigen::Index from = std::clamp(first, b, e) - b;
    weightedSum(correction, x + from, L + from, n_, x + from, e - b - from);
    if (resample) sampleRows(S, x, L, n_, particles + b, n_, e - b);
  });
  sampled_ = resample;
}

Eigen::VectorXd RoukfFilter::analyse(const Eigen::MatrixXd& Z, double time) {
  const Eigen::Index m = Z.rows();
  Eigen::MatrixXd zHL(m, p_ + 1);  // [z̄, HL]
  const std::vector<Terms> mean_basis = nonZeroTerms(meanAndBasisWeights(sigma_));
  forBlocks(m, [&](Eigen::Index b, Eigen::Index e) {
    combine(mean_basis, Z.data() + b, m, zHL.data() + b, zHL.data() + m + b, m, e - b);
  });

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
  Uinv_ = llt.solve(Eigen::MatrixXd::Identity(p_, p_));
  return llt.solve(bvec);
}

void RoukfFilter::record(bool analysed) {
  history_.push_back({time_, theta(), thetaCovariance(), analysed});
}

void RoukfFilter::step(double time) {
  if (!(time > time_))
    throw InvalidInput("ROUKF", fmt::format("step to t = {} s, not after the current {} s", time,
                                            time_));
  auto start = Clock::now();
  if (!sampled_) sample();  // the first step, or after readCheckpoint() or a failed step
  sampled_ = false;         // propagation overwrites them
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
  Eigen::VectorXd c;  // x⁺ = x⁻ + L c; empty: no correction
  if (has_data) {
    c = analyse(observations_, time);
    ++summary_.analyses;
  } else {
    Uinv_.setIdentity();
  }
  time_ = time;
  update(c);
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
