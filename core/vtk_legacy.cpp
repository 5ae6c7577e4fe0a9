// Legacy VTK (.vtk): ASCII and BINARY (big-endian), POLYDATA and UNSTRUCTURED_GRID, cells
// in the classic "n size" layout or the VTK 5.1 OFFSETS/CONNECTIVITY layout.
#include <algorithm>
#include <cctype>
#include <optional>

#include "core/detail_mesh_io.hpp"

namespace arteria::detail {
namespace {

std::string upper(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

std::optional<Scalar> legacyScalar(std::string_view name) {
  const std::string t = upper(name);
  if (t == "UNSIGNED_CHAR" || t == "VTKTYPEUINT8") return Scalar::UInt8;
  if (t == "CHAR" || t == "SIGNED_CHAR" || t == "VTKTYPEINT8") return Scalar::Int8;
  if (t == "UNSIGNED_SHORT" || t == "VTKTYPEUINT16") return Scalar::UInt16;
  if (t == "SHORT" || t == "VTKTYPEINT16") return Scalar::Int16;
  if (t == "UNSIGNED_INT" || t == "VTKTYPEUINT32") return Scalar::UInt32;
  // VTK writes vtkIdType arrays of legacy files as 32-bit ints.
  if (t == "INT" || t == "VTKTYPEINT32" || t == "VTKIDTYPE") return Scalar::Int32;
  if (t == "UNSIGNED_LONG" || t == "VTKTYPEUINT64") return Scalar::UInt64;
  if (t == "LONG" || t == "VTKTYPEINT64") return Scalar::Int64;
  if (t == "FLOAT" || t == "VTKTYPEFLOAT32") return Scalar::Float32;
  if (t == "DOUBLE" || t == "VTKTYPEFLOAT64") return Scalar::Float64;
  return std::nullopt;
}

// Legacy names cannot hold spaces; VTK writes them %-encoded.
std::string decodeName(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    unsigned code = 0;
    if (s[i] == '%' && i + 2 < s.size() &&
        std::from_chars(s.data() + i + 1, s.data() + i + 3, code, 16).ptr == s.data() + i + 3) {
      out += static_cast<char>(code);
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

std::string encodeName(std::string_view s) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : s) {
    if (c <= ' ' || c == '%' || c >= 127) {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
  return out.empty() ? "unnamed" : out;
}

struct Values {
  std::vector<double> real;
  std::vector<std::int64_t> integer;
  bool is_integer = false;
};

class LegacyReader {
 public:
  LegacyReader(std::string_view s, const fs::path& file) : s_(s), file_(file) {}

  CellSoup parse() {
    if (s_.substr(0, 22) != "# vtk DataFile Version")
      throw IoError(file_, "not a legacy VTK file (first line must start with '# vtk DataFile Version')");
    nextLine();
    nextLine();  // title
    const std::string format = upper(trim(nextLine()));
    if (format != "ASCII" && format != "BINARY") fail("third line must be ASCII or BINARY, got '" + format.substr(0, 40) + "'");
    binary_ = format == "BINARY";
    if (upper(token()) != "DATASET") fail("expected DATASET");
    const std::string dataset = upper(token());
    if (dataset != "POLYDATA" && dataset != "UNSTRUCTURED_GRID")
      fail("DATASET " + dataset.substr(0, 40) + " is not a mesh (expected POLYDATA or UNSTRUCTURED_GRID)");
    const bool poly = dataset == "POLYDATA";

    CellSoup soup;
    std::vector<std::int64_t> cell_types;
    bool have_types = false;
    DataArrays* target = nullptr;
    std::size_t target_tuples = 0;
    // Cells of POLYDATA sections, kept apart to restore VTK's verts, lines, polys, strips order.
    CellSoup sections[4];
    while (true) {
      const std::string key = upper(token());
      if (key.empty()) break;
      if (key == "FIELD" && !target) {
        token();
        DataArrays discard;
        readField(discard, std::nullopt);
      } else if (key == "POINTS") {
        const std::size_t n = count();
        const auto type = scalarType(token());
        endLine();
        const Values v = read(type, n * 3);
        soup.points.resize(n);
        for (std::size_t p = 0; p < n; ++p) soup.points[p] = Vec3(v.real[3 * p], v.real[3 * p + 1], v.real[3 * p + 2]);
      } else if (key == "METADATA") {
        skipMetadata();
      } else if (poly && (key == "VERTICES" || key == "LINES" || key == "POLYGONS" || key == "TRIANGLE_STRIPS")) {
        const int which = key == "VERTICES" ? 0 : key == "LINES" ? 1 : key == "POLYGONS" ? 2 : 3;
        readCells(sections[which], [which](std::int64_t k) -> std::uint8_t {
          if (which == 0) return k == 1 ? kVtkVertex : kVtkPolyVertex;
          if (which == 1) return k == 2 ? kVtkLine : kVtkPolyLine;
          if (which == 2) return k == 3 ? kVtkTriangle : kVtkPolygon;
          return kVtkTriangleStrip;
        });
      } else if (!poly && key == "CELLS") {
        readCells(soup, [](std::int64_t) -> std::uint8_t { return 0; });
      } else if (!poly && key == "CELL_TYPES") {
        const std::size_t n = count();
        endLine();
        cell_types = read(Scalar::Int32, n).integer;
        have_types = true;
      } else if (key == "POINT_DATA" || key == "CELL_DATA") {
        target_tuples = count();
        target = key == "POINT_DATA" ? &soup.point_data : &soup.cell_data;
      } else if (target && key == "FIELD") {
        token();
        readField(*target, target_tuples);
      } else if (target && (key == "SCALARS" || key == "VECTORS" || key == "NORMALS" || key == "TENSORS" ||
                            key == "TEXTURE_COORDINATES" || key == "GLOBAL_IDS" || key == "PEDIGREE_IDS")) {
        const std::string name = decodeName(token());
        int components = key == "VECTORS" || key == "NORMALS" ? 3 : key == "TENSORS" ? 9 : 1;
        if (key == "TEXTURE_COORDINATES") components = static_cast<int>(smallCount(token(), 3));
        const auto type = scalarType(token());
        if (key == "SCALARS") {
          // Optional component count on the same line, then an optional LOOKUP_TABLE line.
          const std::string_view rest = trim(nextLine());
          if (!rest.empty()) components = static_cast<int>(smallCount(rest, 4));
          if (upper(peekWord()) == "LOOKUP_TABLE") {
            token();
            token();
            endLine();
          }
        } else {
          endLine();
        }
        addArray(*target, name, components, target_tuples, read(type, target_tuples * components));
      } else if (target && key == "LOOKUP_TABLE") {
        token();
        const std::size_t n = count();
        endLine();
        read(binary_ ? Scalar::UInt8 : Scalar::Float32, n * 4);  // colours, not data
      } else if (target && key == "COLOR_SCALARS") {
        const std::string name = decodeName(token());
        const int components = static_cast<int>(smallCount(token(), 4));
        endLine();
        Values v = read(binary_ ? Scalar::UInt8 : Scalar::Float32, target_tuples * components);
        if (binary_)
          for (auto& x : v.real) x /= 255.0;
        v.is_integer = false;
        addArray(*target, name, components, target_tuples, std::move(v));
      } else {
        fail("unexpected keyword '" + key.substr(0, 40) + "'");
      }
    }
    if (poly) {
      for (auto& section : sections)
        for (std::size_t c = 0; c < section.cellCount(); ++c)
          soup.addCell(section.types[c], section.connectivity.data() + section.offsets[c],
                       static_cast<std::size_t>(section.offsets[c + 1] - section.offsets[c]));
    } else {
      if (soup.cellCount() > 0 && !have_types) fail("CELLS without CELL_TYPES");
      if (have_types && cell_types.size() != soup.cellCount())
        fail("CELL_TYPES has " + std::to_string(cell_types.size()) + " entries for " + std::to_string(soup.cellCount()) + " cells");
      for (std::size_t c = 0; c < cell_types.size(); ++c) {
        if (cell_types[c] < 0 || cell_types[c] > 255) fail("invalid cell type " + std::to_string(cell_types[c]));
        soup.types[c] = static_cast<std::uint8_t>(cell_types[c]);
      }
    }
    return soup;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    const auto line = 1 + std::count(s_.begin(), s_.begin() + std::min(pos_, s_.size()), '\n');
    throw IoError(file_, "legacy VTK near line " + std::to_string(line) + ": " + what);
  }
  std::string_view nextLine() {
    const std::size_t eol = s_.find('\n', pos_);
    const std::size_t end = eol == std::string_view::npos ? s_.size() : eol;
    const std::string_view line = s_.substr(pos_, end - pos_);
    pos_ = eol == std::string_view::npos ? s_.size() : eol + 1;
    return line;
  }
  // Binary data starts right after the newline that ends its header line.
  void endLine() {
    while (pos_ < s_.size() && s_[pos_] != '\n') {
      if (!isSpace(s_[pos_])) fail("unexpected text after a section header");
      ++pos_;
    }
    if (pos_ < s_.size()) ++pos_;
  }
  std::string_view token() {
    while (pos_ < s_.size() && isSpace(s_[pos_])) ++pos_;
    const std::size_t start = pos_;
    while (pos_ < s_.size() && !isSpace(s_[pos_])) ++pos_;
    return s_.substr(start, pos_ - start);
  }
  std::string_view peekWord() {
    std::size_t p = pos_;
    while (p < s_.size() && isSpace(s_[p])) ++p;
    std::size_t e = p;
    while (e < s_.size() && e - p < 16 && !isSpace(s_[e])) ++e;
    return s_.substr(p, e - p);
  }
  std::size_t count() {
    const std::string_view t = token();
    std::int64_t n = -1;
    if (!parseNumber(t, n) || n < 0) fail("expected a count, got '" + std::string(t.substr(0, 40)) + "'");
    // Every counted item takes at least a byte; larger counts are corrupt (and would overflow).
    if (static_cast<std::uint64_t>(n) > s_.size()) fail("count " + std::to_string(n) + " exceeds the file size");
    return static_cast<std::size_t>(n);
  }
  std::size_t smallCount(std::string_view t, std::int64_t max) const {
    std::int64_t n = -1;
    if (!parseNumber(trim(t), n) || n < 1 || n > max)
      fail("expected a component count 1.." + std::to_string(max) + ", got '" + std::string(t.substr(0, 40)) + "'");
    return static_cast<std::size_t>(n);
  }
  Scalar scalarType(std::string_view t) const {
    const auto type = legacyScalar(t);
    if (!type) fail("unsupported data type '" + std::string(t.substr(0, 40)) + "'");
    return *type;
  }

  Values read(Scalar type, std::size_t n) {
    Values v;
    v.is_integer = scalarIsInteger(type);
    const std::size_t size = scalarSize(type);
    const std::size_t left = s_.size() - pos_;
    if (binary_ ? n > left / size : n > left / 2 + 1)
      fail("truncated: " + std::to_string(n) + " values expected");
    v.real.resize(n);
    if (v.is_integer) v.integer.resize(n);
    if (binary_) {
      const auto* p = reinterpret_cast<const unsigned char*>(s_.data() + pos_);
      loadScalars(p, type, true, n, v.real.data());
      if (v.is_integer) loadScalars(p, type, true, n, v.integer.data());
      pos_ += n * size;
      return v;
    }
    for (std::size_t i = 0; i < n; ++i) {
      const std::string_view t = token();
      if (t.empty()) fail("truncated: " + std::to_string(n) + " values expected, got " + std::to_string(i));
      const bool ok = v.is_integer ? parseNumber(t, v.integer[i]) : parseNumber(t, v.real[i]);
      if (!ok) fail("'" + std::string(t.substr(0, 40)) + "' is not a number");
      if (v.is_integer) v.real[i] = static_cast<double>(v.integer[i]);
    }
    return v;
  }

  template <class TypeOf>
  void readCells(CellSoup& out, TypeOf type_of) {
    const std::size_t n = count();
    const std::size_t size = count();
    endLine();
    if (peekWord() == "OFFSETS") {  // VTK 5.1: n = offsets count (cells + 1), size = connectivity
      token();
      const auto off_type = scalarType(token());
      endLine();
      const auto offsets = read(off_type, n).integer;
      while (pos_ < s_.size() && isSpace(s_[pos_])) ++pos_;
      if (upper(token()) != "CONNECTIVITY") fail("expected CONNECTIVITY after OFFSETS");
      const auto conn_type = scalarType(token());
      endLine();
      const auto conn = read(conn_type, size).integer;
      if (offsets.empty() && n > 0) fail("OFFSETS must have an integer type");
      for (std::size_t c = 0; c + 1 < offsets.size(); ++c) {
        if (offsets[c] < 0 || offsets[c + 1] < offsets[c] || offsets[c + 1] > static_cast<std::int64_t>(conn.size()))
          fail("OFFSETS are not increasing within the connectivity");
        const std::int64_t k = offsets[c + 1] - offsets[c];
        out.addCell(type_of(k), conn.data() + offsets[c], static_cast<std::size_t>(k));
      }
      return;
    }
    const auto data = read(Scalar::Int32, size).integer;
    out.connectivity.reserve(out.connectivity.size() + data.size());
    out.offsets.reserve(out.offsets.size() + n);
    out.types.reserve(out.types.size() + n);
    std::size_t at = 0;
    for (std::size_t c = 0; c < n; ++c) {
      if (at >= data.size()) fail("cell list ends after " + std::to_string(c) + " of " + std::to_string(n) + " cells");
      const std::int64_t k = data[at++];
      if (k < 0 || static_cast<std::size_t>(k) > data.size() - at) fail("cell " + std::to_string(c) + " has an invalid node count");
      out.addCell(type_of(k), data.data() + at, static_cast<std::size_t>(k));
      at += static_cast<std::size_t>(k);
    }
    if (at != data.size()) fail("cell list size does not match its cells");
  }

  void readField(DataArrays& target, std::optional<std::size_t> tuples) {
    const std::size_t arrays = count();
    for (std::size_t a = 0; a < arrays; ++a) {
      std::string_view word = token();
      if (upper(word) == "METADATA") {
        skipMetadata();
        word = token();
      }
      const std::string name = decodeName(word);
      if (name == "NULL_ARRAY") continue;
      const std::size_t components = count();
      const std::size_t n = count();
      const auto type = scalarType(token());
      endLine();
      if (components == 0 || components > 4096) fail("array '" + name + "' has an invalid component count");
      if (n > (s_.size() - pos_)) fail("array '" + name + "' is truncated");
      Values v = read(type, components * n);
      if (tuples) {
        if (n != *tuples) fail("array '" + name + "' has " + std::to_string(n) + " tuples, expected " + std::to_string(*tuples));
        addArray(target, name, static_cast<int>(components), n, std::move(v));
      }
    }
  }

  void skipMetadata() {
    endLine();
    while (pos_ < s_.size() && !trim(nextLine()).empty()) {
    }
  }

  void addArray(DataArrays& target, const std::string& name, int components, std::size_t tuples, Values v) {
    (void)tuples;
    target[name] = DataArray{components, std::move(v.real), v.is_integer};
  }

  std::string_view s_;
  const fs::path& file_;
  std::size_t pos_ = 0;
  bool binary_ = false;
};

void appendField(std::string& out, const DataArrays& arrays) {
  out += "FIELD FieldData " + std::to_string(arrays.size()) + "\n";
  for (const auto& [name, array] : arrays) {
    const bool as_int = array.integer && fitsInt32(array.values);
    const bool as_int64 = array.integer && !as_int;
    out += encodeName(name) + " " + std::to_string(array.components) + " " + std::to_string(array.tupleCount()) +
           (as_int ? " int\n" : as_int64 ? " vtktypeint64\n" : " double\n");
    for (double v : array.values) {
      if (as_int) storeScalar<std::int32_t>(out, static_cast<std::int32_t>(v), true);
      else if (as_int64) storeScalar<std::int64_t>(out, static_cast<std::int64_t>(v), true);
      else storeScalar<double>(out, v, true);
    }
    out += '\n';
  }
}

}  // namespace

CellSoup parseVtkLegacy(std::string_view bytes, const fs::path& file) { return LegacyReader(bytes, file).parse(); }

std::string formatVtkLegacy(const CellSoup& soup, bool poly_data) {
  const std::size_t n_cells = soup.cellCount();
  std::string out = "# vtk DataFile Version 4.2\narteria mesh\nBINARY\nDATASET ";
  out.reserve(soup.points.size() * 24 + (n_cells + soup.connectivity.size()) * 4 + n_cells * 4 + 1024);
  out += poly_data ? "POLYDATA\n" : "UNSTRUCTURED_GRID\n";
  out += "POINTS " + std::to_string(soup.points.size()) + " double\n";
  for (const auto& p : soup.points)
    for (int a = 0; a < 3; ++a) storeScalar<double>(out, p[a], true);
  out += '\n';
  out += (poly_data ? "POLYGONS " : "CELLS ") + std::to_string(n_cells) + " " +
         std::to_string(n_cells + soup.connectivity.size()) + "\n";
  for (std::size_t c = 0; c < n_cells; ++c) {
    storeScalar<std::int32_t>(out, static_cast<std::int32_t>(soup.offsets[c + 1] - soup.offsets[c]), true);
    for (auto k = soup.offsets[c]; k < soup.offsets[c + 1]; ++k)
      storeScalar<std::int32_t>(out, static_cast<std::int32_t>(soup.connectivity[k]), true);
  }
  out += '\n';
  if (!poly_data) {
    out += "CELL_TYPES " + std::to_string(n_cells) + "\n";
    for (auto t : soup.types) storeScalar<std::int32_t>(out, t, true);
    out += '\n';
  }
  if (!soup.point_data.empty()) {
    out += "POINT_DATA " + std::to_string(soup.points.size()) + "\n";
    appendField(out, soup.point_data);
  }
  if (!soup.cell_data.empty()) {
    out += "CELL_DATA " + std::to_string(n_cells) + "\n";
    appendField(out, soup.cell_data);
  }
  return out;
}

}  // namespace arteria::detail
