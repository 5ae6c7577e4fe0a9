#include "assimilation/sigma_points.hpp"

#include "core/error.hpp"

#include <cmath>

namespace arteria::assimilation {

int sigmaPointCount(SigmaPointType type, int p) {
  switch (type) {
    case SigmaPointType::Simplex: return p + 1;
    case SigmaPointType::Canonical: return 2 * p;
    case SigmaPointType::Star: return 2 * p + 1;
  }
  return 0;
}

SigmaPoints makeSigmaPoints(SigmaPointType type, int p) {
  if (p < 1) throw InvalidOption("sigma points", "need at least one parameter, got " + std::to_string(p));
  SigmaPoints s;
  const int r = sigmaPointCount(type, p);
  s.alpha = 1.0 / r;
  s.points = Eigen::MatrixXd::Zero(p, r);
  if (type == SigmaPointType::Simplex) {
    const double a = s.alpha;
    s.points(0, 0) = -1.0 / std::sqrt(2.0 * a);
    s.points(0, 1) = 1.0 / std::sqrt(2.0 * a);
    for (int d = 2; d <= p; ++d) {
      const double w = 1.0 / std::sqrt(a * d * (d + 1.0));
      for (int i = 0; i < d; ++i) s.points(d - 1, i) = w;
      s.points(d - 1, d) = -d * w;
    }
  } else {
    // Star keeps the canonical directions but spreads them so the origin can carry weight.
    const double scale = type == SigmaPointType::Canonical ? std::sqrt(double(p))
                                                           : std::sqrt((2.0 * p + 1.0) / 2.0);
    for (int k = 0; k < p; ++k) {
      s.points(k, k) = scale;
      s.points(k, p + k) = -scale;
    }
  }
  return s;
}

SigmaPointType parseSigmaPointType(const std::string& name) {
  if (name == "simplex") return SigmaPointType::Simplex;
  if (name == "canonical") return SigmaPointType::Canonical;
  if (name == "star") return SigmaPointType::Star;
  throw InvalidOption("sigma-points", "'" + name + "' is not one of simplex, canonical, star");
}

std::string toString(SigmaPointType type) {
  switch (type) {
    case SigmaPointType::Simplex: return "simplex";
    case SigmaPointType::Canonical: return "canonical";
    case SigmaPointType::Star: return "star";
  }
  return "?";
}

}  // namespace arteria::assimilation
