// Reading and writing images: NIfTI-1/NIfTI-2 (.nii, .nii.gz) and MetaImage (.mha, .mhd
// with raw or zlib-compressed data). Format is chosen from the file name. Geometry follows
// ../shared/CONVENTIONS.md: LPS mm in memory, NIfTI's RAS converted with diag(-1,-1,1);
// sform if sform_code > 0 and orthogonal, else qform, else pixdim; scl_slope/scl_inter
// applied on read. Voxels are converted to float on read. Writers are atomic (temporary
// name, then rename). Errors: IoError naming the file and the problem.
//
// Details a caller may need:
// - "Orthogonal" sform: its 3x3 part is a rotation (or reflection) times a diagonal scaling
//   within 1e-4; a sheared sform falls back to the qform (with a warning). With neither
//   code set, pixdim gives the spacing along the RAS axes and the origin is 0 (as ITK does).
// - xyzt_units: metres and microns are converted to mm, ms and us to s; unknown units are
//   taken as mm and s. The 4th axis is time: time_s[t] = toffset + t * pixdim[4].
// - The header is checked against the file before any voxel is read: empty, truncated
//   (header or data, plain or gzip), wrong magic, two-file .hdr/.img, impossible
//   dimensions, unsupported voxel types (complex, RGB, float128, bit) give IoError.
// - Every NIfTI file written has qform = sform (same code), xyzt_units mm + s, vox_offset
//   352 (NIfTI-1) or 544 (NIfTI-2) and no extensions; .nii.gz bytes are deterministic
//   (zlib's gzip header carries no time stamp).
// - MetaImage is LPS already (no flip). TransformMatrix lists the direction of index axis 0,
//   then 1, then 2, as ITK writes it. A 2D image is written with NDims 2 only when its
//   direction is in-plane (origin z 0, spacing z 1); otherwise as a one-slice 3D image.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "core/image.hpp"

namespace arteria {

enum class PixelType { UInt8, Int8, UInt16, Int16, UInt32, Int32, UInt64, Int64, Float32, Float64 };

// What a file held before conversion to float.
struct ImageFileInfo {
  std::string format;               // "nifti1", "nifti2", "metaimage"
  PixelType pixel_type = PixelType::Float32;
  int spatial_dimension = 3;        // 2 or 3
  int frames = 1;                   // 4th axis length (time)
  int components = 1;               // vector components (NIfTI dim[5])
  double scl_slope = 1.0, scl_inter = 0.0;
  double frame_interval_s = 0.0;    // 4th axis spacing converted to seconds
  std::vector<std::string> warnings;  // e.g. qform and sform disagree
};

// A 2D or 3D image (scalar, or vector with dim[5] components). A 4D file with more than
// one frame is an error ("is a 4D series; read it as a series").
ImageF readImage(const std::filesystem::path& path, ImageFileInfo* info = nullptr);

// A 4D series (3D + time). A file without a 4th axis of length > 1 is an error
// ("is a 3D image, expected a 4D series").
ImageSeries readSeries(const std::filesystem::path& path, ImageFileInfo* info = nullptr);

struct ImageWriteOptions {
  PixelType pixel_type = PixelType::Float32;  // values rounded and clamped for integer types
  bool compress = true;                       // MetaImage: zlib (NIfTI: by .gz suffix)
  // zlib level for .nii.gz and compressed MetaImage: 1 (fast) .. 9 (small). 1, as nibabel:
  // on a 256×256×128×20 int16 series level 6 (zlib's and ITK's default) made the file only
  // 2% smaller for 3× the write time (bench/image_io.sh). Float .nii.gz are deflated with
  // run-length matching only, unless that fails to halve them (core/nifti_io.cpp).
  int compression_level = 1;
  // 1 or 2. NIfTI-1 switches to NIfTI-2 by itself when a size exceeds 32767.
  int nifti_version = 1;
  // sform_code = qform_code on write: 1 NIFTI_XFORM_SCANNER_ANAT or 2 NIFTI_XFORM_ALIGNED_ANAT.
  int nifti_xform_code = 1;
};

void writeImage(const std::filesystem::path& path, const ImageF& image,
                const ImageWriteOptions& options = {});
void writeSeries(const std::filesystem::path& path, const ImageSeries& series,
                 const ImageWriteOptions& options = {});

// Displacement fields: 3-component LPS mm vectors on `field`'s grid, written as the ITK
// convention expects (NIfTI 5-D, dim[4] = 1, dim[5] = 3, intent NIFTI_INTENT_VECTOR,
// components LPS, not flipped to RAS). Always float32. `.mha`/`.mhd` paths give a
// 3-channel MetaImage instead. Reading accepts any 3-component image; a file with intent
// NIFTI_INTENT_DISPVECT holds RAS vectors and has x and y negated to LPS, as ITK >= 5.4
// does (readImage does the same for such files).
void writeDisplacementField(const std::filesystem::path& path, const ImageF& field);
ImageF readDisplacementField(const std::filesystem::path& path);

// readImage/readSeries accept NaN and infinite voxels (NIfTI uses NaN for "no data"; a
// warning in ImageFileInfo::warnings counts them). Tools that cannot use such voxels call
// this: it throws InvalidInput naming `source`, e.g. "all 4096 voxels are NaN" or
// "12 of 4096 voxels are NaN or infinite".
void requireFiniteVoxels(const ImageF& image, const std::filesystem::path& source);

LabelImage toLabels(const ImageF& image);  // value != 0 → 1 (NaN, "no data", → 0)
ImageF toFloat(const LabelImage& labels);

}  // namespace arteria
