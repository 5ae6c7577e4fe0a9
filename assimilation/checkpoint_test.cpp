#include "assimilation/clamped_bar.hpp"
#include "assimilation/ensemble.hpp"
#include "assimilation/roukf.hpp"
#include "core/atomic_file.hpp"
#include "core/error.hpp"

#include "assimilation/test_support.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

namespace arteria::assimilation {
namespace {

using test_support::sameBits;

namespace fs = std::filesystem;

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / "arteria_assimilation_tests";
  fs::create_directories(dir);
  return dir / name;
}

TEST(Checkpoint, RestartedRunEndsBitIdenticalToUninterruptedOne) {
  const int steps = 120, stop = 53;
  const ModelFactory factory = clampedBarTwinExperiment(ClampedBarParameter::Stiffness, steps);
  RoukfOptions options;
  options.sigma_points = SigmaPointType::Simplex;

  SerialEnsemble e1(factory);
  RoukfFilter whole(factory, e1, options);
  for (int k = 1; k <= steps; ++k) whole.step(k * 0.01);

  const fs::path file = scratch("restart.h5");
  {
    SerialEnsemble e2(factory);
    RoukfFilter first(factory, e2, options);
    for (int k = 1; k <= stop; ++k) first.step(k * 0.01);
    first.writeCheckpoint(file);
  }  // the first process "dies": models, ensemble and filter are gone
  SerialEnsemble e3(factory);
  RoukfFilter resumed(factory, e3, options);
  resumed.readCheckpoint(file);
  EXPECT_EQ(resumed.time(), stop * 0.01);
  EXPECT_EQ(resumed.summary().steps, stop);
  for (int k = stop + 1; k <= steps; ++k) resumed.step(k * 0.01);

  EXPECT_TRUE(sameBits(whole.state(), resumed.state()));
  EXPECT_TRUE(sameBits(whole.reducedBasis(), resumed.reducedBasis()));
  EXPECT_TRUE(sameBits(whole.reducedCovariance(), resumed.reducedCovariance()));
  ASSERT_EQ(whole.history().size(), resumed.history().size());
  for (std::size_t k = 0; k < whole.history().size(); ++k) {
    EXPECT_EQ(whole.history()[k].time, resumed.history()[k].time);
    EXPECT_TRUE(sameBits(whole.history()[k].theta, resumed.history()[k].theta)) << k;
    EXPECT_TRUE(sameBits(whole.history()[k].theta_covariance,
                         resumed.history()[k].theta_covariance)) << k;
    EXPECT_EQ(whole.history()[k].analysed, resumed.history()[k].analysed);
  }
  // The estimate has moved, so the comparison above is not between two untouched priors.
  EXPECT_GT(whole.theta().cwiseAbs().maxCoeff(), 1e-3);
}

TEST(Checkpoint, RefusesAnotherModelOrAMissingFile) {
  const ModelFactory bar = clampedBarTwinExperiment(ClampedBarParameter::Stiffness, 10);
  SerialEnsemble e(bar);
  RoukfFilter filter(bar, e);
  filter.step(0.01);
  const fs::path file = scratch("simplex.h5");
  filter.writeCheckpoint(file);
  EXPECT_FALSE(fs::exists(temporaryPathFor(file)));

  RoukfOptions star;
  star.sigma_points = SigmaPointType::Star;
  RoukfFilter other(bar, e, star);
  EXPECT_THROW(other.readCheckpoint(file), InvalidInput);
  EXPECT_THROW(filter.readCheckpoint(scratch("does_not_exist.h5")), IoError);
  const fs::path text = scratch("not_hdf5.h5");
  std::ofstream(text) << "hello";
  EXPECT_THROW(filter.readCheckpoint(text), IoError);
}

}  // namespace
}  // namespace arteria::assimilation
