#include "fsi/pressure_table.hpp"

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace arteria::fsi {
namespace {

PressureTable twoProbes() {
  PressureTable t;
  t.time_s = {0.0, 1.0};
  t.probe_mm = {Vec3(0, 0, 20), Vec3(0, 0, -20)};  // deliberately not in axial order
  t.pressure_mmHg.resize(2, 2);
  t.pressure_mmHg << 10, 30,   // t = 0: 10 at z = 20, 30 at z = −20
      20, 60;                  // t = 1
  return t;
}

TEST(PressureTable, BilinearInAxisAndTime) {
  const auto t = twoProbes();
  EXPECT_EQ(t.validate(), "");
  const Vec3 o = Vec3::Zero(), z = Vec3::UnitZ();
  const auto mid = t.axialWeights(0.0, o, z);
  EXPECT_DOUBLE_EQ(t.at(0.0, mid), 20.0);
  EXPECT_DOUBLE_EQ(t.at(1.0, mid), 40.0);
  EXPECT_DOUBLE_EQ(t.at(0.5, mid), 30.0);
  // Clamped beyond the probes and the time span.
  EXPECT_DOUBLE_EQ(t.at(2.0, t.axialWeights(100.0, o, z)), 20.0);
  EXPECT_DOUBLE_EQ(t.at(-1.0, t.axialWeights(-100.0, o, z)), 30.0);
  // Quarter way from z = −20 to z = 20 at t = 0.
  EXPECT_DOUBLE_EQ(t.at(0.0, t.axialWeights(-10.0, o, z)), 25.0);
}

TEST(PressureTable, ValidateCatchesBadTables) {
  auto t = twoProbes();
  t.time_s = {0.0, 0.0};
  EXPECT_NE(t.validate(), "");
  t = twoProbes();
  t.pressure_mmHg(1, 1) = std::nan("");
  EXPECT_NE(t.validate(), "");
  t = twoProbes();
  t.probe_mm.pop_back();
  EXPECT_NE(t.validate(), "");
}

}  // namespace
}  // namespace arteria::fsi

// The file format of arteria-phantom, read back: values at the probes match the phantom's
// own closed-form pressure.
#include <fstream>

#include "phantom/phantom.hpp"

namespace arteria::fsi {
namespace {

TEST(PressureTable, ReadsWhatThePhantomWrites) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "arteria_pressure_table";
  fs::create_directories(dir);
  const phantom::TubeModel model(phantom::TubeModelOptions{});
  const phantom::ProbeOptions probes;
  const std::vector<double> frames = {0.0, 0.1, 0.2, 0.3};
  std::ofstream(dir / "pressure.csv") << phantom::pressureCsv(model, probes, frames);
  std::ofstream(dir / "probes.csv") << phantom::probesCsv(model, probes);
  const auto table = readPressureCsv(dir / "pressure.csv", dir / "probes.csv");
  const auto s = phantom::probePositions_mm(model, probes);
  ASSERT_EQ(table.probe_mm.size(), s.size());
  const Vec3 axis_point = model.centreline(0.0), axis_dir = model.tangent(0.0);
  for (std::size_t p = 0; p < s.size(); ++p) {
    EXPECT_LT((table.probe_mm[p] - model.centreline(s[p])).norm(), 1e-3);
    const auto where = table.axialWeights(s[p], axis_point, axis_dir);
    for (double t : {0.05, 0.17, 0.29})
      EXPECT_NEAR(table.at(t, where), model.pressure_mmHg(s[p], t), 0.05) << p << " " << t;
  }
  std::ofstream(dir / "bad.csv") << "time_s,p_mmHg@s=1.000mm\n0.0,abc\n";
  EXPECT_THROW(readPressureCsv(dir / "bad.csv", dir / "probes.csv"), IoError);
  EXPECT_THROW(readPressureCsv(dir / "missing.csv", dir / "probes.csv"), IoError);
}

}  // namespace
}  // namespace arteria::fsi
