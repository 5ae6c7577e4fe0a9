// Internals shared by the NIfTI and MetaImage readers/writers (not a public API).
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

#include "core/image_io.hpp"

namespace arteria::image_io_detail {

// What the caller of a reader expects; checked right after the header so that a wrong
// kind of file fails before its voxels are decompressed.
enum class Expect { Image, Series };

// A file's content: one frame for an image, several for a series (same geometry).
struct LoadedImage {
  std::vector<ImageF> frames;
  double first_time_s = 0.0;
  double frame_interval_s = 1.0;
  ImageFileInfo info;
};

// What to write: an image (one frame, is_series false) or a series.
struct FramesToWrite {
  std::vector<const ImageF*> frames;
  double first_time_s = 0.0;
  double frame_interval_s = 1.0;
  bool is_series = false;
  bool displacement_field = false;  // NIfTI: intent VECTOR and dim[0] = 5 even for 1 component
};

LoadedImage readNifti(const std::filesystem::path& path, Expect expect);
LoadedImage readMetaImage(const std::filesystem::path& path, Expect expect);
// `target` names the result (messages, format); bytes go to `tmp` (same suffix).
void writeNifti(const std::filesystem::path& target, const std::filesystem::path& tmp,
                const FramesToWrite& frames, const ImageWriteOptions& options);
// MetaImage .mhd also writes its .raw/.zraw beside the header, atomically as well.
void writeMetaImage(const std::filesystem::path& target, const FramesToWrite& frames,
                    const ImageWriteOptions& options);

std::size_t pixelSize(PixelType type);
const char* pixelTypeName(PixelType type);

// Converts `count` stored values starting at `src` (file byte order; swapped when `swap`)
// to float, out[i * stride] = value * slope + inter (no scaling when slope == 1, inter == 0).
void storedToFloat(PixelType type, const unsigned char* src, std::size_t count, bool swap,
                   double slope, double inter, float* out, std::size_t stride);
// Converts float values src[i * stride] to `type` in native byte order: integers are
// rounded to nearest and clamped to the type's range, NaN becomes 0.
void floatToStored(PixelType type, const float* src, std::size_t count, std::size_t stride,
                   unsigned char* out);

// Geometry checks shared by the writers: throws InvalidInput naming `target`.
void checkWritable(const std::filesystem::path& target, const FramesToWrite& frames);

bool hostIsLittleEndian();

}  // namespace arteria::image_io_detail
