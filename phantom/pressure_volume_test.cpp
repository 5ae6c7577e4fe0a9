#include "phantom/pressure_volume.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "core/error.hpp"

namespace arteria::phantom {
namespace {

PvEstimateOptions estimateOptions() {
  PvEstimateOptions e;
  e.length_mm = 450;
  e.thickness_mm = 1.0;
  e.poisson = 0.45;
  return e;
}

TEST(PressureVolume, FormulaMatchesHandComputation) {
  // V = 150 mL, dV/dp = 0.3 mL/mmHg, L = 450 mm, h = 1 mm, nu = 0.45.
  const double v = 150e3, dvdp = 0.3e3 / kMPaPerMmHg;
  const double expected = 1.55 * std::pow(v, 1.5) / (std::sqrt(std::numbers::pi * 450) * dvdp);
  EXPECT_NEAR(pvModulus_MPa(150, 0.3, estimateOptions()), expected, 1e-12 * expected);
}

TEST(PressureVolume, NoiseFreeTestRecoversTheModulus) {
  TubeModelOptions m;
  m.regions.E_MPa = 0.8;
  const TubeModel model(m);
  PvTestOptions o;
  o.pressure_noise_mmHg = o.volume_noise_mL = 0;
  const auto samples = simulatePvTest(model, o, 1);
  ASSERT_EQ(samples.size(), 27u);
  EXPECT_DOUBLE_EQ(samples.front().pressure_mmHg, 30.0);
  const PvEstimate e = estimatePvModulus(samples, estimateOptions());
  EXPECT_NEAR(e.E_at_MPa / 0.8, 1.0, 1e-4);
  for (const auto& row : e.table) EXPECT_NEAR(row.E_MPa / 0.8, 1.0, 1e-3) << row.pressure_mmHg;
  EXPECT_LT(e.residual_rms_mL, 1e-4);
}

TEST(PressureVolume, NoisyTestRecoversTheModulusWithinTwoPercent) {
  const TubeModel model{TubeModelOptions{}};
  double worst = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const PvEstimate e = estimatePvModulus(simulatePvTest(model, PvTestOptions{}, seed), estimateOptions());
    worst = std::max(worst, std::abs(e.E_at_MPa - 1.0));
  }
  EXPECT_LT(worst, 0.02);
  EXPECT_GT(worst, 1e-4);  // the noise does reach the estimate
}

TEST(PressureVolume, CsvRoundTripAndErrors) {
  const auto dir = std::filesystem::temp_directory_path() / "arteria_pv_test";
  std::filesystem::create_directories(dir);
  const std::vector<PvSample> in{{30.5, 120.25}, {40, 121.5}};
  writePvCsv(dir / "pv.csv", in);
  const auto out = readPvCsv(dir / "pv.csv");
  ASSERT_EQ(out.size(), 2u);
  EXPECT_DOUBLE_EQ(out[1].volume_mL, 121.5);
  std::ofstream(dir / "bad.csv") << "pressure_mmHg,volume_mL\n30,120\n40,abc\n";
  try {
    readPvCsv(dir / "bad.csv");
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos);
  }
  std::ofstream(dir / "nohead.csv") << "p,v\n30,120\n";
  EXPECT_THROW(readPvCsv(dir / "nohead.csv"), IoError);
  EXPECT_THROW(readPvCsv(dir / "missing.csv"), IoError);
  std::filesystem::remove_all(dir);
}

TEST(PressureVolume, BadOptionsAndDataAreRejected) {
  const TubeModel model{TubeModelOptions{}};
  const auto samples = simulatePvTest(model, PvTestOptions{}, 1);
  auto o = estimateOptions();
  o.at_mmHg = 150;
  EXPECT_THROW(estimatePvModulus(samples, o), InvalidOption);
  o = estimateOptions();
  o.thickness_mm = 0;
  EXPECT_THROW(estimatePvModulus(samples, o), InvalidOption);
  EXPECT_THROW(estimatePvModulus({samples.begin(), samples.begin() + 4}, estimateOptions()),
               InvalidInput);
}

}  // namespace
}  // namespace arteria::phantom
