// libFuzzer target for the NIfTI reader: the input becomes a temporary .nii, or .nii.gz
// when it starts with the gzip magic.
#include "core/image_io_fuzz.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string plain = arteria::fuzz::scratchPath("nifti", ".nii");
  static const std::string gz = arteria::fuzz::scratchPath("nifti", ".nii.gz");
  const bool is_gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  arteria::fuzz::readImageFile(data, size, is_gz ? gz : plain);
  return 0;
}
