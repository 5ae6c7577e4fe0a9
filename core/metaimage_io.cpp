// MetaImage (.mha: header and data in one file; .mhd: header with ElementDataFile naming a
// .raw or .zraw beside it). Physical space is LPS already (as in ITK), so no axis flip.
// TransformMatrix lists the direction of index axis 0, then axis 1, ... (ITK MetaImageIO
// fills transformMatrix[i * n + j] = GetDirection(i)[j]).
#include <Eigen/Geometry>
#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>

#include "core/atomic_file.hpp"
#include "core/error.hpp"
#include "core/image_io_internal.hpp"

namespace arteria::image_io_detail {
namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 16;

struct ElementTypeName {
  const char* name;
  PixelType type;
};
// MetaIO's MET_LONG/MET_ULONG are 4 bytes (MET_ValueTypeSize), MET_LONG_LONG 8.
constexpr ElementTypeName kElementTypes[] = {
    {"MET_UCHAR", PixelType::UInt8},      {"MET_CHAR", PixelType::Int8},
    {"MET_USHORT", PixelType::UInt16},    {"MET_SHORT", PixelType::Int16},
    {"MET_UINT", PixelType::UInt32},      {"MET_INT", PixelType::Int32},
    {"MET_ULONG", PixelType::UInt32},     {"MET_LONG", PixelType::Int32},
    {"MET_ULONG_LONG", PixelType::UInt64}, {"MET_LONG_LONG", PixelType::Int64},
    {"MET_FLOAT", PixelType::Float32},    {"MET_DOUBLE", PixelType::Float64},
};

const char* elementTypeName(PixelType type) {
  switch (type) {
    case PixelType::UInt32: return "MET_UINT";
    case PixelType::Int32: return "MET_INT";
    default:
      for (const auto& e : kElementTypes)
        if (e.type == type) return e.name;
  }
  return "MET_FLOAT";
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

bool isTrue(const std::string& v) {
  std::string l = v;
  std::transform(l.begin(), l.end(), l.begin(), [](unsigned char c) { return std::tolower(c); });
  return l == "true" || l == "1" || l == "yes";
}

struct Header {
  std::map<std::string, std::string> fields;
  std::size_t data_offset = 0;  // .mha LOCAL: bytes from the start of the file
};

// Reads "Key = Value" lines up to and including ElementDataFile (always the last key).
Header readHeader(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(path, "cannot open for reading");
  Header h;
  std::string line;
  std::size_t consumed = 0;
  while (true) {
    if (!std::getline(in, line)) {
      if (consumed == 0 && line.empty()) throw IoError(path, "empty file");
      throw IoError(path, "truncated header: no ElementDataFile line");
    }
    consumed += line.size() + (in.eof() ? 0 : 1);
    if (consumed > kMaxHeaderBytes) throw IoError(path, "wrong magic: not a MetaImage header (no ElementDataFile in the first 64 KiB)");
    const auto eq = line.find('=');
    const std::string key = trim(line.substr(0, eq));
    const std::string value = eq == std::string::npos ? std::string() : trim(line.substr(eq + 1));
    if (in.eof() && key != "ElementDataFile") throw IoError(path, "truncated header: no ElementDataFile line");
    if (eq == std::string::npos) {
      if (key.empty()) continue;
      throw IoError(path, "wrong magic: not a MetaImage header (line without '=')");
    }
    if (h.fields.empty() && key != "ObjectType" && key != "NDims" && key != "Comment")
      throw IoError(path, "wrong magic: not a MetaImage header (first key '" + key.substr(0, 40) + "')");
    h.fields[key] = value;
    if (key == "ElementDataFile") break;
  }
  h.data_offset = consumed;
  return h;
}

std::vector<double> numbers(const std::filesystem::path& path, const Header& h, const std::string& key) {
  std::vector<double> out;
  const auto it = h.fields.find(key);
  if (it == h.fields.end()) return out;
  std::istringstream s(it->second);
  std::string token;
  while (s >> token) {
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0' || !std::isfinite(v))
      throw IoError(path, key + ": '" + token.substr(0, 40) + "' is not a finite number");
    out.push_back(v);
  }
  return out;
}

const std::string* field(const Header& h, std::initializer_list<const char*> keys) {
  for (const char* k : keys) {
    const auto it = h.fields.find(k);
    if (it != h.fields.end()) return &it->second;
  }
  return nullptr;
}

std::vector<unsigned char> readBytes(const std::filesystem::path& path, std::uint64_t offset,
                                     std::uint64_t max_bytes, bool exact) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw IoError(path, "cannot open data file: " + ec.message());
  if (offset > size) throw IoError(path, "truncated data: the file ends before the data");
  const std::uint64_t available = size - offset;
  if (exact && available < max_bytes)
    throw IoError(path, "truncated data: expected " + std::to_string(max_bytes) + " bytes of voxels, the file holds " +
                            std::to_string(available));
  std::vector<unsigned char> bytes(static_cast<std::size_t>(std::min(available, max_bytes)));
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(offset));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!in) throw IoError(path, "read error");
  return bytes;
}

// zlib streams take at most 4 GiB per call; feed both buffers in 1 GiB pieces.
void refill(z_stream& z, const unsigned char* in, std::size_t in_size, std::size_t* in_pos,
            unsigned char* out, std::size_t out_size, std::size_t* out_pos) {
  constexpr std::size_t kPiece = std::size_t{1} << 30;
  if (z.avail_in == 0 && *in_pos < in_size) {
    const std::size_t c = std::min(in_size - *in_pos, kPiece);
    z.next_in = const_cast<unsigned char*>(in) + *in_pos;
    z.avail_in = static_cast<uInt>(c);
    *in_pos += c;
  }
  if (z.avail_out == 0 && *out_pos < out_size) {
    const std::size_t c = std::min(out_size - *out_pos, kPiece);
    z.next_out = out + *out_pos;
    z.avail_out = static_cast<uInt>(c);
    *out_pos += c;
  }
}

std::vector<unsigned char> inflateAll(const std::filesystem::path& path,
                                      const std::vector<unsigned char>& in, std::uint64_t expected) {
  std::vector<unsigned char> out(static_cast<std::size_t>(expected));
  z_stream z{};
  if (inflateInit2(&z, 15 + 32) != Z_OK) throw IoError(path, "zlib initialisation failed");  // zlib or gzip
  std::size_t in_pos = 0, out_pos = 0;
  std::string problem;
  for (;;) {
    refill(z, in.data(), in.size(), &in_pos, out.data(), out.size(), &out_pos);
    const int rc = inflate(&z, Z_NO_FLUSH);
    if (rc == Z_OK) continue;
    if (rc == Z_STREAM_END) {
      if (z.total_out != expected)
        problem = "truncated compressed data (" + std::to_string(z.total_out) + " of " +
                  std::to_string(expected) + " bytes)";
    } else if (rc == Z_BUF_ERROR && z.avail_out == 0 && out_pos == out.size()) {
      problem = "compressed data hold more than the " + std::to_string(expected) +
                " bytes DimSize and ElementType promise (dimension mismatch)";
    } else if (rc == Z_BUF_ERROR && z.avail_in == 0 && in_pos == in.size()) {
      problem = "truncated compressed data (" + std::to_string(z.total_out) + " of " +
                std::to_string(expected) + " bytes)";
    } else {
      problem = std::string("corrupt compressed data: ") + (z.msg ? z.msg : "zlib error");
    }
    break;
  }
  inflateEnd(&z);
  if (!problem.empty()) throw IoError(path, problem);
  return out;
}

std::vector<unsigned char> deflateAll(const std::filesystem::path& target, const unsigned char* data,
                                      std::size_t size, int level) {
  z_stream z{};
  if (deflateInit(&z, level) != Z_OK) throw IoError(target, "zlib initialisation failed");
  std::vector<unsigned char> out(deflateBound(&z, static_cast<uLong>(size)) + 64);
  std::size_t in_pos = 0, out_pos = 0;
  for (;;) {
    refill(z, data, size, &in_pos, out.data(), out.size(), &out_pos);
    const int rc = deflate(&z, in_pos == size ? Z_FINISH : Z_NO_FLUSH);
    if (rc == Z_STREAM_END) break;
    if (rc != Z_OK && rc != Z_BUF_ERROR) {
      deflateEnd(&z);
      throw IoError(target, "zlib compression failed");
    }
  }
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

}  // namespace

LoadedImage readMetaImage(const std::filesystem::path& path, Expect expect) {
  const Header h = readHeader(path);
  LoadedImage out;
  ImageFileInfo& info = out.info;
  info.format = "metaimage";

  if (const auto* type = field(h, {"ObjectType"}); type && *type != "Image")
    throw IoError(path, "ObjectType is '" + type->substr(0, 40) + "', expected Image");
  const std::vector<double> ndims = numbers(path, h, "NDims");
  if (ndims.size() != 1 || ndims[0] < 2 || ndims[0] > 4 || ndims[0] != std::floor(ndims[0]))
    throw IoError(path, "NDims must be 2, 3 or 4");
  const int n = static_cast<int>(ndims[0]);
  const std::vector<double> dims = numbers(path, h, "DimSize");
  if (static_cast<int>(dims.size()) != n)
    throw IoError(path, "DimSize has " + std::to_string(dims.size()) + " values for NDims " + std::to_string(n) +
                            " (dimension mismatch)");
  std::uint64_t values = 1;
  for (double d : dims) {
    if (d < 1 || d > (1 << 30) || d != std::floor(d)) throw IoError(path, "DimSize values must be positive integers");
    if (__builtin_mul_overflow(values, static_cast<std::uint64_t>(d), &values))
      throw IoError(path, "DimSize is implausibly large");
  }
  const auto* type_name = field(h, {"ElementType"});
  if (!type_name) throw IoError(path, "no ElementType");
  bool known = false;
  for (const auto& e : kElementTypes)
    if (*type_name == e.name) {
      info.pixel_type = e.type;
      known = true;
    }
  if (!known) throw IoError(path, "unsupported voxel type " + type_name->substr(0, 40));
  int channels = 1;
  if (const auto c = numbers(path, h, "ElementNumberOfChannels"); !c.empty()) {
    if (c.size() != 1 || c[0] < 1 || c[0] > 4096 || c[0] != std::floor(c[0]))
      throw IoError(path, "ElementNumberOfChannels must be a positive integer");
    channels = static_cast<int>(c[0]);
  }
  std::uint64_t bytes = 0;
  if (__builtin_mul_overflow(values, static_cast<std::uint64_t>(channels) * pixelSize(info.pixel_type), &bytes) ||
      bytes > (std::uint64_t{1} << 40))
    throw IoError(path, "dimensions are implausibly large (more than 1 TiB of voxels)");
  if (const auto* binary = field(h, {"BinaryData"}); binary && !isTrue(*binary))
    throw IoError(path, "ASCII MetaImage data (BinaryData = False) are not supported");
  bool msb = false;
  if (const auto* order = field(h, {"BinaryDataByteOrderMSB", "ElementByteOrderMSB"})) msb = isTrue(*order);
  const bool swap = msb == hostIsLittleEndian();
  const bool compressed = [&] {
    const auto* c = field(h, {"CompressedData"});
    return c && isTrue(*c);
  }();

  // Geometry: spatial part from the first min(n, 3) axes, 4th axis is time.
  const int ns = std::min(n, 3);
  std::vector<double> spacing = numbers(path, h, "ElementSpacing");
  if (spacing.empty()) spacing = numbers(path, h, "ElementSize");
  if (spacing.empty()) spacing.assign(n, 1.0);
  std::vector<double> offset = numbers(path, h, "Offset");
  if (offset.empty()) offset = numbers(path, h, "Origin");
  if (offset.empty()) offset = numbers(path, h, "Position");
  if (offset.empty()) offset.assign(n, 0.0);
  std::vector<double> matrix = numbers(path, h, "TransformMatrix");
  if (matrix.empty()) matrix = numbers(path, h, "Rotation");
  if (matrix.empty()) matrix = numbers(path, h, "Orientation");
  if (matrix.empty()) {
    matrix.assign(static_cast<std::size_t>(n * n), 0.0);
    for (int i = 0; i < n; ++i) matrix[static_cast<std::size_t>(i * n + i)] = 1.0;
  }
  if (static_cast<int>(spacing.size()) != n || static_cast<int>(offset.size()) != n ||
      static_cast<int>(matrix.size()) != n * n)
    throw IoError(path, "ElementSpacing, Offset or TransformMatrix does not match NDims " + std::to_string(n) +
                            " (dimension mismatch)");
  ImageGeometry g;
  g.dimension = n == 2 ? 2 : 3;
  for (int a = 0; a < ns; ++a) {
    g.size[a] = static_cast<int>(dims[a]);
    g.spacing[a] = spacing[a];
    g.origin[a] = offset[a];
    for (int r = 0; r < ns; ++r) g.direction(r, a) = matrix[static_cast<std::size_t>(a * n + r)];
  }
  if (n == 2) g.direction.col(2) = g.direction.col(0).cross(g.direction.col(1));
  if (!(g.spacing.minCoeff() > 0)) throw IoError(path, "ElementSpacing must be positive");
  if ((g.direction.transpose() * g.direction - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-4)
    throw IoError(path, "TransformMatrix is not orthonormal");
  const int frames = n == 4 ? static_cast<int>(dims[3]) : 1;
  if (frames > 100000) throw IoError(path, "implausible number of frames (DimSize[3] > 100000)");
  info.spatial_dimension = g.dimension;
  info.frames = frames;
  info.components = channels;
  if (n == 4) {
    out.first_time_s = offset[3];
    out.frame_interval_s = spacing[3] > 0 ? spacing[3] : 1.0;
    if (!(spacing[3] > 0)) info.warnings.push_back("4th axis spacing is not positive; frames taken 1 s apart");
    info.frame_interval_s = out.frame_interval_s;
  }
  if (expect == Expect::Image && frames > 1)
    throw InvalidInput(path.string(), "is a 4D series with " + std::to_string(frames) + " frames; read it as a series");
  if (expect == Expect::Series && frames <= 1)
    throw InvalidInput(path.string(), "is a 3D image, expected a 4D series");

  // Locate the data.
  const std::string& data_file = h.fields.at("ElementDataFile");
  std::filesystem::path data_path = path;
  std::uint64_t data_offset = h.data_offset;
  if (data_file != "LOCAL" && data_file != "Local" && data_file != "local") {
    if (data_file == "LIST" || data_file.find('%') != std::string::npos || data_file.find(' ') != std::string::npos)
      throw IoError(path, "multi-file MetaImage data (ElementDataFile = " + data_file.substr(0, 40) +
                              ") are not supported");
    data_path = path.parent_path() / data_file;
    data_offset = 0;
    if (const auto hs = numbers(path, h, "HeaderSize"); !hs.empty() && hs[0] > 0)
      data_offset = static_cast<std::uint64_t>(hs[0]);
    std::error_code ec;
    if (!std::filesystem::is_regular_file(data_path, ec))
      throw IoError(path, "data file " + data_path.string() + " does not exist");
  }
  std::vector<unsigned char> raw;
  if (compressed) {
    std::uint64_t csize = std::numeric_limits<std::uint64_t>::max();
    if (const auto cs = numbers(path, h, "CompressedDataSize"); !cs.empty() && cs[0] > 0)
      csize = static_cast<std::uint64_t>(cs[0]);
    std::vector<unsigned char> packed = readBytes(data_path, data_offset, csize, false);
    // Deflate cannot expand data by more than ~1032:1: refuse before allocating for a lie.
    if (static_cast<double>(bytes) > 1100.0 * static_cast<double>(packed.size()) + 65536.0)
      throw IoError(path, "truncated compressed data: " + std::to_string(packed.size()) +
                              " bytes cannot hold the " + std::to_string(bytes) + " bytes DimSize promises");
    raw = inflateAll(data_path, packed, bytes);
  } else {
    raw = readBytes(data_path, data_offset, bytes, true);
  }

  const std::size_t per_frame = static_cast<std::size_t>(bytes / static_cast<std::uint64_t>(frames));
  for (int t = 0; t < frames; ++t) {
    ImageF frame;
    frame.geometry = g;
    frame.components = channels;
    frame.data.resize(g.voxelCount() * static_cast<std::size_t>(channels));
    storedToFloat(info.pixel_type, raw.data() + per_frame * static_cast<std::size_t>(t), frame.data.size(),
                  swap, 1.0, 0.0, frame.data.data(), 1);
    out.frames.push_back(std::move(frame));
  }
  return out;
}

void writeMetaImage(const std::filesystem::path& target, const FramesToWrite& frames,
                    const ImageWriteOptions& options) {
  if (!hostIsLittleEndian()) throw IoError(target, "big-endian hosts are not supported");
  const ImageF& f0 = *frames.frames.front();
  const ImageGeometry& g = f0.geometry;
  // NDims 2 only holds an in-plane direction; a 2D slice placed obliquely in 3D space is
  // written as a one-slice 3D image so that its position survives (it reads back as 3D).
  const bool in_plane = g.direction(2, 0) == 0 && g.direction(2, 1) == 0 && g.direction(0, 2) == 0 &&
                        g.direction(1, 2) == 0 && g.direction(2, 2) == 1 && g.origin[2] == 0 &&
                        g.spacing[2] == 1;
  const int n = frames.is_series ? 4 : (g.dimension == 2 && in_plane ? 2 : 3);
  const int ns = std::min(n, 3);

  const std::size_t frame_values = f0.data.size();
  const std::size_t value_bytes = pixelSize(options.pixel_type);
  std::vector<unsigned char> raw(frame_values * value_bytes * frames.frames.size());
  for (std::size_t t = 0; t < frames.frames.size(); ++t)
    floatToStored(options.pixel_type, frames.frames[t]->data.data(), frame_values, 1,
                  raw.data() + t * frame_values * value_bytes);
  if (options.compress) raw = deflateAll(target, raw.data(), raw.size(), options.compression_level);

  auto axisValues = [&](auto spatial, double time) {
    std::string s;
    for (int a = 0; a < ns; ++a) s += fmt::format("{}{}", a ? " " : "", spatial(a));
    if (n == 4) s += fmt::format(" {}", time);
    return s;
  };
  std::string matrix;
  for (int a = 0; a < n; ++a)
    for (int r = 0; r < n; ++r) {
      const double v = (a < 3 && r < 3) ? g.direction(r, a) : (a == r ? 1.0 : 0.0);
      matrix += fmt::format("{}{}", matrix.empty() ? "" : " ", v);
    }
  std::string header = "ObjectType = Image\n";
  header += fmt::format("NDims = {}\n", n);
  header += "BinaryData = True\nBinaryDataByteOrderMSB = False\n";
  header += fmt::format("CompressedData = {}\n", options.compress ? "True" : "False");
  if (options.compress) header += fmt::format("CompressedDataSize = {}\n", raw.size());
  header += "TransformMatrix = " + matrix + "\n";
  header += "Offset = " + axisValues([&](int a) { return g.origin[a]; }, frames.first_time_s) + "\n";
  header += "ElementSpacing = " + axisValues([&](int a) { return g.spacing[a]; }, frames.frame_interval_s) + "\n";
  header += "DimSize = " +
            axisValues([&](int a) { return g.size[a]; }, static_cast<double>(frames.frames.size())) + "\n";
  if (f0.components > 1) header += fmt::format("ElementNumberOfChannels = {}\n", f0.components);
  header += fmt::format("ElementType = {}\n", elementTypeName(options.pixel_type));

  std::string ext = target.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  const std::string_view raw_view(reinterpret_cast<const char*>(raw.data()), raw.size());
  if (ext == ".mha") {
    header += "ElementDataFile = LOCAL\n";
    writeAtomically(target, [&](const std::filesystem::path& tmp) {
      std::ofstream out(tmp, std::ios::binary);
      if (!out) throw IoError(target, "cannot open for writing");
      out.write(header.data(), static_cast<std::streamsize>(header.size()));
      out.write(raw_view.data(), static_cast<std::streamsize>(raw_view.size()));
      out.close();
      if (!out) throw IoError(target, "write failed (disk full?)");
    });
  } else {
    // Data first, header last: a header on disk means its data are complete.
    std::filesystem::path data_path = target;
    data_path.replace_extension(options.compress ? ".zraw" : ".raw");
    header += "ElementDataFile = " + data_path.filename().string() + "\n";
    writeFileAtomically(data_path, raw_view);
    writeFileAtomically(target, header);
  }
}

}  // namespace arteria::image_io_detail
