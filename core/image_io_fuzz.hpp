// Shared body of the image reader fuzz targets (core/nifti_image_fuzz.cpp,
// core/metaimage_fuzz.cpp): any arteria::Error is a correct answer; a crash, leak or
// sanitizer report is a bug.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "core/error.hpp"
#include "core/image_io.hpp"

namespace arteria::fuzz {

// RAM-backed when available: the file is rewritten for every input.
inline std::string scratchPath(const std::string& stem, const std::string& suffix) {
  const std::string dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return dir + "/arteria-fuzz-" + stem + "-" + std::to_string(getpid()) + suffix;
}

// Writes the input to `path` and reads it as an image, or as a series when the reader
// says it is one.
inline void readImageFile(const std::uint8_t* data, std::size_t size, const std::string& path) {
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    readImage(path);
  } catch (const InvalidInput&) {
    try {
      readSeries(path);
    } catch (const Error&) {
    }
  } catch (const Error&) {
  }
}

}  // namespace arteria::fuzz
