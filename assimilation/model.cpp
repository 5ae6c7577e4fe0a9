#include "assimilation/model.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace arteria::assimilation {

DiagonalWeight::DiagonalWeight(Eigen::VectorXd diagonal) : diagonal_(std::move(diagonal)) {
  bool any = false;
  for (Eigen::Index i = 0; i < diagonal_.size(); ++i) {
    if (!std::isfinite(diagonal_[i]) || diagonal_[i] < 0)
      throw InvalidInput("observation weight", "entry " + std::to_string(i) + " is " +
                                                   std::to_string(diagonal_[i]) +
                                                   ", must be finite and >= 0");
    any = any || diagonal_[i] > 0;
  }
  if (!any) throw InvalidInput("observation weight", "every entry is 0: nothing is observed");
}

std::shared_ptr<DiagonalWeight> DiagonalWeight::fromVariance(std::size_t m, double variance) {
  if (!(variance > 0) || !std::isfinite(variance))
    throw InvalidInput("observation error", "variance must be finite and > 0");
  return std::make_shared<DiagonalWeight>(
      Eigen::VectorXd::Constant(static_cast<Eigen::Index>(m), 1.0 / variance));
}

void DiagonalWeight::apply(const double* r, double* out) const {
  for (Eigen::Index i = 0; i < diagonal_.size(); ++i) out[i] = diagonal_[i] * r[i];
}

SparseWeight::SparseWeight(Eigen::SparseMatrix<double, Eigen::RowMajor> matrix)
    : matrix_(std::move(matrix)) {
  if (matrix_.rows() != matrix_.cols())
    throw InvalidInput("observation weight", "sparse W⁻¹ is " + std::to_string(matrix_.rows()) +
                                                 "×" + std::to_string(matrix_.cols()) +
                                                 ", must be square");
  matrix_.makeCompressed();
}

void SparseWeight::apply(const double* r, double* out) const {
  for (Eigen::Index i = 0; i < matrix_.outerSize(); ++i) {
    double s = 0;
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(matrix_, i); it; ++it)
      s += it.value() * r[it.col()];
    out[i] = s;
  }
}

void Model::data(double time, std::span<double> y) const {
  (void)time;
  std::fill(y.begin(), y.end(), 0.0);
}

}  // namespace arteria::assimilation
