// PLY: ascii, binary_little_endian and binary_big_endian. Vertex x, y, z and face
// vertex_indices make the mesh; other scalar vertex and face properties become point and
// cell data (properties "name_0", "name_1", ... are joined into one multi-component array,
// the way formatPly writes them); list properties and other elements are skipped.
#include <algorithm>
#include <cmath>
#include <optional>

#include "core/detail_mesh_io.hpp"

namespace arteria::detail {
namespace {

std::optional<Scalar> plyScalar(std::string_view t) {
  static const std::pair<const char*, Scalar> names[] = {
      {"char", Scalar::Int8},     {"int8", Scalar::Int8},       {"uchar", Scalar::UInt8},   {"uint8", Scalar::UInt8},
      {"short", Scalar::Int16},   {"int16", Scalar::Int16},     {"ushort", Scalar::UInt16}, {"uint16", Scalar::UInt16},
      {"int", Scalar::Int32},     {"int32", Scalar::Int32},     {"uint", Scalar::UInt32},   {"uint32", Scalar::UInt32},
      {"float", Scalar::Float32}, {"float32", Scalar::Float32}, {"double", Scalar::Float64}, {"float64", Scalar::Float64},
      {"int64", Scalar::Int64},   {"uint64", Scalar::UInt64}};
  for (const auto& [n, s] : names)
    if (t == n) return s;
  return std::nullopt;
}

struct Property {
  std::string name;
  bool list = false;
  Scalar count_type = Scalar::UInt8;
  Scalar type = Scalar::Float32;
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
};

std::vector<std::string_view> words(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t p = 0;
  while (p < line.size()) {
    while (p < line.size() && isSpace(line[p])) ++p;
    const std::size_t start = p;
    while (p < line.size() && !isSpace(line[p])) ++p;
    if (p > start) out.push_back(line.substr(start, p - start));
  }
  return out;
}

class PlyReader {
 public:
  PlyReader(std::string_view s, const fs::path& file) : s_(s), file_(file) {}

  CellSoup parse() {
    readHeader();
    CellSoup soup;
    for (const auto& element : elements_) {
      const bool is_vertex = element.name == "vertex", is_face = element.name == "face";
      if (element.properties.empty()) continue;
      if (element.count > (binary_ ? s_.size() - pos_ : (s_.size() - pos_) / 2 + 1))
        fail("element '" + element.name + "' announces " + std::to_string(element.count) + " entries, more than the file holds");
      int xyz[3] = {-1, -1, -1}, indices = -1;
      std::vector<int> scalars;  // extra scalar properties, kept as data
      for (int k = 0; k < static_cast<int>(element.properties.size()); ++k) {
        const Property& p = element.properties[k];
        if (is_vertex && !p.list && (p.name == "x" || p.name == "y" || p.name == "z")) xyz[p.name[0] - 'x'] = k;
        else if (is_face && p.list && (p.name == "vertex_indices" || p.name == "vertex_index")) indices = k;
        else if ((is_vertex || is_face) && !p.list) scalars.push_back(k);
      }
      if (is_vertex && (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0)) fail("element 'vertex' lacks x, y or z");
      if (is_face && indices < 0) fail("element 'face' has no vertex_indices list");
      std::vector<std::vector<double>> extra(scalars.size());
      std::vector<double> row(element.properties.size());
      std::vector<std::int64_t> nodes;
      for (std::size_t e = 0; e < element.count; ++e) {
        for (std::size_t k = 0; k < element.properties.size(); ++k) {
          const Property& p = element.properties[k];
          if (!p.list) {
            row[k] = value(p.type);
            continue;
          }
          const double n = value(p.count_type);
          if (!(n >= 0) || n > static_cast<double>(s_.size() - pos_)) fail("list '" + p.name + "' has an invalid length");
          nodes.clear();
          for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
            const double index = value(p.type);
            if (!(std::abs(index) < 9e18)) fail("list '" + p.name + "' holds an invalid index");
            nodes.push_back(static_cast<std::int64_t>(index));
          }
          if (static_cast<int>(k) == indices)
            soup.addCell(nodes.size() == 3 ? kVtkTriangle : kVtkPolygon, nodes.data(), nodes.size());
        }
        if (is_vertex) soup.points.emplace_back(row[xyz[0]], row[xyz[1]], row[xyz[2]]);
        for (std::size_t i = 0; i < scalars.size(); ++i) extra[i].push_back(row[scalars[i]]);
      }
      if (is_vertex || is_face) addData(is_vertex ? soup.point_data : soup.cell_data, element, scalars, extra);
    }
    return soup;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw IoError(file_, "PLY: " + what); }

  void readHeader() {
    if (s_.substr(0, 3) != "ply" || (s_.size() > 3 && s_[3] != '\n' && s_[3] != '\r'))
      throw IoError(file_, "not a PLY file (first line must be 'ply')");
    bool have_format = false, ended = false;
    std::size_t p = 0;
    while (p < s_.size() && !ended) {
      std::size_t nl = s_.find('\n', p);
      if (nl == std::string_view::npos) nl = s_.size();
      const auto w = words(s_.substr(p, nl - p));
      p = nl + 1;
      if (!w.empty() && w[0] == "end_header") {
        ended = true;
        pos_ = std::min(p, s_.size());
        continue;
      }
      if (w.empty() || w[0] == "ply" || w[0] == "comment" || w[0] == "obj_info") continue;
      if (w[0] == "format") {
        if (w.size() < 2) fail("incomplete format line");
        if (w[1] == "ascii") binary_ = false;
        else if (w[1] == "binary_little_endian") binary_ = true, big_endian_ = false;
        else if (w[1] == "binary_big_endian") binary_ = true, big_endian_ = true;
        else fail("unknown format '" + std::string(w[1]) + "'");
        have_format = true;
      } else if (w[0] == "element") {
        std::int64_t n = -1;
        if (w.size() != 3 || !parseNumber(w[2], n) || n < 0) fail("malformed element line");
        elements_.push_back({std::string(w[1]), static_cast<std::size_t>(n), {}});
      } else if (w[0] == "property") {
        if (elements_.empty()) fail("property before any element");
        Property prop;
        std::optional<Scalar> t, c;
        if (w.size() == 5 && w[1] == "list") {
          c = plyScalar(w[2]);
          t = plyScalar(w[3]);
          prop.list = true;
          prop.name = w[4];
        } else if (w.size() == 3) {
          t = plyScalar(w[1]);
          prop.name = w[2];
        }
        if (!t || (prop.list && (!c || !scalarIsInteger(*c)))) fail("malformed or unsupported property line");
        prop.type = *t;
        if (c) prop.count_type = *c;
        elements_.back().properties.push_back(prop);
      } else {
        fail("unknown header line '" + std::string(w[0].substr(0, 40)) + "'");
      }
    }
    if (!ended) fail("header has no end_header (truncated?)");
    if (!have_format) fail("header has no format line");
  }

  double value(Scalar type) {
    if (binary_) {
      const std::size_t size = scalarSize(type);
      if (size > s_.size() - pos_) fail("truncated data");
      const double v = loadScalar(reinterpret_cast<const unsigned char*>(s_.data() + pos_), type, big_endian_);
      pos_ += size;
      return v;
    }
    while (pos_ < s_.size() && isSpace(s_[pos_])) ++pos_;
    const std::size_t start = pos_;
    while (pos_ < s_.size() && !isSpace(s_[pos_])) ++pos_;
    if (pos_ == start) fail("truncated data");
    double v;
    const std::string_view t = s_.substr(start, pos_ - start);
    if (!parseNumber(t, v)) fail(std::string(t.substr(0, 40)).append(" is not a number"));
    return v;
  }

  static void addData(DataArrays& target, const Element& element, const std::vector<int>& scalars,
                      std::vector<std::vector<double>>& extra) {
    for (std::size_t i = 0; i < scalars.size();) {
      const Property& p = element.properties[scalars[i]];
      // Join name_0, name_1, ... into one array.
      std::size_t k = 0;
      std::string base;
      if (p.name.size() > 2 && p.name.ends_with("_0")) {
        base = p.name.substr(0, p.name.size() - 2);
        while (i + k < scalars.size() && element.properties[scalars[i + k]].name == base + "_" + std::to_string(k) &&
               scalarIsInteger(element.properties[scalars[i + k]].type) == scalarIsInteger(p.type))
          ++k;
      }
      if (k < 2) {
        k = 1;
        base = p.name;
      }
      DataArray array{static_cast<int>(k), {}, scalarIsInteger(p.type)};
      const std::size_t n = extra[i].size();
      array.values.resize(n * k);
      for (std::size_t e = 0; e < n; ++e)
        for (std::size_t c = 0; c < k; ++c) array.values[e * k + c] = extra[i + c][e];
      target[base] = std::move(array);
      i += k;
    }
  }

  std::string_view s_;
  const fs::path& file_;
  std::size_t pos_ = 0;
  bool binary_ = false, big_endian_ = false;
  std::vector<Element> elements_;
};

// PLY names cannot hold spaces, and must not shadow the geometry properties.
std::string propertyName(const std::string& name, bool vertex) {
  std::string out = name.empty() ? "unnamed" : name;
  for (auto& c : out)
    if (isSpace(c)) c = '_';
  if ((vertex && (out == "x" || out == "y" || out == "z")) || (!vertex && out == "vertex_indices")) out = "data_" + out;
  return out;
}

// How each array is written: Int32 when it is an integer array that fits, else double.
std::vector<bool> asInt(const DataArrays& arrays) {
  std::vector<bool> out;
  for (const auto& [name, array] : arrays) out.push_back(array.integer && fitsInt32(array.values));
  return out;
}

void declare(std::string& out, const DataArrays& arrays, bool vertex) {
  const auto as_int = asInt(arrays);
  std::size_t k = 0;
  for (const auto& [name, array] : arrays) {
    const char* type = as_int[k++] ? "int" : "double";
    const std::string base = propertyName(name, vertex);
    for (int c = 0; c < array.components; ++c)
      out += std::string("property ") + type + " " + (array.components == 1 ? base : base + "_" + std::to_string(c)) + "\n";
  }
}

void store(std::string& out, const DataArrays& arrays, const std::vector<bool>& as_int, std::size_t entry) {
  std::size_t k = 0;
  for (const auto& [name, array] : arrays) {
    const bool integer = as_int[k++];
    for (int c = 0; c < array.components; ++c) {
      const double v = array.values[entry * array.components + c];
      if (integer) storeScalar<std::int32_t>(out, static_cast<std::int32_t>(v), false);
      else storeScalar<double>(out, v, false);
    }
  }
}

}  // namespace

CellSoup parsePly(std::string_view bytes, const fs::path& file) { return PlyReader(bytes, file).parse(); }

std::string formatPly(const TriangleMesh& mesh) {
  std::string out = "ply\nformat binary_little_endian 1.0\ncomment arteria surface, LPS mm\n";
  out += "element vertex " + std::to_string(mesh.points.size()) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  declare(out, mesh.point_data, true);
  out += "element face " + std::to_string(mesh.cells.size()) + "\n";
  out += "property list uchar int vertex_indices\n";
  declare(out, mesh.cell_data, false);
  out += "end_header\n";
  const auto point_int = asInt(mesh.point_data), cell_int = asInt(mesh.cell_data);
  for (std::size_t p = 0; p < mesh.points.size(); ++p) {
    for (int a = 0; a < 3; ++a) storeScalar<double>(out, mesh.points[p][a], false);
    store(out, mesh.point_data, point_int, p);
  }
  for (std::size_t c = 0; c < mesh.cells.size(); ++c) {
    out.push_back(3);
    for (int a = 0; a < 3; ++a) storeScalar<std::int32_t>(out, mesh.cells[c][a], false);
    store(out, mesh.cell_data, cell_int, c);
  }
  return out;
}

}  // namespace arteria::detail
