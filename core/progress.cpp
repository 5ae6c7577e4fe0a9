#include "core/progress.hpp"

#include <unistd.h>

#include <algorithm>

#include "core/error.hpp"

namespace arteria {

void reportProgress(const ProgressCallback& cb, double fraction, std::string_view stage) {
  if (cb && !cb(std::clamp(fraction, 0.0, 1.0), stage)) throw Cancelled();
}

ProgressReporter::ProgressReporter(std::FILE* stream, bool quiet,
                                   std::chrono::milliseconds line_interval)
    : stream_(stream),
      quiet_(quiet),
      tty_(stream && isatty(fileno(stream))),
      line_interval_(line_interval),
      last_(std::chrono::steady_clock::now() - line_interval) {}

ProgressReporter::~ProgressReporter() { finish(); }

bool ProgressReporter::update(double fraction, std::string_view stage) {
  if (quiet_ || !stream_) return true;
  std::lock_guard lock(mutex_);
  const int percent = static_cast<int>(std::clamp(fraction, 0.0, 1.0) * 100.0);
  const auto now = std::chrono::steady_clock::now();
  const bool new_stage = stage != stage_;
  if (tty_) {
    if (percent == last_percent_ && !new_stage) return true;
    if (new_stage && open_line_) std::fputc('\n', stream_);
    constexpr int width = 30;
    const int filled = percent * width / 100;
    std::fprintf(stream_, "\r%-24.24s [%s%s] %3d%%", std::string(stage).c_str(),
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(),
                 percent);
    std::fflush(stream_);
    open_line_ = true;
  } else {
    if (!new_stage && now - last_ < line_interval_ && percent < 100) return true;
    if (percent == last_percent_ && !new_stage) return true;
    std::fprintf(stream_, "progress: %s %d%%\n", std::string(stage).c_str(), percent);
    std::fflush(stream_);
    last_ = now;
  }
  stage_ = stage;
  last_percent_ = percent;
  return true;
}

ProgressCallback ProgressReporter::callback() {
  return [this](double f, std::string_view s) { return update(f, s); };
}

void ProgressReporter::finish() {
  std::lock_guard lock(mutex_);
  if (open_line_ && stream_) std::fputc('\n', stream_);
  open_line_ = false;
}

}  // namespace arteria
