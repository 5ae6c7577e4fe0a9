#include "core/hdf5.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "core/atomic_file.hpp"
#include "core/detail_mesh_test_util.hpp"
#include "core/error.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;

fs::path testDir() { return test::testDir("arteria_hdf5"); }
bool oracle(const std::string& args) { return test::meshOracle(args); }

TEST(H5File, WritesAndReadsEveryTypeWithGroups) {
  const auto dir = testDir();
  const std::vector<double> d = {0.1, -2.5, 1e300, 4, 5, 6};
  const std::vector<float> f = {1.5f, -0.25f};
  const std::vector<std::int32_t> i32 = {-1, 2, 2147483647};
  const std::vector<std::int64_t> i64 = {-(std::int64_t{1} << 60), 3};
  {
    H5File file(dir / "a.h5", H5File::Mode::Create);
    file.write("deep/group/d", {2, 3}, d.data());
    file.write("f", {2}, f.data());
    file.write("deep/i32", {3, 1}, i32.data());
    file.write("i64", {2}, i64.data());
    file.write("empty", {0, 3}, d.data());
    file.setAttribute("spacing_mm", 0.5);
    file.setAttribute("frame", "LPS");
    file.setAttribute("units", "mm", "deep/group/d");
  }
  const H5File file(dir / "a.h5", H5File::Mode::Read);
  EXPECT_TRUE(file.has("deep/group/d"));
  EXPECT_TRUE(file.has("/deep/group"));
  EXPECT_FALSE(file.has("deep/nothing/d"));
  EXPECT_FALSE(file.has("nothing"));
  const auto rd = file.readDouble("deep/group/d");
  EXPECT_EQ(rd.shape, (std::vector<std::size_t>{2, 3}));
  EXPECT_EQ(rd.values, d);
  EXPECT_EQ(file.readDouble("f").values, (std::vector<double>{1.5, -0.25}));
  const auto ri = file.readInt("deep/i32");
  EXPECT_EQ(ri.shape, (std::vector<std::size_t>{3, 1}));
  EXPECT_EQ(ri.values, (std::vector<std::int64_t>{-1, 2, 2147483647}));
  EXPECT_EQ(file.readInt("i64").values, i64);
  EXPECT_EQ(file.readDouble("empty").shape, (std::vector<std::size_t>{0, 3}));
  EXPECT_EQ(file.attributeDouble("spacing_mm"), 0.5);
  EXPECT_EQ(file.attributeString("frame"), "LPS");
  EXPECT_EQ(file.attributeString("units", "deep/group/d"), "mm");
}

TEST(H5File, ReadWriteReplacesDatasetsAndAttributes) {
  const auto dir = testDir();
  const double a[2] = {1, 2}, b[3] = {3, 4, 5};
  { H5File(dir / "a.h5", H5File::Mode::Create).write("x", {2}, a); }
  {
    H5File file(dir / "a.h5", H5File::Mode::ReadWrite);
    file.write("x", {3}, b);
    file.setAttribute("k", 1.0);
    file.setAttribute("k", 2.0);
  }
  H5File file(dir / "a.h5", H5File::Mode::Read);
  EXPECT_EQ(file.readDouble("x").values, (std::vector<double>{3, 4, 5}));
  EXPECT_EQ(file.attributeDouble("k"), 2.0);
  H5File moved(std::move(file));
  EXPECT_TRUE(moved.has("x"));
}

TEST(H5File, SameDataGivesTheSameBytes) {
  const auto dir = testDir();
  const double v[3] = {1, 2, 3};
  auto write = [&](const fs::path& file) {
    H5File f(file, H5File::Mode::Create);
    f.write("a/b/v", {3}, v);
    f.write("w", {1, 3}, v);
    f.setAttribute("note", "same");
  };
  write(dir / "first.h5");
  sleep(1);  // HDF5's object timestamps have one-second resolution
  write(dir / "second.h5");
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_EQ(bytes(dir / "first.h5"), bytes(dir / "second.h5"));
}

TEST(H5File, WorksWithAtomicWriting) {
  const auto dir = testDir();
  const double v[1] = {42};
  writeAtomically(dir / "out.h5", [&](const fs::path& tmp) { H5File(tmp, H5File::Mode::Create).write("v", {1}, v); });
  EXPECT_EQ(H5File(dir / "out.h5", H5File::Mode::Read).readDouble("v").values, std::vector<double>{42});
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(H5File, ErrorsNameTheFile) {
  const auto dir = testDir();
  auto expectError = [](auto&& f, const fs::path& file, const std::string& fragment) {
    try {
      f();
      ADD_FAILURE() << "no IoError";
    } catch (const IoError& e) {
      EXPECT_EQ(e.file(), file);
      EXPECT_NE(e.problem().find(fragment), std::string::npos) << e.what();
    }
  };
  expectError([&] { H5File(dir / "missing.h5", H5File::Mode::Read); }, dir / "missing.h5", "no such file");
  std::ofstream(dir / "empty.h5").close();
  expectError([&] { H5File(dir / "empty.h5", H5File::Mode::Read); }, dir / "empty.h5", "empty");
  std::ofstream(dir / "text.h5") << "definitely not an HDF5 file, only text";
  expectError([&] { H5File(dir / "text.h5", H5File::Mode::Read); }, dir / "text.h5", "not an HDF5 file");
  expectError([&] { H5File(dir / "no_dir" / "x.h5", H5File::Mode::Create); }, dir / "no_dir" / "x.h5", "cannot create");
  const double v[1] = {1};
  { H5File(dir / "ok.h5", H5File::Mode::Create).write("v", {1}, v); }
  const H5File file(dir / "ok.h5", H5File::Mode::Read);
  expectError([&] { file.readDouble("w"); }, dir / "ok.h5", "no dataset 'w'");
  expectError([&] { file.attributeString("none"); }, dir / "ok.h5", "no attribute 'none'");
  H5File writable(dir / "ro.h5", H5File::Mode::Create);
  writable.setAttribute("s", "text");
  expectError([&] { writable.attributeDouble("s"); }, dir / "ro.h5", "not a number");
}

TEST(H5FileOracle, H5pyAgreesBothWays) {
  const auto dir = testDir();
  const std::vector<double> d = {1, 2, 3, 4, 5, 6};
  const std::vector<std::int32_t> i = {7, 8, 9};
  {
    H5File file(dir / "ours.h5", H5File::Mode::Create);
    file.write("g/d", {1, 2, 3}, d.data());
    file.write("i", {3}, i.data());
    file.setAttribute("name", "arteria");
    file.setAttribute("value", 2.5);
  }
  ASSERT_TRUE(oracle("h5 " + (dir / "ours.h5").string() + " " + (dir / "ours.json").string()));
  std::ifstream in(dir / "ours.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["datasets"]["g/d"]["shape"], nlohmann::json::array({1, 2, 3}));
  EXPECT_EQ(j["datasets"]["g/d"]["kind"], "f");
  EXPECT_EQ(j["datasets"]["g/d"]["size"], 8);
  EXPECT_EQ(j["datasets"]["g/d"]["values"].get<std::vector<double>>(), d);
  EXPECT_EQ(j["datasets"]["i"]["kind"], "i");
  EXPECT_EQ(j["datasets"]["i"]["size"], 4);
  EXPECT_EQ(j["attrs"]["name"], "arteria");
  EXPECT_EQ(j["attrs"]["value"], 2.5);

  ASSERT_TRUE(oracle("h5write " + (dir / "theirs.h5").string()));
  const H5File file(dir / "theirs.h5", H5File::Mode::Read);
  const auto u16 = file.readInt("grid/u16");
  EXPECT_EQ(u16.shape, (std::vector<std::size_t>{3, 4}));
  EXPECT_EQ(u16.values[11], 11);
  EXPECT_EQ(file.readDouble("f32").values, (std::vector<double>{1.5, -2.25}));
  const auto scalar = file.readDouble("scalar");
  EXPECT_TRUE(scalar.shape.empty());
  EXPECT_EQ(scalar.values, std::vector<double>{7.0});
  EXPECT_EQ(file.attributeString("label"), "h5py string");
  EXPECT_EQ(file.attributeString("fixed"), "fixed-length");
  EXPECT_EQ(file.attributeDouble("spacing"), 0.75);
  EXPECT_EQ(file.attributeString("units", "grid/u16"), "mm");
}

}  // namespace
}  // namespace arteria
