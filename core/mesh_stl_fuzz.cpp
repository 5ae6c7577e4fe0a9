// libFuzzer target for the STL reader: the bytes are parsed in memory, then turned
// into a triangle surface and into a tetrahedral mesh. Any arteria::Error is a correct
// answer; a crash, hang, leak or sanitizer report is a bug.
#include <cstdint>
#include <string_view>

#include "core/detail_mesh_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const std::filesystem::path file = "fuzz-input";
  try {
    arteria::detail::CellSoup soup = arteria::detail::parseStl(bytes, file);
    arteria::detail::CellSoup copy = soup;
    try {
      arteria::detail::toSimplexMesh<3>(std::move(copy), file);
    } catch (const arteria::Error&) {
    }
    arteria::detail::toSimplexMesh<4>(std::move(soup), file);
  } catch (const arteria::Error&) {
  }
  return 0;
}
