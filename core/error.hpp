// Typed exceptions of arteria. Library code never exits; it throws one of these and the
// command-line tools map them to exit codes (2 for bad input, 1 for internal failures).
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>

namespace arteria {

// Base of every arteria exception; what() is one line meant for the user.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A file that cannot be opened, read or written, or whose content is malformed
// (truncated, wrong magic, unsupported voxel type...). what() = "<file>: <problem>".
class IoError : public Error {
 public:
  IoError(const std::filesystem::path& file, const std::string& problem)
      : Error(file.string() + ": " + problem), file_(file), problem_(problem) {}
  const std::filesystem::path& file() const { return file_; }
  const std::string& problem() const { return problem_; }

 private:
  std::filesystem::path file_;
  std::string problem_;
};

// Data that is well-formed but unusable for the requested operation (dimension mismatch,
// NaN voxels, a non-manifold mesh, a 3D image where a series is expected...).
// `subject` names the file or object, e.g. "flo.nii.gz" or "mesh 'wall.vtp'".
class InvalidInput : public Error {
 public:
  InvalidInput(const std::string& subject, const std::string& problem)
      : Error(subject.empty() ? problem : subject + ": " + problem) {}
};

// An option value outside its valid range, or an unknown configuration key.
class InvalidOption : public Error {
 public:
  InvalidOption(const std::string& option, const std::string& problem)
      : Error("option " + option + ": " + problem) {}
};

// Usable input on which the method did not succeed (a registration that mapped everything
// out of its floating image): no result is written. Tools exit 1, as for internal
// failures, but say it is a failure on these data, not a bug.
class Failed : public Error {
 public:
  Failed(const std::string& step, const std::string& problem) : Error(step + ": " + problem) {}
};

// The user (or a progress callback) asked an algorithm to stop.
class Cancelled : public Error {
 public:
  Cancelled() : Error("cancelled") {}
};

}  // namespace arteria
