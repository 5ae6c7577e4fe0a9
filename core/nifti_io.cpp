// NIfTI-1/NIfTI-2 single-file (.nii, .nii.gz). nifti_clib parses the header and turns the
// qform quaternion into a matrix; we check the header against the file size first (so that
// no hostile header makes nifti_clib or us allocate or read past the data), and read and
// write the voxels ourselves with zlib so that truncation and write errors are detected.
#include <nifti/nifti2_io.h>
#include <tbb/parallel_for.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>

#include "core/error.hpp"
#include "core/image_io_internal.hpp"

namespace arteria::image_io_detail {
namespace {

constexpr double kOrthogonalityTolerance = 1e-4;  // |D^T D - I| for a usable sform
// Deflate cannot expand data by more than ~1032:1, so a .gz of N bytes cannot hold more.
constexpr double kMaxDeflateRatio = 1100.0;

struct GzCloser {
  void operator()(gzFile f) const { gzclose(f); }
};
using GzFile = std::unique_ptr<std::remove_pointer_t<gzFile>, GzCloser>;

struct NiftiFree {
  void operator()(nifti_image* nim) const { nifti_image_free(nim); }
};

void initNiftiLibrary() {
  static const bool once = [] {
    nifti_set_debug_level(0);  // our own IoError messages instead of its stderr chatter
    nifti_set_allow_upper_fext(1);
    return true;
  }();
  (void)once;
}

template <class T>
T rawField(const unsigned char* header, std::size_t offset, bool swap) {
  T v;
  unsigned char b[sizeof(T)];
  std::memcpy(b, header + offset, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  std::memcpy(&v, b, sizeof(T));
  return v;
}

bool isGzipName(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".gz";
}

std::uintmax_t fileSize(const std::filesystem::path& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw IoError(path, "cannot get file size: " + ec.message());
  return size;
}

PixelType pixelTypeOf(const std::filesystem::path& path, int datatype);

// Checks magic, header size, datatype, dimensions and voxel offset from the raw header bytes before
// nifti_clib sees the file. Returns the NIfTI version (1 or 2).
int probeHeader(const std::filesystem::path& path) {
  const std::uintmax_t size = fileSize(path);
  if (size == 0) throw IoError(path, "empty file");
  unsigned char magic2[2] = {0, 0};
  {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw IoError(path, std::string("cannot open: ") + std::strerror(errno));
    const std::size_t n = std::fread(magic2, 1, 2, f);
    std::fclose(f);
    if (n < 2) throw IoError(path, "truncated header (" + std::to_string(n) + " bytes)");
  }
  const bool gz_content = magic2[0] == 0x1f && magic2[1] == 0x8b;
  if (gz_content && !isGzipName(path))
    throw IoError(path, "gzip-compressed data in a file not named .gz (rename it to .nii.gz)");

  GzFile gz(gzopen(path.c_str(), "rb"));
  if (!gz) throw IoError(path, "cannot open for reading");
  unsigned char header[540] = {};
  const int n = gzread(gz.get(), header, sizeof header);
  if (n < 0) throw IoError(path, "corrupt gzip stream in the header");
  if (n < 4) throw IoError(path, "truncated header (" + std::to_string(n) + " bytes)");

  std::int32_t sizeof_hdr = rawField<std::int32_t>(header, 0, false);
  bool swap = false;
  if (sizeof_hdr != 348 && sizeof_hdr != 540) {
    swap = true;
    sizeof_hdr = rawField<std::int32_t>(header, 0, true);
  }
  if (sizeof_hdr != 348 && sizeof_hdr != 540)
    throw IoError(path, "wrong magic: not a NIfTI file (header size field is " +
                            std::to_string(rawField<std::int32_t>(header, 0, false)) +
                            ", expected 348 or 540)");
  if (n < sizeof_hdr)
    throw IoError(path, "truncated header (" + std::to_string(n) + " of " +
                            std::to_string(sizeof_hdr) + " bytes)");
  const int version = sizeof_hdr == 348 ? 1 : 2;
  const char* magic = reinterpret_cast<const char*>(header + (version == 1 ? 344 : 4));
  if (std::memcmp(magic, version == 1 ? "n+1\0" : "n+2\0", 4) != 0) {
    if (std::memcmp(magic, version == 1 ? "ni1\0" : "ni2\0", 4) == 0)
      throw IoError(path, "two-file NIfTI (.hdr/.img pair) is not supported; convert to .nii");
    throw IoError(path, version == 1 ? "wrong magic: no NIfTI-1 signature 'n+1' (ANALYZE 7.5 is not supported)"
                                     : "wrong magic: no NIfTI-2 signature 'n+2'");
  }

  // nifti_clib complains on stderr about unknown types; reject them first with our message.
  pixelTypeOf(path, version == 1 ? rawField<std::int16_t>(header, 70, swap) : rawField<std::int16_t>(header, 12, swap));
  std::int64_t dim[8];
  double vox_offset;
  for (int i = 0; i < 8; ++i)
    dim[i] = version == 1 ? rawField<std::int16_t>(header, 40 + 2 * i, swap)
                          : rawField<std::int64_t>(header, 16 + 8 * i, swap);
  vox_offset = version == 1 ? rawField<float>(header, 108, swap)
                            : static_cast<double>(rawField<std::int64_t>(header, 168, swap));
  if (dim[0] < 1 || dim[0] > 7)
    throw IoError(path, "invalid number of dimensions dim[0] = " + std::to_string(dim[0]));
  for (int i = 1; i <= dim[0]; ++i)
    if (dim[i] < 1)
      throw IoError(path, "invalid size dim[" + std::to_string(i) + "] = " + std::to_string(dim[i]));
  const double capacity = gz_content ? kMaxDeflateRatio * static_cast<double>(size) + 65536.0
                                     : static_cast<double>(size);
  if (!(vox_offset >= 0) || vox_offset > capacity)
    throw IoError(path, "invalid voxel offset " + std::to_string(vox_offset) + " (beyond the end of file)");
  return version;
}

PixelType pixelTypeOf(const std::filesystem::path& path, int datatype) {
  switch (datatype) {
    case DT_UINT8: return PixelType::UInt8;
    case DT_INT8: return PixelType::Int8;
    case DT_UINT16: return PixelType::UInt16;
    case DT_INT16: return PixelType::Int16;
    case DT_UINT32: return PixelType::UInt32;
    case DT_INT32: return PixelType::Int32;
    case DT_UINT64: return PixelType::UInt64;
    case DT_INT64: return PixelType::Int64;
    case DT_FLOAT32: return PixelType::Float32;
    case DT_FLOAT64: return PixelType::Float64;
    default:
      throw IoError(path, std::string("unsupported voxel type ") + nifti_datatype_string(datatype) +
                              " (datatype " + std::to_string(datatype) + ")");
  }
}

int datatypeOf(PixelType type) {
  switch (type) {
    case PixelType::UInt8: return DT_UINT8;
    case PixelType::Int8: return DT_INT8;
    case PixelType::UInt16: return DT_UINT16;
    case PixelType::Int16: return DT_INT16;
    case PixelType::UInt32: return DT_UINT32;
    case PixelType::Int32: return DT_INT32;
    case PixelType::UInt64: return DT_UINT64;
    case PixelType::Int64: return DT_INT64;
    case PixelType::Float32: return DT_FLOAT32;
    case PixelType::Float64: return DT_FLOAT64;
  }
  return DT_FLOAT32;
}

struct Affine {
  Mat3 m = Mat3::Identity();
  Vec3 t = Vec3::Zero();
};

Affine affineOf(const nifti_dmat44& a) {
  Affine r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r.m(i, j) = a.m[i][j];
    r.t(i) = a.m[i][3];
  }
  return r;
}

// Splits m into direction * diag(spacing); false if a column is degenerate or the
// direction is not orthonormal within tolerance (shear).
bool splitAffine(const Affine& a, Vec3* spacing, Mat3* direction) {
  if (!a.m.allFinite() || !a.t.allFinite()) return false;
  for (int c = 0; c < 3; ++c) {
    const double norm = a.m.col(c).norm();
    if (!(norm > 0)) return false;
    (*spacing)(c) = norm;
    direction->col(c) = a.m.col(c) / norm;
  }
  return ((direction->transpose() * *direction) - Mat3::Identity()).cwiseAbs().maxCoeff() <=
         kOrthogonalityTolerance;
}

double spatialUnitToMm(int units) {
  switch (units) {
    case NIFTI_UNITS_METER: return 1000.0;
    case NIFTI_UNITS_MICRON: return 1e-3;
    default: return 1.0;  // mm, or unknown (taken as mm)
  }
}

// Largest distance (mm) between where the two affines put the corners of the grid.
double cornerDeviation(const Affine& a, const Affine& b, const std::array<int, 3>& size) {
  double worst = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3 ijk((corner & 1) ? size[0] - 1 : 0, (corner & 2) ? size[1] - 1 : 0,
                   (corner & 4) ? size[2] - 1 : 0);
    worst = std::max(worst, ((a.m * ijk + a.t) - (b.m * ijk + b.t)).norm());
  }
  return worst;
}

// Picks the geometry by the CONVENTIONS.md rules and converts RAS to LPS.
ImageGeometry geometryOf(const nifti_image& nim, const std::array<int, 3>& size, int dimension,
                         std::vector<std::string>* warnings, const std::filesystem::path& path) {
  ImageGeometry g;
  g.size = size;
  g.dimension = dimension;
  const Affine sform = affineOf(nim.sto_xyz), qform = affineOf(nim.qto_xyz);
  Vec3 spacing;
  Mat3 direction;
  const Affine* chosen = nullptr;
  if (nim.sform_code > 0) {
    if (splitAffine(sform, &spacing, &direction)) {
      chosen = &sform;
    } else {
      warnings->push_back(nim.qform_code > 0 ? "sform is not a rotation times a scaling (shear); using qform"
                                             : "sform is not a rotation times a scaling (shear) and there is "
                                               "no qform; using pixdim");
    }
  }
  if (!chosen && nim.qform_code > 0) {
    if (!splitAffine(qform, &spacing, &direction))
      throw IoError(path, "qform gives a degenerate voxel size or orientation");
    chosen = &qform;
  }
  Affine pixdim;
  if (!chosen) {
    if (nim.sform_code <= 0)
      warnings->push_back("no qform or sform; using pixdim spacing along RAS axes, origin 0");
    for (int a = 0; a < 3; ++a) {
      const double s = std::abs(nim.pixdim[a + 1]);
      pixdim.m(a, a) = (s > 0 && std::isfinite(s)) ? s : 1.0;
    }
    splitAffine(pixdim, &spacing, &direction);
    chosen = &pixdim;
  }
  if (chosen == &sform && nim.qform_code > 0) {
    const double deviation = cornerDeviation(sform, qform, g.size);
    if (deviation > 1e-3 * spacing.minCoeff())
      warnings->push_back("qform and sform disagree (by up to " + std::to_string(deviation) +
                          " mm at the image corners); using sform");
  }
  const double to_mm = spatialUnitToMm(nim.xyz_units);
  const Mat3 ras_to_lps = Vec3(-1, -1, 1).asDiagonal();
  g.spacing = spacing * to_mm;
  g.direction = ras_to_lps * direction;
  g.origin = ras_to_lps * chosen->t * to_mm;
  if (!g.spacing.allFinite() || !g.origin.allFinite())
    throw IoError(path, "non-finite voxel spacing or origin");
  return g;
}

double timeUnitToSeconds(int units, bool* is_time) {
  *is_time = true;
  switch (units) {
    case NIFTI_UNITS_MSEC: return 1e-3;
    case NIFTI_UNITS_USEC: return 1e-6;
    case NIFTI_UNITS_SEC:
    case NIFTI_UNITS_UNKNOWN: return 1.0;
    default: *is_time = false; return 1.0;  // Hz, ppm, rad/s: not a time axis
  }
}

bool checkedMultiply(std::uint64_t a, std::uint64_t b, std::uint64_t* out) {
  return !__builtin_mul_overflow(a, b, out);
}

// Reads exactly `bytes` bytes or throws naming what was missing.
void readExactly(gzFile f, unsigned char* out, std::uint64_t bytes, const std::filesystem::path& path,
                 std::uint64_t expected_total) {
  while (bytes > 0) {
    const unsigned chunk = static_cast<unsigned>(std::min<std::uint64_t>(bytes, 1u << 30));
    const int n = gzread(f, out, chunk);
    if (n < 0) {
      int errnum = 0;
      const char* msg = gzerror(f, &errnum);
      throw IoError(path, std::string("truncated or corrupt gzip data: ") + (msg ? msg : "zlib error"));
    }
    if (n == 0)
      throw IoError(path, "truncated data: the header promises " + std::to_string(expected_total) +
                              " bytes of voxels, the file ends early");
    out += n;
    bytes -= static_cast<std::uint64_t>(n);
  }
}

}  // namespace

LoadedImage readNifti(const std::filesystem::path& path, Expect expect) {
  initNiftiLibrary();
  const int version = probeHeader(path);
  std::unique_ptr<nifti_image, NiftiFree> holder(nifti_image_read(path.c_str(), 0));
  if (!holder) throw IoError(path, "malformed NIfTI header");
  const nifti_image& nim = *holder;

  LoadedImage out;
  ImageFileInfo& info = out.info;
  info.format = version == 1 ? "nifti1" : "nifti2";
  info.pixel_type = pixelTypeOf(path, nim.datatype);
  // Sizes beyond dim[0] are 1 whatever the header holds (nifti_clib leaves some as read).
  std::int64_t extent[8];
  for (int i = 1; i < 8; ++i) {
    extent[i] = i <= nim.dim[0] ? nim.dim[i] : 1;
    if (extent[i] < 1) throw IoError(path, "invalid size dim[" + std::to_string(i) + "] = " + std::to_string(extent[i]));
  }
  if (extent[6] > 1 || extent[7] > 1)
    throw IoError(path, "6-D and 7-D data (dim[6] or dim[7] > 1) are not supported");
  const std::int64_t header_bytes = version == 1 ? 348 : 540;
  if (nim.iname_offset < header_bytes)
    throw IoError(path, "voxel offset " + std::to_string(nim.iname_offset) + " lies inside the header");
  for (int i = 1; i <= 5; ++i)
    if (extent[i] > (1 << 30)) throw IoError(path, "dim[" + std::to_string(i) + "] exceeds 2^30");

  const std::uint64_t nvox = static_cast<std::uint64_t>(extent[1]) * extent[2];  // each < 2^30
  std::uint64_t voxels = 0, values = 0, bytes = 0;
  if (!checkedMultiply(nvox, static_cast<std::uint64_t>(extent[3]), &voxels) ||
      !checkedMultiply(voxels, static_cast<std::uint64_t>(extent[4]), &values) ||
      !checkedMultiply(values, static_cast<std::uint64_t>(extent[5]), &values) ||
      !checkedMultiply(values, pixelSize(info.pixel_type), &bytes) || bytes > (std::uint64_t{1} << 40))
    throw IoError(path, "dimensions are implausibly large (more than 1 TiB of voxels)");

  const std::uintmax_t size = fileSize(path);
  const bool plain = !isGzipName(path);
  if (plain && static_cast<std::uint64_t>(nim.iname_offset) + bytes > size)
    throw IoError(path, "truncated data: the header promises " + std::to_string(bytes) +
                            " bytes of voxels after offset " + std::to_string(nim.iname_offset) +
                            ", the file holds " +
                            std::to_string(size > static_cast<std::uintmax_t>(nim.iname_offset)
                                               ? size - nim.iname_offset : 0));
  if (!plain && static_cast<double>(bytes) > kMaxDeflateRatio * static_cast<double>(size) + 65536.0)
    throw IoError(path, "truncated data: the header promises " + std::to_string(bytes) +
                            " bytes of voxels, more than a " + std::to_string(size) +
                            "-byte gzip file can hold");

  const int frames = static_cast<int>(extent[4]);
  const int components = static_cast<int>(extent[5]);
  if (components > 4096) throw IoError(path, "implausible number of vector components (dim[5])");
  if (frames > 100000) throw IoError(path, "implausible number of frames (dim[4] > 100000)");
  info.spatial_dimension = (extent[3] == 1 && nim.dim[0] != 3) ? 2 : 3;
  info.frames = frames;
  info.components = components;
  if (expect == Expect::Image && frames > 1)
    throw InvalidInput(path.string(), "is a 4D series with " + std::to_string(frames) +
                                          " frames; read it as a series");
  if (expect == Expect::Series && frames <= 1)
    throw InvalidInput(path.string(), "is a 3D image, expected a 4D series");

  double slope = nim.scl_slope, inter = nim.scl_inter;
  if (slope == 0.0 || !std::isfinite(slope)) {  // 0 means "no scaling" (nifti_clib maps NaN to 0)
    slope = 1.0;
    inter = 0.0;
  }
  if (!std::isfinite(inter)) inter = 0.0;
  info.scl_slope = slope;
  info.scl_inter = inter;

  bool is_time = true;
  const double to_s = timeUnitToSeconds(nim.time_units, &is_time);
  if (frames > 1) {
    if (!is_time) info.warnings.push_back("4th axis units are not time; frames taken 1 s apart");
    double dt = is_time ? nim.pixdim[4] * to_s : 1.0;
    if (!(dt > 0) || !std::isfinite(dt)) {
      if (is_time) info.warnings.push_back("pixdim[4] (frame interval) is not positive; frames taken 1 s apart");
      dt = 1.0;
    }
    out.frame_interval_s = dt;
    out.first_time_s = is_time && std::isfinite(nim.toffset) ? nim.toffset * to_s : 0.0;
    info.frame_interval_s = dt;
  }

  const ImageGeometry geometry =
      geometryOf(nim, {static_cast<int>(extent[1]), static_cast<int>(extent[2]), static_cast<int>(extent[3])},
                 info.spatial_dimension, &info.warnings, path);
  out.frames.reserve(static_cast<std::size_t>(frames));
  for (int t = 0; t < frames; ++t) {
    ImageF frame;
    frame.geometry = geometry;
    frame.components = components;
    frame.data.resize(static_cast<std::size_t>(voxels) * static_cast<std::size_t>(components));
    out.frames.push_back(std::move(frame));
  }

  GzFile gz(gzopen(path.c_str(), "rb"));
  if (!gz) throw IoError(path, "cannot open for reading");
  gzbuffer(gz.get(), 1 << 20);
  if (gzseek(gz.get(), static_cast<z_off_t>(nim.iname_offset), SEEK_SET) != nim.iname_offset)
    throw IoError(path, "truncated data: the file ends before the voxel offset");
  const bool swap = nim.byteorder != nifti_short_order() && pixelSize(info.pixel_type) > 1;
  const std::uint64_t block_bytes = voxels * pixelSize(info.pixel_type);
  std::vector<unsigned char> block(static_cast<std::size_t>(block_bytes));
  // On disk the component index is slowest (x, y, z, t, c); in memory it is fastest.
  for (int c = 0; c < components; ++c) {
    for (int t = 0; t < frames; ++t) {
      readExactly(gz.get(), block.data(), block_bytes, path, bytes);
      storedToFloat(info.pixel_type, block.data(), static_cast<std::size_t>(voxels), swap, slope,
                    inter, out.frames[t].data.data() + c, static_cast<std::size_t>(components));
    }
  }
  // ITK >= 5.4 stores NIFTI_INTENT_DISPVECT vectors in RAS and flips them to LPS on read
  // (NiftiImageIO::m_ConvertRASDisplacementVectors, Modules/IO/NIFTI/src/itkNiftiImageIO.cxx);
  // NIFTI_INTENT_VECTOR vectors (what ITK and we write) are LPS already.
  if (nim.intent_code == NIFTI_INTENT_DISPVECT && components == 3) {
    for (ImageF& f : out.frames)
      for (std::size_t v = 0; v < f.data.size(); v += 3) {
        f.data[v] = -f.data[v];
        f.data[v + 1] = -f.data[v + 1];
      }
  }
  return out;
}

namespace {

// Fills a NIfTI-1 or NIfTI-2 header (same field names, different widths).
template <class Header>
void fillHeader(Header& h, const FramesToWrite& frames, const ImageWriteOptions& options) {
  std::memset(&h, 0, sizeof h);
  h.sizeof_hdr = sizeof h;
  h.vox_offset = sizeof h + 4;  // header, then the 4-byte extension flag
  if constexpr (sizeof h == 348) {
    std::memcpy(h.magic, "n+1\0", 4);
  } else {
    std::memcpy(h.magic, "n+2\0\r\n\032\n", 8);
  }
  const ImageF& f0 = *frames.frames.front();
  const ImageGeometry& g = f0.geometry;
  const int nt = static_cast<int>(frames.frames.size());
  const int nc = f0.components;
  using Dim = std::remove_reference_t<decltype(h.dim[0])>;
  using Real = std::remove_reference_t<decltype(h.pixdim[0])>;
  for (auto& d : h.dim) d = 1;
  for (auto& p : h.pixdim) p = 1;
  h.dim[1] = static_cast<Dim>(g.size[0]);
  h.dim[2] = static_cast<Dim>(g.size[1]);
  h.dim[3] = static_cast<Dim>(g.size[2]);
  if (nc > 1 || frames.displacement_field) {
    // ITK's vector layout: 5-D with components in dim[5] and dim[4] = frames (1 for an image).
    h.dim[0] = 5;
    h.dim[4] = static_cast<Dim>(nt);
    h.dim[5] = static_cast<Dim>(nc);
    h.intent_code = NIFTI_INTENT_VECTOR;
  } else if (frames.is_series) {
    h.dim[0] = 4;
    h.dim[4] = static_cast<Dim>(nt);
  } else {
    h.dim[0] = g.dimension == 2 ? 2 : 3;
  }
  h.datatype = static_cast<decltype(h.datatype)>(datatypeOf(options.pixel_type));
  h.bitpix = static_cast<decltype(h.bitpix)>(8 * pixelSize(options.pixel_type));

  // RAS affine: diag(-1,-1,1) * [direction * diag(spacing) | origin].
  const Mat3 lps_to_ras = Vec3(-1, -1, 1).asDiagonal();
  const Mat3 m = lps_to_ras * g.direction * g.spacing.asDiagonal();
  const Vec3 t = lps_to_ras * g.origin;
  nifti_dmat44 a{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) a.m[i][j] = m(i, j);
    a.m[i][3] = t(i);
  }
  a.m[3][3] = 1;
  double qb, qc, qd, qx, qy, qz, dx, dy, dz, qfac;
  nifti_dmat44_to_quatern(a, &qb, &qc, &qd, &qx, &qy, &qz, &dx, &dy, &dz, &qfac);
  h.quatern_b = static_cast<Real>(qb);
  h.quatern_c = static_cast<Real>(qc);
  h.quatern_d = static_cast<Real>(qd);
  h.qoffset_x = static_cast<Real>(qx);
  h.qoffset_y = static_cast<Real>(qy);
  h.qoffset_z = static_cast<Real>(qz);
  h.pixdim[0] = static_cast<Real>(qfac);
  for (int i = 0; i < 3; ++i) h.pixdim[i + 1] = static_cast<Real>(g.spacing[i]);
  for (int j = 0; j < 4; ++j) {
    h.srow_x[j] = static_cast<Real>(a.m[0][j]);
    h.srow_y[j] = static_cast<Real>(a.m[1][j]);
    h.srow_z[j] = static_cast<Real>(a.m[2][j]);
  }
  h.qform_code = static_cast<decltype(h.qform_code)>(options.nifti_xform_code);
  h.sform_code = static_cast<decltype(h.sform_code)>(options.nifti_xform_code);
  if (frames.is_series) {
    h.pixdim[4] = static_cast<Real>(frames.frame_interval_s);
    h.toffset = static_cast<Real>(frames.first_time_s);
  }
  h.xyzt_units = static_cast<decltype(h.xyzt_units)>(NIFTI_UNITS_MM | NIFTI_UNITS_SEC);
  h.scl_slope = 1;
  h.scl_inter = 0;
  std::snprintf(h.descrip, sizeof h.descrip, "arteria");
}

// Compresses `size` bytes into one complete gzip member (zlib writes no time stamp).
std::vector<unsigned char> gzipMember(const unsigned char* data, std::size_t size, int level,
                                      int strategy, const std::filesystem::path& target) {
  z_stream z{};
  if (deflateInit2(&z, level, Z_DEFLATED, 15 + 16, 8, strategy) != Z_OK)
    throw IoError(target, "zlib initialisation failed");
  std::vector<unsigned char> out(deflateBound(&z, static_cast<uLong>(size)) + 32);
  z.next_in = const_cast<unsigned char*>(data);
  z.avail_in = static_cast<uInt>(size);
  z.next_out = out.data();
  z.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  if (rc != Z_STREAM_END) throw IoError(target, "zlib compression failed");
  return out;
}

// One member of float voxels. Deflate's string matching (zlib's default strategy, which
// is most of its time) finds almost nothing in float data, whose low mantissa bits are
// noise: on arteria-register's 128³ outputs (displacement, warped, offset, gain; 48 MB)
// run-length matching only (Z_RLE) was 3-4x faster than level 1 and 0.5-1% smaller than
// even level 9. Repeated multi-byte values (a float mask, constant regions) are what RLE
// cannot match; data that RLE at least halves are therefore deflated with the default
// strategy as well, and the smaller member is kept (never larger than before).
std::vector<unsigned char> gzipFloatMember(const unsigned char* data, std::size_t size,
                                           int level, const std::filesystem::path& target) {
  std::vector<unsigned char> rle = gzipMember(data, size, level, Z_RLE, target);
  if (2 * rle.size() > size) return rle;
  std::vector<unsigned char> lz = gzipMember(data, size, level, Z_DEFAULT_STRATEGY, target);
  return lz.size() <= rle.size() ? lz : rle;
}

// Plain or gzip output with checked writes. Gzip output is a sequence of gzip members of
// kMemberBytes uncompressed bytes each, compressed in parallel: gzip readers (zlib's gzread
// as in nifti_clib and ITK, Python's gzip in nibabel, gunzip) concatenate members, and the
// bytes do not depend on the number of threads because the member boundaries are fixed.
class Sink {
 public:
  static constexpr std::size_t kMemberBytes = std::size_t{4} << 20;
  static constexpr std::size_t kBatchMembers = 16;

  Sink(const std::filesystem::path& tmp, const std::filesystem::path& target, bool gz, int level,
       bool float_voxels)
      : target_(target), gz_(gz), float_voxels_(float_voxels), level_(level) {
    file_ = std::fopen(tmp.c_str(), "wb");
    if (!file_) throw IoError(target, std::string("cannot open for writing: ") + std::strerror(errno));
  }
  ~Sink() {
    if (file_) std::fclose(file_);
  }
  void write(const void* data, std::size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    if (!gz_) return put(p, bytes);
    pending_.insert(pending_.end(), p, p + bytes);
    if (pending_.size() >= kMemberBytes * kBatchMembers) compressPending(false);
  }
  void close() {
    if (gz_) compressPending(true);
    const bool ok = std::fclose(file_) == 0;
    file_ = nullptr;
    if (!ok) throw IoError(target_, "write failed while closing (disk full?)");
  }

 private:
  void put(const unsigned char* p, std::size_t bytes) {
    if (std::fwrite(p, 1, bytes, file_) != bytes) throw IoError(target_, "write failed (disk full?)");
  }
  // Compresses the whole members in pending_ (and, at the end, the partial last one).
  void compressPending(bool final) {
    const std::size_t members = final ? (pending_.size() + kMemberBytes - 1) / kMemberBytes
                                      : pending_.size() / kMemberBytes;
    std::vector<std::vector<unsigned char>> packed(std::max<std::size_t>(members, final ? 1 : 0));
    tbb::parallel_for(std::size_t{0}, packed.size(), [&](std::size_t m) {
      const std::size_t begin = m * kMemberBytes;
      const std::size_t size = std::min(kMemberBytes, pending_.size() - std::min(begin, pending_.size()));
      const unsigned char* data = pending_.data() + begin;
      packed[m] = float_voxels_ ? gzipFloatMember(data, size, level_, target_)
                                : gzipMember(data, size, level_, Z_DEFAULT_STRATEGY, target_);
    });
    for (const auto& member : packed) put(member.data(), member.size());
    pending_.erase(pending_.begin(),
                   pending_.begin() + static_cast<std::ptrdiff_t>(std::min(pending_.size(), members * kMemberBytes)));
  }

  std::filesystem::path target_;
  bool gz_, float_voxels_;
  int level_;
  std::FILE* file_ = nullptr;
  std::vector<unsigned char> pending_;
};

}  // namespace

void writeNifti(const std::filesystem::path& target, const std::filesystem::path& tmp,
                const FramesToWrite& frames, const ImageWriteOptions& options) {
  const ImageF& f0 = *frames.frames.front();
  const int nc = f0.components;
  int version = options.nifti_version;
  for (int a = 0; a < 3; ++a)
    if (f0.geometry.size[a] > 32767) version = 2;
  if (frames.frames.size() > 32767 || nc > 32767) version = 2;

  if (!hostIsLittleEndian()) throw IoError(target, "big-endian hosts are not supported");
  const bool float_voxels =
      options.pixel_type == PixelType::Float32 || options.pixel_type == PixelType::Float64;
  Sink sink(tmp, target, isGzipName(target), options.compression_level, float_voxels);
  auto emit = [&](auto header) {
    fillHeader(header, frames, options);
    sink.write(&header, sizeof header);
  };
  if (version == 1) {
    emit(nifti_1_header{});
  } else {
    emit(nifti_2_header{});
  }
  const char extension_flag[4] = {0, 0, 0, 0};  // no extensions
  sink.write(extension_flag, 4);

  const std::size_t voxels = f0.geometry.voxelCount();
  std::vector<unsigned char> block(voxels * pixelSize(options.pixel_type));
  for (int c = 0; c < nc; ++c) {
    for (const ImageF* frame : frames.frames) {
      floatToStored(options.pixel_type, frame->data.data() + c, voxels, static_cast<std::size_t>(nc),
                    block.data());
      sink.write(block.data(), block.size());
    }
  }
  sink.close();
}

}  // namespace arteria::image_io_detail
