// libFuzzer target for the MetaImage reader: the input becomes a temporary .mha.
#include "core/image_io_fuzz.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = arteria::fuzz::scratchPath("metaimage", ".mha");
  arteria::fuzz::readImageFile(data, size, path);
  return 0;
}
