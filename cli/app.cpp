#include "cli/app.hpp"

#include <sys/resource.h>
#include <tbb/global_control.h>

#include <cstdio>
#include <iostream>

#include "core/atomic_file.hpp"
#include "core/error.hpp"

namespace arteria::cli {

void addCommonOptions(CLI::App& app, CommonOptions& options, bool out_required) {
  auto* out = app.add_option("--out", options.out, "Output directory")->type_name("DIR");
  if (out_required) out->required();
  app.add_flag("--force", options.force, "Write into a non-empty output directory");
  app.add_option("--threads", options.threads, "Worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--quiet", options.quiet, "No progress or log on the terminal");
}

ToolRun::ToolRun(std::string tool, const CommonOptions& options)
    : tool_(std::move(tool)),
      options_(options),
      progress_(stderr, options.quiet),
      start_(std::chrono::steady_clock::now()) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(options_.out, ec)) {
    if (!fs::is_directory(options_.out, ec))
      throw InvalidOption("--out", options_.out.string() + " exists and is not a directory");
    if (!options_.force && !fs::is_empty(options_.out, ec))
      throw InvalidOption("--out", options_.out.string() +
                                       " is not empty (use --force to write into it)");
  }
  fs::create_directories(options_.out, ec);
  if (ec) throw InvalidOption("--out", "cannot create " + options_.out.string() + ": " + ec.message());
  log_ = makeLogger(tool_, options_.out / "log.txt", options_.quiet);
  if (options_.threads > 0)
    threads_ = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                     static_cast<std::size_t>(options_.threads));
  config["tool"] = "arteria-" + tool_;
  config["out"] = options_.out.string();
  config["threads"] = options_.threads;
}

ToolRun::~ToolRun() = default;

void ToolRun::finish() {
  progress_.finish();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  summary["wall_time_s"] = seconds;
  summary["peak_memory_mib"] = peakMemoryMiB();
  writeFileAtomically(file("config.json"), config.dump(2) + "\n");
  writeFileAtomically(file("summary.json"), summary.dump(2) + "\n");
  log_->info("done in {:.2f} s, results in {}", seconds, options_.out.string());
}

int runTool(CLI::App& app, int argc, char** argv, const std::function<void()>& body) {
  const std::string name = app.get_name();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help
    std::fprintf(stderr, "%s: error: %s (see --help)\n", name.c_str(), e.what());
    return 2;
  }
  try {
    body();
    return 0;
  } catch (const Cancelled& e) {
    std::fprintf(stderr, "%s: cancelled\n", name.c_str());
    return 1;
  } catch (const IoError& e) {
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.what());
    return 2;
  } catch (const InvalidInput& e) {
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.what());
    return 2;
  } catch (const InvalidOption& e) {
    std::fprintf(stderr, "%s: error: %s\n", name.c_str(), e.what());
    return 2;
  } catch (const Failed& e) {
    std::fprintf(stderr, "%s: failed: %s\n", name.c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: internal error: %s\n", name.c_str(), e.what());
    return 1;
  }
}

double peakMemoryMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is KiB on Linux
}

}  // namespace arteria::cli
