// Sigma points of the reduced-order unscented Kalman filter (Moireau & Chapelle 2011):
// r points I(i) ∈ R^p with one constant weight α such that Σ α I(i) = 0 and
// Σ α I(i) I(i)ᵀ = Id_p, so that x + L C I(i) samples mean x and covariance L C Cᵀ Lᵀ.
#pragma once

#include <Eigen/Dense>

#include <string>

namespace arteria::assimilation {

enum class SigmaPointType {
  // p + 1 points, the minimal set (the default; what makes the filter cost ≈ p + 1 runs).
  Simplex,
  // 2p points ±√p e_k, α = 1/(2p).
  Canonical,
  // 2p + 1 points: the canonical ones scaled by √((2p + 1)/(2p)) and the origin,
  // α = 1/(2p + 1) (Verdandi's "star").
  Star,
};

struct SigmaPoints {
  Eigen::MatrixXd points;  // p × r, column i is I(i)
  double alpha = 0;        // the common weight, 1/r
  int count() const { return static_cast<int>(points.cols()); }
  int dimension() const { return static_cast<int>(points.rows()); }
};

// Simplex points are built recursively (METHOD.md §5): for d = 1 the pair ∓1/√(2α); for
// d = 2..p each existing point is extended with 1/√(α d (d+1)) and the point
// (0, …, 0, −d/√(α d (d+1))) is appended. Throws InvalidOption for p < 1.
SigmaPoints makeSigmaPoints(SigmaPointType type, int p);

// Number of sigma points (= particles) of a type for p parameters.
int sigmaPointCount(SigmaPointType type, int p);

// "simplex", "canonical", "star"; InvalidOption otherwise.
SigmaPointType parseSigmaPointType(const std::string& name);
std::string toString(SigmaPointType type);

}  // namespace arteria::assimilation
