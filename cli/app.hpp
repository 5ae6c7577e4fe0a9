// Plumbing shared by the arteria-<stage> tools: the output-directory contract of
// ../shared/CONVENTIONS.md (results, log.txt, config.json, summary.json; refuse a
// non-empty DIR without --force), common options, and the mapping of exceptions to exit
// codes (2: bad input or options, 1: internal failure). Tools stay thin: parse, build the
// library's options, call it, write outputs.
#pragma once

#include <CLI/CLI.hpp>
#include <tbb/global_control.h>
#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/log.hpp"
#include "core/progress.hpp"

namespace arteria::cli {

struct CommonOptions {
  std::filesystem::path out;  // --out DIR
  bool force = false;         // --force: allow a non-empty DIR
  int threads = 0;            // --threads N: 0 = all cores
  bool quiet = false;         // --quiet: no progress, no log on the terminal
};

// Adds --out (required unless `out_required` is false), --force, --threads, --quiet.
void addCommonOptions(CLI::App& app, CommonOptions& options, bool out_required = true);

// One run of a tool writing into an output directory.
class ToolRun {
 public:
  // Creates DIR (refusing a non-empty one unless force), opens DIR/log.txt, limits TBB to
  // `threads`. Throws InvalidOption when DIR is not usable.
  ToolRun(std::string tool, const CommonOptions& options);
  ~ToolRun();

  std::filesystem::path file(const std::string& name) const { return options_.out / name; }
  const Logger& log() const { return log_; }
  ProgressCallback progress() { return progress_.callback(); }
  void endProgress() { progress_.finish(); }

  nlohmann::json config;   // every effective option; written by finish()
  nlohmann::json summary;  // figures of merit; finish() adds timings

  // Writes config.json and summary.json (atomically) with the wall time.
  void finish();

 private:
  std::string tool_;
  CommonOptions options_;
  Logger log_;
  ProgressReporter progress_;
  std::unique_ptr<tbb::global_control> threads_;
  std::chrono::steady_clock::time_point start_;
};

// Runs a tool's main: parses with `app` (CLI11), calls `body`, maps exceptions to exit
// codes and prints one line "arteria-<tool>: error: ..." on failure.
int runTool(CLI::App& app, int argc, char** argv, const std::function<void()>& body);

// Peak resident memory of this process in MiB (from getrusage).
double peakMemoryMiB();

}  // namespace arteria::cli
