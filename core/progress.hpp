// Progress reporting and cancellation for long algorithms. Algorithms take a
// `ProgressCallback` (possibly empty) and call it with a fraction in [0, 1]; returning
// false asks them to stop, which they do by throwing arteria::Cancelled.
#pragma once

#include <chrono>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>

namespace arteria {

using ProgressCallback = std::function<bool(double fraction, std::string_view stage)>;

// Calls `cb` if set; throws Cancelled when it returns false.
void reportProgress(const ProgressCallback& cb, double fraction, std::string_view stage);

// A progress reporter for the command-line tools: a redrawn bar when `stream` is a
// terminal, otherwise plain lines at most every `line_interval` (and at each new stage).
class ProgressReporter {
 public:
  explicit ProgressReporter(std::FILE* stream = stderr, bool quiet = false,
                            std::chrono::milliseconds line_interval = std::chrono::seconds(5));
  ~ProgressReporter();
  ProgressReporter(const ProgressReporter&) = delete;
  ProgressReporter& operator=(const ProgressReporter&) = delete;

  bool update(double fraction, std::string_view stage);
  // A callback bound to this reporter, to hand to algorithms.
  ProgressCallback callback();
  // Ends the current bar line (if any).
  void finish();

 private:
  std::FILE* stream_;
  bool quiet_;
  bool tty_;
  std::chrono::milliseconds line_interval_;
  std::chrono::steady_clock::time_point last_;
  std::string stage_;
  int last_percent_ = -1;
  bool open_line_ = false;
  std::mutex mutex_;
};

}  // namespace arteria
