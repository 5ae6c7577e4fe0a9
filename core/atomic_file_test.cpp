#include "core/atomic_file.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "core/error.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;

fs::path freshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("arteria_atomic_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(AtomicFile, TemporaryKeepsSuffixAndDirectory) {
  const fs::path tmp = temporaryPathFor("/some/dir/warped.nii.gz");
  EXPECT_EQ(tmp.parent_path(), fs::path("/some/dir"));
  const std::string name = tmp.filename().string();
  EXPECT_EQ(name.substr(name.size() - 7), ".nii.gz");
  EXPECT_NE(tmp, temporaryPathFor("/some/dir/warped.nii.gz"));
}

TEST(AtomicFile, WritesAndRenames) {
  const fs::path dir = freshDir("ok");
  writeFileAtomically(dir / "a.txt", "hello");
  EXPECT_EQ(slurp(dir / "a.txt"), "hello");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(AtomicFile, FailedWriteLeavesNothing) {
  const fs::path dir = freshDir("fail");
  writeFileAtomically(dir / "keep.txt", "old");
  EXPECT_THROW(writeAtomically(dir / "keep.txt",
                               [](const fs::path& tmp) {
                                 std::ofstream(tmp) << "half";
                                 throw IoError(tmp, "simulated failure");
                               }),
               IoError);
  // The previous complete file is untouched and no temporary is left behind.
  EXPECT_EQ(slurp(dir / "keep.txt"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(AtomicFile, MissingDirectoryIsAnIoError) {
  try {
    writeFileAtomically("/nonexistent_arteria_dir/x.json", "{}");
    FAIL() << "expected IoError";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("x.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace arteria
