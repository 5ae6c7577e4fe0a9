#include "assimilation/sigma_points.hpp"

#include "core/error.hpp"

#include <gtest/gtest.h>

namespace arteria::assimilation {
namespace {

TEST(SigmaPoints, MomentsAreZeroMeanIdentityCovarianceForEveryType) {
  for (auto type : {SigmaPointType::Simplex, SigmaPointType::Canonical, SigmaPointType::Star}) {
    for (int p = 1; p <= 12; ++p) {
      const SigmaPoints s = makeSigmaPoints(type, p);
      ASSERT_EQ(s.count(), sigmaPointCount(type, p));
      ASSERT_EQ(s.dimension(), p);
      EXPECT_DOUBLE_EQ(s.alpha, 1.0 / s.count());
      const Eigen::VectorXd mean = s.alpha * s.points.rowwise().sum();
      const Eigen::MatrixXd cov = s.alpha * s.points * s.points.transpose();
      EXPECT_LT(mean.cwiseAbs().maxCoeff(), 1e-13) << toString(type) << " p=" << p;
      EXPECT_LT((cov - Eigen::MatrixXd::Identity(p, p)).cwiseAbs().maxCoeff(), 1e-13)
          << toString(type) << " p=" << p;
    }
  }
}

TEST(SigmaPoints, SimplexMatchesMethodTables) {
  const SigmaPoints s2 = makeSigmaPoints(SigmaPointType::Simplex, 2);
  Eigen::MatrixXd expected2(2, 3);
  expected2 << -1.224745, 1.224745, 0, 0.707107, 0.707107, -1.414214;
  EXPECT_LT((s2.points - expected2).cwiseAbs().maxCoeff(), 1e-6);

  const SigmaPoints s3 = makeSigmaPoints(SigmaPointType::Simplex, 3);
  Eigen::MatrixXd expected3(3, 4);
  expected3 << -1.414214, 1.414214, 0, 0,  //
      0.816497, 0.816497, -1.632993, 0,    //
      0.577350, 0.577350, 0.577350, -1.732051;
  EXPECT_LT((s3.points - expected3).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(SigmaPoints, SimplexPointsAreEquidistantFromTheOrigin) {
  // A regular simplex: all points at one radius, and Σ α |I(i)|² = tr Id = p gives it.
  for (int p = 1; p <= 12; ++p) {
    const SigmaPoints s = makeSigmaPoints(SigmaPointType::Simplex, p);
    const double r0 = s.points.col(0).norm();
    for (int i = 1; i < s.count(); ++i) EXPECT_NEAR(s.points.col(i).norm(), r0, 1e-12);
    EXPECT_NEAR(r0 * r0, double(p), 1e-12);
  }
}

TEST(SigmaPoints, StarHasTheOriginAndRejectsNoParameters) {
  const SigmaPoints s = makeSigmaPoints(SigmaPointType::Star, 4);
  EXPECT_EQ(s.count(), 9);
  EXPECT_DOUBLE_EQ(s.points.col(8).norm(), 0.0);
  EXPECT_THROW(makeSigmaPoints(SigmaPointType::Simplex, 0), InvalidOption);
  EXPECT_THROW(parseSigmaPointType("cubature"), InvalidOption);
  EXPECT_EQ(parseSigmaPointType("star"), SigmaPointType::Star);
}

}  // namespace
}  // namespace arteria::assimilation
