// libFuzzer target for the legacy VTK (.vtk) reader (see fuzzMeshParser).
#include "core/detail_mesh_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  arteria::detail::fuzzMeshParser(arteria::detail::parseVtkLegacy, data, size);
  return 0;
}
