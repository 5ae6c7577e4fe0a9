// The share of a box (a voxel, or a sub-sample cell of one) lying beyond a plane: the
// partial-volume response of a box-averaging detector to a planar edge. Shared by the
// phantom, which renders edges through it, and the segmentation's refinement, which fits
// edges with it; the phantom's renderer is checked against dense point sampling
// (phantom/mr_image_test.cpp), so the formula has an oracle independent of both.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>

namespace arteria {

// With the box's edge vectors e_a and the plane's unit normal n, the widths are
// w_a = |n·e_a| (mm); t is the signed distance (mm) of the box centre past the plane along
// n. The share beyond is the CDF of u = Σ_a U_a·w_a with U_a uniform on [−½, ½]:
// piecewise polynomial of degree (widths kept), by inclusion-exclusion over the corners.
// Widths under 10⁻³ of the total are dropped (a normal along a grid axis): they move the
// share by less than 10⁻³ of the contrast and would make the formula ill-conditioned.
class BoxEdge {
 public:
  explicit BoxEdge(const std::array<double, 3>& widths) {
    const double total = widths[0] + widths[1] + widths[2];
    for (double x : widths)
      if (x > 1e-3 * total) w_[n_++] = x;
    if (n_ == 0) w_[n_++] = std::max(total, 1e-9);
    for (std::size_t a = 0; a < n_; ++a) half_ += 0.5 * w_[a], norm_ *= w_[a] * static_cast<double>(a + 1);
  }

  // Share of the box beyond the plane, in [0, 1]: 0 for t ≤ −Σw/2, 1 for t ≥ Σw/2.
  double operator()(double t) const {
    if (t <= -half_) return 0.0;
    if (t >= half_) return 1.0;
    double sum = 0;
    for (unsigned corner = 0; corner < (1u << n_); ++corner) {
      double x = t + half_;
      int sign = 1;
      for (std::size_t a = 0; a < n_; ++a)
        if (corner & (1u << a)) x -= w_[a], sign = -sign;
      if (x > 0) sum += sign * (n_ == 1 ? x : n_ == 2 ? x * x : x * x * x);
    }
    return std::clamp(sum / norm_, 0.0, 1.0);
  }

  // Half the box's extent along the normal (mm): the response is 0 or 1 beyond it.
  double halfWidth() const { return half_; }

 private:
  std::array<double, 3> w_{};
  std::size_t n_ = 0;
  double half_ = 0, norm_ = 1;  // norm_ = k!·∏w for k widths kept
};

}  // namespace arteria
