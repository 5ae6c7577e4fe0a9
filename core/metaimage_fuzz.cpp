// libFuzzer target for the MetaImage reader: the input is written to a temporary .mha and
// read as an image, or as a series when the reader says it is one. Any arteria::Error is a
// correct answer; a crash, leak or sanitizer report is a bug.
#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "core/error.hpp"
#include "core/image_io.hpp"

// RAM-backed when available: the file is rewritten for every input.
static std::string fuzzDirectory() {
  return access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = fuzzDirectory() + "/arteria-fuzz-metaimage-" + std::to_string(getpid()) + ".mha";
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    arteria::readImage(path);
  } catch (const arteria::InvalidInput&) {
    try {
      arteria::readSeries(path);
    } catch (const arteria::Error&) {
    }
  } catch (const arteria::Error&) {
  }
  return 0;
}
