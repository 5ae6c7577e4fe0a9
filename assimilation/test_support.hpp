// Helpers shared by the assimilation tests.
#pragma once

#include <Eigen/Dense>

#include <cstring>

namespace arteria::assimilation::test_support {

// Same shape and the same bits in every entry (not just equal values).
inline bool sameBits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

}  // namespace arteria::assimilation::test_support
