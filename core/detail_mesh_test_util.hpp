// Internal to the mesh and HDF5 tests: scratch folders and the python oracle.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace arteria::test {

// An empty folder for the running test, unique per process.
inline std::filesystem::path testDir(const std::string& group) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) /
                                    (group + "_" + std::to_string(getpid())) /
                                    (std::string(info->test_suite_name()) + "." + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// Runs tests/oracles/mesh_oracle.py with the system python (numpy, meshio, h5py).
inline bool meshOracle(const std::string& args) {
  const std::string cmd =
      std::string(ARTERIA_SYSTEM_PYTHON) + " " + ARTERIA_SOURCE_DIR + "/tests/oracles/mesh_oracle.py " + args;
  return std::system(cmd.c_str()) == 0;
}

}  // namespace arteria::test
