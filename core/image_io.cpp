#include "core/image_io.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/image_io_internal.hpp"

namespace arteria {
namespace image_io_detail {

bool hostIsLittleEndian() { return std::endian::native == std::endian::little; }

std::size_t pixelSize(PixelType type) {
  switch (type) {
    case PixelType::UInt8:
    case PixelType::Int8: return 1;
    case PixelType::UInt16:
    case PixelType::Int16: return 2;
    case PixelType::UInt32:
    case PixelType::Int32:
    case PixelType::Float32: return 4;
    case PixelType::UInt64:
    case PixelType::Int64:
    case PixelType::Float64: return 8;
  }
  return 0;
}

const char* pixelTypeName(PixelType type) {
  switch (type) {
    case PixelType::UInt8: return "uint8";
    case PixelType::Int8: return "int8";
    case PixelType::UInt16: return "uint16";
    case PixelType::Int16: return "int16";
    case PixelType::UInt32: return "uint32";
    case PixelType::Int32: return "int32";
    case PixelType::UInt64: return "uint64";
    case PixelType::Int64: return "int64";
    case PixelType::Float32: return "float32";
    case PixelType::Float64: return "float64";
  }
  return "?";
}

namespace {

template <class T>
T loadValue(const unsigned char* p, bool swap) {
  unsigned char bytes[sizeof(T)];
  std::memcpy(bytes, p, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  T v;
  std::memcpy(&v, bytes, sizeof(T));
  return v;
}

template <class T>
void convertFrom(const unsigned char* src, std::size_t count, bool swap, double slope,
                 double inter, float* out, std::size_t stride) {
  const bool scaled = slope != 1.0 || inter != 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    const T v = loadValue<T>(src + i * sizeof(T), swap);
    out[i * stride] = scaled ? static_cast<float>(static_cast<double>(v) * slope + inter)
                             : static_cast<float>(v);
  }
}

template <class T>
T toStored(float value) {
  if constexpr (std::is_floating_point_v<T>) {
    return static_cast<T>(value);
  } else {
    if (std::isnan(value)) return T{0};
    const double v = std::round(static_cast<double>(value));
    // Compare in double against limits that are exactly representable (2^63 for int64).
    const double lo = static_cast<double>(std::numeric_limits<T>::min());
    const double hi_excl = std::ldexp(1.0, std::numeric_limits<T>::digits);
    if (v <= lo) return std::numeric_limits<T>::min();
    if (v >= hi_excl) return std::numeric_limits<T>::max();
    return static_cast<T>(v);
  }
}

template <class T>
void convertTo(const float* src, std::size_t count, std::size_t stride, unsigned char* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const T v = toStored<T>(src[i * stride]);
    std::memcpy(out + i * sizeof(T), &v, sizeof(T));
  }
}

template <class F>
void dispatch(PixelType type, F&& f) {
  switch (type) {
    case PixelType::UInt8: return f(std::uint8_t{});
    case PixelType::Int8: return f(std::int8_t{});
    case PixelType::UInt16: return f(std::uint16_t{});
    case PixelType::Int16: return f(std::int16_t{});
    case PixelType::UInt32: return f(std::uint32_t{});
    case PixelType::Int32: return f(std::int32_t{});
    case PixelType::UInt64: return f(std::uint64_t{});
    case PixelType::Int64: return f(std::int64_t{});
    case PixelType::Float32: return f(float{});
    case PixelType::Float64: return f(double{});
  }
}

}  // namespace

void storedToFloat(PixelType type, const unsigned char* src, std::size_t count, bool swap,
                   double slope, double inter, float* out, std::size_t stride) {
  dispatch(type, [&](auto tag) {
    convertFrom<decltype(tag)>(src, count, swap, slope, inter, out, stride);
  });
}

void floatToStored(PixelType type, const float* src, std::size_t count, std::size_t stride,
                   unsigned char* out) {
  dispatch(type, [&](auto tag) { convertTo<decltype(tag)>(src, count, stride, out); });
}

void checkWritable(const std::filesystem::path& target, const FramesToWrite& frames) {
  const std::string name = target.string();
  if (frames.frames.empty()) throw InvalidInput(name, "nothing to write (no frames)");
  const ImageF& first = *frames.frames.front();
  const ImageGeometry& g = first.geometry;
  if (first.components < 1) throw InvalidInput(name, "image has no components");
  for (int a = 0; a < 3; ++a) {
    if (g.size[a] < 1) throw InvalidInput(name, "image size must be positive");
    if (!(g.spacing[a] > 0) || !std::isfinite(g.spacing[a]))
      throw InvalidInput(name, "voxel spacing must be positive and finite");
  }
  if (!g.origin.allFinite() || !g.direction.allFinite())
    throw InvalidInput(name, "origin or direction is not finite");
  if ((g.direction.transpose() * g.direction - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-4)
    throw InvalidInput(name, "direction matrix is not orthonormal");
  for (const ImageF* f : frames.frames) {
    if (f->data.size() != f->geometry.voxelCount() * static_cast<std::size_t>(f->components))
      throw InvalidInput(name, "voxel buffer size does not match the image size");
    if (f->components != first.components || f->geometry.size != g.size ||
        !(f->geometry.origin - g.origin).isZero(1e-6) ||
        !(f->geometry.spacing - g.spacing).isZero(1e-9) ||
        !(f->geometry.direction - g.direction).isZero(1e-9))
      throw InvalidInput(name, "series frames differ in size, components or geometry");
  }
  if (frames.is_series && !(frames.frame_interval_s > 0))
    throw InvalidInput(name, "frame times must increase");
}

}  // namespace image_io_detail

using namespace image_io_detail;

namespace {

enum class Format { Nifti, MetaImage };

std::string lowerName(const std::filesystem::path& path) {
  std::string s = path.filename().string();
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

Format formatOf(const std::filesystem::path& path) {
  const std::string name = lowerName(path);
  if (endsWith(name, ".nii") || endsWith(name, ".nii.gz")) return Format::Nifti;
  if (endsWith(name, ".mha") || endsWith(name, ".mhd")) return Format::MetaImage;
  throw IoError(path, "unknown image format (expected .nii, .nii.gz, .mha or .mhd)");
}

LoadedImage load(const std::filesystem::path& path, Expect expect) {
  const Format format = formatOf(path);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw IoError(path, std::filesystem::exists(path, ec) ? "not a regular file" : "no such file");
  }
  LoadedImage loaded = format == Format::Nifti ? readNifti(path, expect) : readMetaImage(path, expect);
  std::size_t non_finite = 0, total = 0;
  for (const ImageF& f : loaded.frames) {
    total += f.data.size();
    for (float v : f.data) non_finite += !std::isfinite(v);
  }
  if (non_finite == total && total > 0) {
    loaded.info.warnings.push_back("all " + std::to_string(total) + " voxel values are NaN or infinite");
  } else if (non_finite > 0) {
    loaded.info.warnings.push_back(std::to_string(non_finite) + " of " + std::to_string(total) +
                                   " voxel values are NaN or infinite");
  }
  return loaded;
}

// Frame times must be uniform: both formats store one start time and one interval.
void frameTiming(const std::filesystem::path& path, const ImageSeries& series, double* t0,
                 double* dt) {
  const std::string name = path.string();
  if (series.frames.size() < 2) throw InvalidInput(name, "a series needs at least 2 frames");
  if (series.time_s.size() != series.frames.size())
    throw InvalidInput(name, "series has " + std::to_string(series.frames.size()) + " frames but " +
                                 std::to_string(series.time_s.size()) + " frame times");
  *t0 = series.time_s[0];
  *dt = (series.time_s.back() - series.time_s[0]) / static_cast<double>(series.time_s.size() - 1);
  if (!std::isfinite(*t0) || !(*dt > 0)) throw InvalidInput(name, "frame times must increase");
  for (std::size_t t = 0; t < series.time_s.size(); ++t) {
    const double expected = *t0 + *dt * static_cast<double>(t);
    if (std::abs(series.time_s[t] - expected) > 1e-6 * *dt + 1e-9)
      throw InvalidInput(name, "frame times are not uniformly spaced (the file stores one interval)");
  }
}

void write(const std::filesystem::path& path, const FramesToWrite& frames,
           const ImageWriteOptions& options) {
  const Format format = formatOf(path);
  if (options.compression_level < 1 || options.compression_level > 9)
    throw InvalidOption("compression_level", "must be 1..9");
  if (options.nifti_version != 1 && options.nifti_version != 2)
    throw InvalidOption("nifti_version", "must be 1 or 2");
  if (options.nifti_xform_code != 1 && options.nifti_xform_code != 2)
    throw InvalidOption("nifti_xform_code", "must be 1 (scanner) or 2 (aligned)");
  checkWritable(path, frames);
  if (format == Format::Nifti) {
    writeAtomically(path, [&](const std::filesystem::path& tmp) { writeNifti(path, tmp, frames, options); });
  } else {
    writeMetaImage(path, frames, options);
  }
}

}  // namespace

ImageF readImage(const std::filesystem::path& path, ImageFileInfo* info) {
  LoadedImage loaded = load(path, Expect::Image);
  if (info) *info = std::move(loaded.info);
  return std::move(loaded.frames.front());
}

ImageSeries readSeries(const std::filesystem::path& path, ImageFileInfo* info) {
  LoadedImage loaded = load(path, Expect::Series);
  ImageSeries series;
  for (std::size_t t = 0; t < loaded.frames.size(); ++t)
    series.time_s.push_back(loaded.first_time_s + loaded.frame_interval_s * static_cast<double>(t));
  series.frames = std::move(loaded.frames);
  if (info) *info = std::move(loaded.info);
  return series;
}

void writeImage(const std::filesystem::path& path, const ImageF& image,
                const ImageWriteOptions& options) {
  FramesToWrite frames;
  frames.frames = {&image};
  write(path, frames, options);
}

void writeSeries(const std::filesystem::path& path, const ImageSeries& series,
                 const ImageWriteOptions& options) {
  FramesToWrite frames;
  frameTiming(path, series, &frames.first_time_s, &frames.frame_interval_s);
  for (const ImageF& f : series.frames) frames.frames.push_back(&f);
  frames.is_series = true;
  write(path, frames, options);
}

void writeDisplacementField(const std::filesystem::path& path, const ImageF& field) {
  if (field.components != 3)
    throw InvalidInput(path.string(), "a displacement field needs 3 components, the image has " +
                                          std::to_string(field.components));
  FramesToWrite frames;
  frames.frames = {&field};
  frames.displacement_field = true;
  ImageWriteOptions options;
  options.pixel_type = PixelType::Float32;
  write(path, frames, options);
}

ImageF readDisplacementField(const std::filesystem::path& path) {
  ImageFileInfo info;
  ImageF field = readImage(path, &info);
  if (field.components != 3)
    throw InvalidInput(path.string(), "a displacement field needs 3 vector components, the file has " +
                                          std::to_string(field.components));
  return field;
}

void requireFiniteVoxels(const ImageF& image, const std::filesystem::path& source) {
  const std::size_t total = image.data.size();
  const auto bad = static_cast<std::size_t>(
      std::count_if(image.data.begin(), image.data.end(), [](float v) { return !std::isfinite(v); }));
  if (bad == 0) return;
  const std::size_t nan = static_cast<std::size_t>(
      std::count_if(image.data.begin(), image.data.end(), [](float v) { return std::isnan(v); }));
  if (nan == total) throw InvalidInput(source.string(), "all " + std::to_string(total) + " voxels are NaN");
  throw InvalidInput(source.string(), std::to_string(bad) + " of " + std::to_string(total) +
                                          " voxel values are NaN or infinite");
}

LabelImage toLabels(const ImageF& image) {
  LabelImage labels;
  labels.geometry = image.geometry;
  labels.components = image.components;
  labels.data.resize(image.data.size());
  std::transform(image.data.begin(), image.data.end(), labels.data.begin(),
                 [](float v) { return static_cast<std::uint8_t>(v != 0.0f && !std::isnan(v)); });
  return labels;
}

ImageF toFloat(const LabelImage& labels) {
  ImageF image;
  image.geometry = labels.geometry;
  image.components = labels.components;
  image.data.assign(labels.data.begin(), labels.data.end());
  return image;
}

}  // namespace arteria
