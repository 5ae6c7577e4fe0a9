#include "cli/app.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "core/error.hpp"

namespace arteria::cli {
namespace {

namespace fs = std::filesystem;

fs::path freshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("arteria_cli_" + name);
  fs::remove_all(dir);
  return dir;
}

int runWith(std::vector<std::string> args, const std::function<void()>& body) {
  CLI::App app("test tool", "arteria-test");
  CommonOptions common;
  addCommonOptions(app, common, false);
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return runTool(app, static_cast<int>(argv.size()), argv.data(), body);
}

TEST(ToolRun, WritesContractFiles) {
  CommonOptions o;
  o.out = freshDir("contract");
  o.quiet = true;
  {
    ToolRun run("test", o);
    run.config["lambda"] = 0.1;
    run.summary["iterations"] = 3;
    run.finish();
  }
  for (const char* f : {"log.txt", "config.json", "summary.json"})
    EXPECT_TRUE(fs::exists(o.out / f)) << f;
  std::ifstream in(o.out / "summary.json");
  const auto summary = nlohmann::json::parse(in);
  EXPECT_EQ(summary["iterations"], 3);
  EXPECT_TRUE(summary.contains("wall_time_s"));
}

TEST(ToolRun, RefusesNonEmptyDirectoryWithoutForce) {
  CommonOptions o;
  o.out = freshDir("nonempty");
  o.quiet = true;
  fs::create_directories(o.out);
  std::ofstream(o.out / "old.txt") << "x";
  EXPECT_THROW(ToolRun("test", o), InvalidOption);
  o.force = true;
  EXPECT_NO_THROW(ToolRun("test", o));
}

TEST(RunTool, MapsFailuresToExitCodes) {
  EXPECT_EQ(runWith({"arteria-test"}, [] {}), 0);
  EXPECT_EQ(runWith({"arteria-test", "--no-such-option"}, [] {}), 2);
  EXPECT_EQ(runWith({"arteria-test", "--threads", "-3"}, [] {}), 2);
  EXPECT_EQ(runWith({"arteria-test"}, [] { throw IoError("in.nii", "truncated"); }), 2);
  EXPECT_EQ(runWith({"arteria-test"}, [] { throw InvalidInput("m.vtp", "non-manifold"); }), 2);
  EXPECT_EQ(runWith({"arteria-test"}, [] { throw InvalidOption("--lambda", "negative"); }), 2);
  EXPECT_EQ(runWith({"arteria-test"}, [] { throw std::runtime_error("bug"); }), 1);
}

}  // namespace
}  // namespace arteria::cli
