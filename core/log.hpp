// Logging: spdlog loggers passed around explicitly (no global default is relied on).
// The command-line tools create one that writes to the terminal and to DIR/log.txt.
#pragma once

#include <spdlog/spdlog.h>

#include <filesystem>
#include <memory>

namespace arteria {

using Logger = std::shared_ptr<spdlog::logger>;

// A logger writing to stderr (unless quiet) and, if `file` is not empty, to that file.
Logger makeLogger(const std::string& name, const std::filesystem::path& file = {},
                  bool quiet = false);
// A logger that discards everything (the default for library calls).
Logger nullLogger();

}  // namespace arteria
