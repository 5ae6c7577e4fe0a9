// libFuzzer target for the PLY reader (see fuzzMeshParser).
#include "core/detail_mesh_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  arteria::detail::fuzzMeshParser(arteria::detail::parsePly, data, size);
  return 0;
}
