// libFuzzer target for the points CSV reader. Any arteria::Error is a correct answer; a
// crash, hang, leak or sanitizer report is a bug.
#include <cstdint>
#include <string_view>

#include "core/detail_mesh_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    arteria::detail::parsePointsCsv(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz-input");
  } catch (const arteria::Error&) {
  }
  return 0;
}
