// Internal to the mesh readers and writers (core/mesh_io.cpp, vtk_xml.cpp, vtk_legacy.cpp,
// stl.cpp, ply.cpp) and their fuzz targets. Not a public API.
//
// Every reader parses bytes held in memory into a CellSoup (the cells as the file has them,
// any VTK cell type), and toSimplexMesh<N> turns that into a triangle or tetrahedral mesh
// with the selection rules documented in core/mesh_io.hpp. `file` is only used in messages.
#pragma once

#include <cctype>
#include <bit>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "core/error.hpp"
#include "core/mesh.hpp"

namespace arteria::detail {

namespace fs = std::filesystem;

// VTK cell type numbers (vtkCellType.h) used here.
enum VtkCellType : std::uint8_t {
  kVtkVertex = 1,
  kVtkPolyVertex = 2,
  kVtkLine = 3,
  kVtkPolyLine = 4,
  kVtkTriangle = 5,
  kVtkTriangleStrip = 6,
  kVtkPolygon = 7,
  kVtkQuad = 9,
  kVtkTetra = 10,
};

struct CellSoup {
  std::vector<Vec3> points;
  std::vector<std::int64_t> offsets{0};  // cell c uses connectivity[offsets[c], offsets[c+1])
  std::vector<std::int64_t> connectivity;
  std::vector<std::uint8_t> types;  // VTK cell type of each cell
  DataArrays point_data;
  DataArrays cell_data;

  std::size_t cellCount() const { return types.size(); }
  void addCell(std::uint8_t type, const std::int64_t* nodes, std::size_t count) {
    connectivity.insert(connectivity.end(), nodes, nodes + count);
    offsets.push_back(static_cast<std::int64_t>(connectivity.size()));
    types.push_back(type);
  }
};

// Keeps triangles (N = 3) or tetrahedra (N = 4), skips lower-dimensional cells (and their
// cell data), rejects other cells, then checks the result with validateMesh.
template <int N>
SimplexMesh<N> toSimplexMesh(CellSoup&& soup, const fs::path& file);
template <int N>
CellSoup toCellSoup(const SimplexMesh<N>& mesh);

// Parsers (fuzz entry points) and serialisers; serialisers return the file content.
CellSoup parseVtkXml(std::string_view bytes, const fs::path& file);
std::string formatVtkXml(const CellSoup& soup, bool poly_data);
CellSoup parseVtkLegacy(std::string_view bytes, const fs::path& file);
std::string formatVtkLegacy(const CellSoup& soup, bool poly_data);
// Duplicate vertices are merged (exact match); facets that collapse are dropped.
CellSoup parseStl(std::string_view bytes, const fs::path& file);
std::string formatStl(const TriangleMesh& mesh);
CellSoup parsePly(std::string_view bytes, const fs::path& file);
std::string formatPly(const TriangleMesh& mesh);
std::vector<Vec3> parsePointsCsv(std::string_view bytes, const fs::path& file);

// ---- small shared helpers -------------------------------------------------------------

std::string readWholeFile(const fs::path& file);

// Shortest decimal that reads back to the same double.
inline std::string formatDouble(double v) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

inline bool isSpace(char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && isSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && isSpace(s.back())) s.remove_suffix(1);
  return s;
}

// ASCII lower case (names, keywords, extensions: case-insensitive matching).
inline std::string lowerAscii(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Whole-token numeric parse ("1.5", "-3", "nan", "1e-3"); false on anything else.
template <class T>
bool parseNumber(std::string_view s, T& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

// Text safe inside an XML attribute value or element.
inline std::string xmlEscape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

// Numeric element types shared by the binary formats.
enum class Scalar { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float32, Float64 };

inline int scalarSize(Scalar t) {
  switch (t) {
    case Scalar::Int8: case Scalar::UInt8: return 1;
    case Scalar::Int16: case Scalar::UInt16: return 2;
    case Scalar::Int32: case Scalar::UInt32: case Scalar::Float32: return 4;
    default: return 8;
  }
}
inline bool scalarIsInteger(Scalar t) { return t != Scalar::Float32 && t != Scalar::Float64; }

// One value of type t at p, stored little- or big-endian.
inline double loadScalar(const unsigned char* p, Scalar t, bool big_endian) {
  unsigned char b[8];
  const int n = scalarSize(t);
  const bool swap = big_endian != (std::endian::native == std::endian::big);
  for (int i = 0; i < n; ++i) b[i] = swap ? p[n - 1 - i] : p[i];
  auto as = [&](auto v) {
    std::memcpy(&v, b, sizeof v);
    return static_cast<double>(v);
  };
  switch (t) {
    case Scalar::Int8: return as(std::int8_t{});
    case Scalar::UInt8: return as(std::uint8_t{});
    case Scalar::Int16: return as(std::int16_t{});
    case Scalar::UInt16: return as(std::uint16_t{});
    case Scalar::Int32: return as(std::int32_t{});
    case Scalar::UInt32: return as(std::uint32_t{});
    case Scalar::Int64: return as(std::int64_t{});
    case Scalar::UInt64: return as(std::uint64_t{});
    case Scalar::Float32: return as(float{});
    case Scalar::Float64: return as(double{});
  }
  return 0;
}

// Exact for 64-bit integers (loadScalar goes through double).
inline std::int64_t loadInteger(const unsigned char* p, Scalar t, bool big_endian) {
  if (t != Scalar::Int64 && t != Scalar::UInt64) return static_cast<std::int64_t>(loadScalar(p, t, big_endian));
  unsigned char b[8];
  const bool swap = big_endian != (std::endian::native == std::endian::big);
  for (int i = 0; i < 8; ++i) b[i] = swap ? p[7 - i] : p[i];
  std::int64_t v;
  std::memcpy(&v, b, 8);
  return v;
}

// Appends v as `sizeof(T)` bytes in the requested byte order.
template <class T>
void storeScalar(std::string& out, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian != (std::endian::native == std::endian::big))
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  out.append(b, sizeof(T));
}

// values[i] converted to T, as bytes in the requested byte order.
template <class T, class Values>
std::string packScalars(const Values& values, bool big_endian) {
  std::string out;
  out.reserve(values.size() * sizeof(T));
  for (auto v : values) storeScalar<T>(out, static_cast<T>(v), big_endian);
  return out;
}

// n values of type t from p, converted to Out (double, or int64_t for integer types).
template <class Out>
void loadScalars(const unsigned char* p, Scalar t, bool big_endian, std::size_t n, Out* out) {
  const bool swap = big_endian != (std::endian::native == std::endian::big);
  auto run = [&](auto zero) {
    using T = decltype(zero);
    for (std::size_t i = 0; i < n; ++i, p += sizeof(T)) {
      unsigned char b[sizeof(T)];
      std::memcpy(b, p, sizeof(T));
      if (swap)
        for (std::size_t k = 0; k < sizeof(T) / 2; ++k) std::swap(b[k], b[sizeof(T) - 1 - k]);
      T v;
      std::memcpy(&v, b, sizeof(T));
      out[i] = static_cast<Out>(v);
    }
  };
  switch (t) {
    case Scalar::Int8: return run(std::int8_t{});
    case Scalar::UInt8: return run(std::uint8_t{});
    case Scalar::Int16: return run(std::int16_t{});
    case Scalar::UInt16: return run(std::uint16_t{});
    case Scalar::Int32: return run(std::int32_t{});
    case Scalar::UInt32: return run(std::uint32_t{});
    case Scalar::Int64: return run(std::int64_t{});
    case Scalar::UInt64: return run(std::uint64_t{});
    case Scalar::Float32: return run(float{});
    case Scalar::Float64: return run(double{});
  }
}

// Whether every value of an integer array fits Int32 (else writers use Int64).
inline bool fitsInt32(const std::vector<double>& values) {
  for (double v : values)
    if (!(v >= -2147483648.0 && v <= 2147483647.0)) return false;
  return true;
}

// Body of the mesh fuzz targets: parse, then convert to a surface and to a volume. Any
// arteria::Error is a correct answer; a crash, hang, leak or sanitizer report is a bug.
inline void fuzzMeshParser(CellSoup (*parse)(std::string_view, const fs::path&), const std::uint8_t* data,
                           std::size_t size) {
  const fs::path file = "fuzz-input";
  try {
    CellSoup soup = parse(std::string_view(reinterpret_cast<const char*>(data), size), file);
    CellSoup copy = soup;
    try {
      toSimplexMesh<3>(std::move(copy), file);
    } catch (const Error&) {
    }
    toSimplexMesh<4>(std::move(soup), file);
  } catch (const Error&) {
  }
}

}  // namespace arteria::detail
