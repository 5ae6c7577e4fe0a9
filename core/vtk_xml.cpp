// VTK XML PolyData (.vtp) and UnstructuredGrid (.vtu). No XML library is a dependency and
// raw appended data is not XML anyway, so a small tokenizer covers the subset VTK writes:
// elements, attributes, character data, comments, processing instructions, CDATA.
#include <zlib.h>

#include <algorithm>
#include <array>
#include <limits>
#include <optional>

#include "core/detail_mesh_io.hpp"

namespace arteria::detail {
namespace {

struct XmlElement {
  std::string name;
  std::vector<std::pair<std::string, std::string>> attributes;
  std::string_view text;  // first run of character data
  std::vector<XmlElement> children;

  const std::string* attribute(std::string_view key) const {
    for (const auto& [k, v] : attributes)
      if (k == key) return &v;
    return nullptr;
  }
  std::string attributeOr(std::string_view key, std::string fallback) const {
    const std::string* v = attribute(key);
    return v ? *v : fallback;
  }
  const XmlElement* child(std::string_view child_name) const {
    for (const auto& c : children)
      if (c.name == child_name) return &c;
    return nullptr;
  }
};

struct XmlDocument {
  XmlElement root;
  bool has_appended = false;
  std::string appended_encoding;
  std::string_view appended;  // bytes after the '_' marker
};

class XmlParser {
 public:
  XmlParser(std::string_view s, const fs::path& file) : s_(s), file_(file) {}

  XmlDocument parse() {
    XmlDocument doc;
    std::vector<XmlElement*> open;
    bool have_root = false;
    std::size_t pos = 0;
    while (pos < s_.size()) {
      const std::size_t lt = s_.find('<', pos);
      const std::string_view text = s_.substr(pos, (lt == std::string_view::npos ? s_.size() : lt) - pos);
      if (!open.empty()) {
        if (open.back()->text.empty() && open.back()->children.empty()) open.back()->text = text;
      } else if (!trim(text).empty()) {
        fail(pos, "text outside the root element");
      }
      if (lt == std::string_view::npos) break;
      pos = lt;
      if (startsWith(pos, "<?")) {
        pos = skipPast(pos, "?>");
      } else if (startsWith(pos, "<!--")) {
        pos = skipPast(pos, "-->");
      } else if (startsWith(pos, "<![CDATA[")) {
        const std::size_t end = skipPast(pos, "]]>");
        if (!open.empty() && open.back()->text.empty() && open.back()->children.empty())
          open.back()->text = s_.substr(pos + 9, end - 3 - (pos + 9));
        pos = end;
      } else if (startsWith(pos, "<!")) {
        pos = skipPast(pos, ">");
      } else if (startsWith(pos, "</")) {
        const std::size_t gt = s_.find('>', pos);
        if (gt == std::string_view::npos) fail(pos, "unterminated end tag");
        const std::string_view name = trim(s_.substr(pos + 2, gt - pos - 2));
        if (open.empty() || open.back()->name != name)
          fail(pos, "end tag </" + std::string(name) + "> does not match " +
                        (open.empty() ? std::string("any open element") : "<" + open.back()->name + ">"));
        open.pop_back();
        pos = gt + 1;
      } else {
        XmlElement element;
        bool self_closing = false;
        pos = parseStartTag(pos, element, self_closing);
        XmlElement* placed;
        if (open.empty()) {
          if (have_root) fail(lt, "more than one root element");
          doc.root = std::move(element);
          placed = &doc.root;
          have_root = true;
        } else {
          open.back()->children.push_back(std::move(element));
          placed = &open.back()->children.back();
        }
        if (placed->name == "AppendedData" && !self_closing) {
          // Everything after the '_' marker is array data, possibly raw bytes: stop here.
          std::size_t mark = pos;
          while (mark < s_.size() && isSpace(s_[mark])) ++mark;
          if (mark >= s_.size() || s_[mark] != '_') fail(pos, "<AppendedData> does not start with '_'");
          doc.has_appended = true;
          doc.appended_encoding = placed->attributeOr("encoding", "base64");
          doc.appended = s_.substr(mark + 1);
          return doc;
        }
        if (!self_closing) {
          if (open.size() >= 64) fail(lt, "elements nested too deeply");
          open.push_back(placed);
        }
      }
    }
    if (!have_root) throw IoError(file_, "not an XML file (no root element)");
    if (!open.empty()) throw IoError(file_, "truncated XML: <" + open.back()->name + "> is not closed");
    return doc;
  }

 private:
  [[noreturn]] void fail(std::size_t pos, const std::string& what) const {
    const auto line = 1 + std::count(s_.begin(), s_.begin() + std::min(pos, s_.size()), '\n');
    throw IoError(file_, "XML line " + std::to_string(line) + ": " + what);
  }
  bool startsWith(std::size_t pos, std::string_view p) const { return s_.substr(pos, p.size()) == p; }
  std::size_t skipPast(std::size_t pos, std::string_view end) const {
    const std::size_t at = s_.find(end, pos);
    if (at == std::string_view::npos) fail(pos, "unterminated markup (missing '" + std::string(end) + "')");
    return at + end.size();
  }
  static bool isNameChar(char c) { return !isSpace(c) && c != '/' && c != '>' && c != '=' && c != '<'; }

  std::size_t parseStartTag(std::size_t pos, XmlElement& element, bool& self_closing) const {
    std::size_t p = pos + 1;
    while (p < s_.size() && isNameChar(s_[p])) ++p;
    element.name = std::string(s_.substr(pos + 1, p - pos - 1));
    if (element.name.empty()) fail(pos, "element without a name");
    while (true) {
      while (p < s_.size() && isSpace(s_[p])) ++p;
      if (p >= s_.size()) fail(pos, "unterminated start tag <" + element.name + ">");
      if (s_[p] == '>') return p + 1;
      if (s_[p] == '/') {
        if (p + 1 >= s_.size() || s_[p + 1] != '>') fail(p, "stray '/' in <" + element.name + ">");
        self_closing = true;
        return p + 2;
      }
      const std::size_t key_start = p;
      while (p < s_.size() && isNameChar(s_[p])) ++p;
      std::string key(s_.substr(key_start, p - key_start));
      while (p < s_.size() && isSpace(s_[p])) ++p;
      if (key.empty() || p >= s_.size() || s_[p] != '=') fail(p, "malformed attribute in <" + element.name + ">");
      ++p;
      while (p < s_.size() && isSpace(s_[p])) ++p;
      if (p >= s_.size() || (s_[p] != '"' && s_[p] != '\'')) fail(p, "attribute '" + key + "' is not quoted");
      const char quote = s_[p];
      const std::size_t end = s_.find(quote, p + 1);
      if (end == std::string_view::npos) fail(p, "unterminated value of attribute '" + key + "'");
      element.attributes.emplace_back(std::move(key), unescape(s_.substr(p + 1, end - p - 1), p));
      p = end + 1;
    }
  }

  std::string unescape(std::string_view v, std::size_t pos) const {
    std::string out;
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i] != '&') {
        out += v[i];
        continue;
      }
      const std::size_t semi = v.find(';', i);
      if (semi == std::string_view::npos) fail(pos, "unterminated entity reference");
      const std::string_view ent = v.substr(i + 1, semi - i - 1);
      if (ent == "amp") out += '&';
      else if (ent == "lt") out += '<';
      else if (ent == "gt") out += '>';
      else if (ent == "quot") out += '"';
      else if (ent == "apos") out += '\'';
      else if (ent.size() > 1 && ent[0] == '#') {
        unsigned code = 0;
        const bool hex = ent[1] == 'x' || ent[1] == 'X';
        const std::string_view digits = ent.substr(hex ? 2 : 1);
        auto r = std::from_chars(digits.data(), digits.data() + digits.size(), code, hex ? 16 : 10);
        if (r.ec != std::errc() || r.ptr != digits.data() + digits.size() || code == 0 || code > 0x10FFFF)
          fail(pos, "bad character reference &" + std::string(ent) + ";");
        if (code < 0x80) {
          out += static_cast<char>(code);
        } else if (code < 0x800) {
          out += static_cast<char>(0xC0 | (code >> 6));
          out += static_cast<char>(0x80 | (code & 0x3F));
        } else if (code < 0x10000) {
          out += static_cast<char>(0xE0 | (code >> 12));
          out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
          out += static_cast<char>(0x80 | (code & 0x3F));
        } else {
          out += static_cast<char>(0xF0 | (code >> 18));
          out += static_cast<char>(0x80 | ((code >> 12) & 0x3F));
          out += static_cast<char>(0x80 | ((code >> 6) & 0x3F));
          out += static_cast<char>(0x80 | (code & 0x3F));
        }
      } else {
        fail(pos, "unknown entity &" + std::string(ent) + ";");
      }
      i = semi;
    }
    return out;
  }

  std::string_view s_;
  const fs::path& file_;
};

// ---- binary blocks ----------------------------------------------------------------------

// Raw bytes of appended data.
class RawReader {
 public:
  explicit RawReader(std::string_view s) : s_(s) {}
  bool read(std::size_t n, std::string& out) {
    if (n > s_.size() - pos_) return false;
    out.append(s_.substr(pos_, n));
    pos_ += n;
    return true;
  }
  std::size_t remainingBound() const { return s_.size() - pos_; }
  bool badEncoding() const { return false; }

 private:
  std::string_view s_;
  std::size_t pos_ = 0;
};

// Base64 text, decoded quartet by quartet. Padding may occur in the middle: VTK encodes a
// block's header and its data as two separate base64 runs.
class Base64Reader {
 public:
  explicit Base64Reader(std::string_view s) : s_(s) {}
  bool read(std::size_t n, std::string& out) {
    const std::size_t start = out.size();
    out.resize(start + n);
    char* dst = out.data() + start;
    while (n > 0) {
      // Fast path: whole quartets without blanks or padding straight into the output.
      while (n >= 3 && used_ == have_ && pos_ + 4 <= s_.size()) {
        const int a = value(s_[pos_]), b = value(s_[pos_ + 1]), c = value(s_[pos_ + 2]), d = value(s_[pos_ + 3]);
        if ((a | b | c | d) < 0) break;
        const unsigned bits = (a << 18) | (b << 12) | (c << 6) | d;
        dst[0] = static_cast<char>(bits >> 16);
        dst[1] = static_cast<char>(bits >> 8);
        dst[2] = static_cast<char>(bits);
        dst += 3;
        n -= 3;
        pos_ += 4;
      }
      if (n == 0) break;
      if (have_ == used_ && !decodeQuartet()) {
        out.resize(dst - out.data());
        return false;
      }
      const std::size_t take = std::min<std::size_t>(n, have_ - used_);
      std::memcpy(dst, buf_ + used_, take);
      dst += take;
      used_ += take;
      n -= take;
    }
    return true;
  }
  std::size_t remainingBound() const { return (s_.size() - pos_) / 4 * 3 + 3; }
  bool badEncoding() const { return bad_; }

 private:
  static int value(char c) {
    static const auto table = [] {
      std::array<signed char, 256> t{};
      t.fill(-1);
      const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
      for (int i = 0; i < 64; ++i) t[static_cast<unsigned char>(digits[i])] = static_cast<signed char>(i);
      return t;
    }();
    return table[static_cast<unsigned char>(c)];
  }
  bool decodeQuartet() {
    int v[4];
    int pads = 0;
    for (int k = 0; k < 4; ++k) {
      while (pos_ < s_.size() && isSpace(s_[pos_])) ++pos_;
      if (pos_ >= s_.size()) return false;
      const char c = s_[pos_++];
      if (c == '=' && k >= 2) {
        v[k] = 0;
        ++pads;
      } else {
        v[k] = value(c);
        if (v[k] < 0 || pads) {
          bad_ = true;
          return false;
        }
      }
    }
    const unsigned bits = (v[0] << 18) | (v[1] << 12) | (v[2] << 6) | v[3];
    buf_[0] = static_cast<char>(bits >> 16);
    buf_[1] = static_cast<char>(bits >> 8);
    buf_[2] = static_cast<char>(bits);
    have_ = 3 - pads;
    used_ = 0;
    return true;
  }
  std::string_view s_;
  std::size_t pos_ = 0;
  char buf_[3]{};
  int have_ = 0, used_ = 0;
  bool bad_ = false;
};

struct Context {
  const fs::path& file;
  bool big_endian = false;
  bool header64 = false;
  bool zlib = false;
  const XmlDocument* doc = nullptr;
};

template <class Reader>
std::string readBlock(Reader& in, const Context& ctx, const std::string& what) {
  const std::size_t word = ctx.header64 ? 8 : 4;
  auto broken = [&](const std::string& problem) {
    return IoError(ctx.file, what + ": " + (in.badEncoding() ? std::string("invalid base64 data") : problem));
  };
  std::string header;
  auto next_word = [&]() -> std::uint64_t {
    header.clear();
    if (!in.read(word, header)) throw broken("data ends inside the block header (truncated)");
    return static_cast<std::uint64_t>(loadInteger(reinterpret_cast<const unsigned char*>(header.data()),
                                                  ctx.header64 ? Scalar::UInt64 : Scalar::UInt32, ctx.big_endian));
  };
  std::string out;
  if (!ctx.zlib) {
    const std::uint64_t n = next_word();
    if (n > in.remainingBound() || !in.read(n, out))
      throw broken("truncated (header says " + std::to_string(n) + " bytes)");
    return out;
  }
  // vtkZLibDataCompressor: [blocks, block size, last block size, compressed sizes...].
  const std::uint64_t blocks = next_word();
  const std::uint64_t block_size = next_word();
  const std::uint64_t last_size = next_word();
  if (blocks > in.remainingBound() / word) throw IoError(ctx.file, what + ": compressed header is truncated");
  std::vector<std::uint64_t> sizes(blocks);
  std::uint64_t total_compressed = 0;
  for (auto& s : sizes) {
    s = next_word();
    total_compressed += s;
    if (s > in.remainingBound()) throw IoError(ctx.file, what + ": compressed data is truncated");
  }
  if (blocks == 0) return out;
  const std::uint64_t last = last_size ? last_size : block_size;
  if (last > block_size) throw IoError(ctx.file, what + ": last block larger than the block size");
  // zlib cannot expand by more than ~1032x; bigger claims are corrupt headers.
  const long double total = static_cast<long double>(blocks - 1) * block_size + last;
  if (total > static_cast<long double>(total_compressed) * 1100 + 4096)
    throw IoError(ctx.file, what + ": implausible uncompressed size in the compression header");
  out.reserve(static_cast<std::size_t>(total));
  std::string compressed;
  for (std::uint64_t b = 0; b < blocks; ++b) {
    compressed.clear();
    if (!in.read(sizes[b], compressed)) throw broken("compressed data is truncated");
    const std::uint64_t expect = b + 1 == blocks ? last : block_size;
    const std::size_t start = out.size();
    out.resize(start + expect);
    uLongf got = static_cast<uLongf>(expect);
    const int rc = uncompress(reinterpret_cast<Bytef*>(out.data() + start), &got,
                              reinterpret_cast<const Bytef*>(compressed.data()), static_cast<uLong>(compressed.size()));
    if (rc != Z_OK || got != expect)
      throw IoError(ctx.file, what + ": zlib block " + std::to_string(b) + " is corrupt");
  }
  return out;
}

std::optional<Scalar> scalarFromVtkName(const std::string& t) {
  static const std::pair<const char*, Scalar> names[] = {
      {"Int8", Scalar::Int8},     {"UInt8", Scalar::UInt8},     {"Int16", Scalar::Int16},
      {"UInt16", Scalar::UInt16}, {"Int32", Scalar::Int32},     {"UInt32", Scalar::UInt32},
      {"Int64", Scalar::Int64},   {"UInt64", Scalar::UInt64},   {"Float32", Scalar::Float32},
      {"Float64", Scalar::Float64}, {"Char", Scalar::Int8},     {"UChar", Scalar::UInt8}};
  for (const auto& [n, s] : names)
    if (t == n) return s;
  return std::nullopt;
}

// The values of a DataArray: `integers` for integer types (exact), else `values`.
struct Decoded {
  std::vector<double> values;
  std::vector<std::int64_t> integers;
  Scalar type{};
  int components = 1;

  std::size_t size() const { return scalarIsInteger(type) ? integers.size() : values.size(); }
  std::vector<double> real() && {
    if (!scalarIsInteger(type)) return std::move(values);
    std::vector<double> out(integers.size());
    for (std::size_t i = 0; i < out.size(); ++i)
      out[i] = type == Scalar::UInt64 ? static_cast<double>(static_cast<std::uint64_t>(integers[i]))
                                      : static_cast<double>(integers[i]);
    return out;
  }
};

Decoded decodeArray(const XmlElement& el, const Context& ctx) {
  const std::string name = el.attributeOr("Name", "");
  const std::string what = "DataArray '" + name + "'";
  const std::string type_name = el.attributeOr("type", "");
  const auto type = scalarFromVtkName(type_name);
  if (!type) throw IoError(ctx.file, what + " has unsupported type '" + type_name + "'");
  Decoded d;
  d.type = *type;
  const std::string comps = el.attributeOr("NumberOfComponents", "1");
  if (!parseNumber(comps, d.components) || d.components < 1 || d.components > 4096)
    throw IoError(ctx.file, what + " has invalid NumberOfComponents '" + comps + "'");
  const bool integer = scalarIsInteger(d.type);
  const std::string format = el.attributeOr("format", "ascii");
  if (format == "ascii") {
    std::string_view t = el.text;
    while (true) {
      while (!t.empty() && isSpace(t.front())) t.remove_prefix(1);
      if (t.empty()) break;
      std::size_t n = 0;
      while (n < t.size() && !isSpace(t[n])) ++n;
      const std::string_view token = t.substr(0, n);
      t.remove_prefix(n);
      double v;
      std::int64_t i = 0;
      if (integer ? !parseNumber(token, i) : !parseNumber(token, v))
        throw IoError(ctx.file, what + ": '" + std::string(token.substr(0, 32)) + "' is not a valid " + type_name);
      if (integer) d.integers.push_back(i);
      else d.values.push_back(v);
    }
    return d;
  }
  std::string bytes;
  if (format == "binary") {
    Base64Reader in(el.text);
    bytes = readBlock(in, ctx, what);
  } else if (format == "appended") {
    if (!ctx.doc->has_appended) throw IoError(ctx.file, what + " is appended but the file has no <AppendedData>");
    std::size_t offset = 0;
    if (!parseNumber(el.attributeOr("offset", ""), offset) || offset > ctx.doc->appended.size())
      throw IoError(ctx.file, what + " has an invalid offset");
    const std::string_view data = ctx.doc->appended.substr(offset);
    if (ctx.doc->appended_encoding == "raw") {
      RawReader in(data);
      bytes = readBlock(in, ctx, what);
    } else if (ctx.doc->appended_encoding == "base64") {
      Base64Reader in(data);
      bytes = readBlock(in, ctx, what);
    } else {
      throw IoError(ctx.file, "unsupported AppendedData encoding '" + ctx.doc->appended_encoding + "'");
    }
  } else {
    throw IoError(ctx.file, what + " has unsupported format '" + format + "'");
  }
  const int size = scalarSize(d.type);
  if (bytes.size() % size)
    throw IoError(ctx.file, what + ": " + std::to_string(bytes.size()) + " bytes is not a whole number of " + type_name);
  const std::size_t n = bytes.size() / size;
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  if (integer) {
    d.integers.resize(n);
    loadScalars(p, d.type, ctx.big_endian, n, d.integers.data());
  } else {
    d.values.resize(n);
    loadScalars(p, d.type, ctx.big_endian, n, d.values.data());
  }
  return d;
}

std::int64_t countAttribute(const XmlElement& el, const char* key, const Context& ctx) {
  const std::string* v = el.attribute(key);
  if (!v) return 0;
  std::int64_t n = 0;
  if (!parseNumber(*v, n) || n < 0 || n > (std::int64_t{1} << 40))
    throw IoError(ctx.file, std::string("<") + el.name + "> has invalid " + key + " '" + *v + "'");
  return n;
}

const XmlElement& namedArray(const XmlElement& parent, const char* name, const Context& ctx) {
  for (const auto& c : parent.children)
    if (c.name == "DataArray" && c.attributeOr("Name", "") == name) return c;
  throw IoError(ctx.file, "<" + parent.name + "> has no DataArray '" + name + "'");
}

std::vector<std::int64_t> integerArray(const XmlElement& el, const Context& ctx, std::size_t expected,
                                       bool check_count = true) {
  Decoded d = decodeArray(el, ctx);
  const std::string what = "DataArray '" + el.attributeOr("Name", "") + "'";
  if (!scalarIsInteger(d.type)) throw IoError(ctx.file, what + " must have an integer type");
  if (check_count && d.integers.size() != expected)
    throw IoError(ctx.file, what + " has " + std::to_string(d.integers.size()) + " values, expected " +
                                std::to_string(expected));
  return std::move(d.integers);
}

// Cells from a connectivity/offsets pair; `type_of(count)` picks the VTK type.
template <class TypeOf>
void addCells(CellSoup& soup, const XmlElement& section, std::int64_t n, std::int64_t point_base,
              const std::vector<std::int64_t>* types, const Context& ctx, TypeOf type_of) {
  const auto offsets = integerArray(namedArray(section, "offsets", ctx), ctx, static_cast<std::size_t>(n));
  const auto conn = integerArray(namedArray(section, "connectivity", ctx), ctx, 0, false);
  soup.connectivity.reserve(soup.connectivity.size() + conn.size());
  soup.offsets.reserve(soup.offsets.size() + offsets.size());
  soup.types.reserve(soup.types.size() + offsets.size());
  std::int64_t begin = 0;
  for (std::int64_t c = 0; c < n; ++c) {
    const std::int64_t end = offsets[c];
    if (end < begin || end > static_cast<std::int64_t>(conn.size()))
      throw IoError(ctx.file, "<" + section.name + "> offsets are not increasing within the connectivity (cell " +
                                  std::to_string(c) + ")");
    std::int64_t type = types ? (*types)[c] : type_of(end - begin);
    if (type < 0 || type > 255) throw IoError(ctx.file, "cell " + std::to_string(c) + " has invalid type " + std::to_string(type));
    for (std::int64_t k = begin; k < end; ++k) soup.connectivity.push_back(conn[k] + point_base);
    soup.offsets.push_back(static_cast<std::int64_t>(soup.connectivity.size()));
    soup.types.push_back(static_cast<std::uint8_t>(type));
    begin = end;
  }
}

void addDataArrays(DataArrays& target, const XmlElement* section, std::size_t tuples, bool first_piece,
                   const Context& ctx) {
  if (!section) return;
  std::size_t unnamed = 0;
  for (const auto& el : section->children) {
    if (el.name != "DataArray") continue;
    const std::string type = el.attributeOr("type", "");
    if (type == "String" || type == "Bit") continue;  // not representable as numbers
    std::string name = el.attributeOr("Name", "");
    if (name.empty()) name = "array_" + std::to_string(unnamed++);
    Decoded d = decodeArray(el, ctx);
    if (d.size() != tuples * d.components)
      throw IoError(ctx.file, "<" + section->name + "> array '" + name + "' has " + std::to_string(d.size()) +
                                  " values, expected " + std::to_string(tuples) + " x " + std::to_string(d.components));
    auto it = target.find(name);
    if (it == target.end()) {
      if (!first_piece) throw IoError(ctx.file, "array '" + name + "' is missing from the first piece");
      const bool integer = scalarIsInteger(d.type);
      target.emplace(name, DataArray{d.components, std::move(d).real(), integer});
    } else {
      if (it->second.components != d.components)
        throw IoError(ctx.file, "array '" + name + "' changes component count between pieces");
      const std::vector<double> more = std::move(d).real();
      it->second.values.insert(it->second.values.end(), more.begin(), more.end());
    }
  }
}

// ---- writing ----------------------------------------------------------------------------

std::string base64(std::string_view bytes) {
  static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out((bytes.size() + 2) / 3 * 4, '=');
  const auto* in = reinterpret_cast<const unsigned char*>(bytes.data());
  char* o = out.data();
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3, o += 4) {
    const unsigned v = (in[i] << 16) | (in[i + 1] << 8) | in[i + 2];
    o[0] = digits[v >> 18];
    o[1] = digits[(v >> 12) & 63];
    o[2] = digits[(v >> 6) & 63];
    o[3] = digits[v & 63];
  }
  if (i < bytes.size()) {
    const unsigned v = (in[i] << 16) | (i + 1 < bytes.size() ? in[i + 1] << 8 : 0);
    o[0] = digits[v >> 18];
    o[1] = digits[(v >> 12) & 63];
    if (i + 1 < bytes.size()) o[2] = digits[(v >> 6) & 63];
  }
  return out;
}

void writeArray(std::string& out, const std::string& indent, const char* type, const std::string& name,
                int components, const std::string& bytes) {
  std::string header;
  storeScalar<std::uint64_t>(header, bytes.size(), false);
  out += indent + "<DataArray type=\"" + type + "\" Name=\"" + xmlEscape(name) + "\" NumberOfComponents=\"" +
         std::to_string(components) + "\" format=\"binary\">\n" + indent + "  " + base64(header);
  out += base64(bytes);
  out += "\n" + indent + "</DataArray>\n";
}

void writeData(std::string& out, const char* section, const DataArrays& arrays) {
  out += std::string("      <") + section + ">\n";
  for (const auto& [name, array] : arrays) {
    if (!array.integer)
      writeArray(out, "        ", "Float64", name, array.components, packScalars<double>(array.values, false));
    else if (fitsInt32(array.values))
      writeArray(out, "        ", "Int32", name, array.components, packScalars<std::int32_t>(array.values, false));
    else
      writeArray(out, "        ", "Int64", name, array.components, packScalars<std::int64_t>(array.values, false));
  }
  out += std::string("      </") + section + ">\n";
}

}  // namespace

CellSoup parseVtkXml(std::string_view bytes, const fs::path& file) {
  const XmlDocument doc = XmlParser(bytes, file).parse();
  if (doc.root.name != "VTKFile") throw IoError(file, "not a VTK XML file (root element is <" + doc.root.name + ">)");
  const std::string type = doc.root.attributeOr("type", "");
  if (type != "PolyData" && type != "UnstructuredGrid")
    throw IoError(file, "VTK XML type '" + type + "' is not a mesh (expected PolyData or UnstructuredGrid)");
  Context ctx{file};
  ctx.doc = &doc;
  const std::string order = doc.root.attributeOr("byte_order", "LittleEndian");
  if (order != "LittleEndian" && order != "BigEndian") throw IoError(file, "unknown byte_order '" + order + "'");
  ctx.big_endian = order == "BigEndian";
  const std::string header = doc.root.attributeOr("header_type", "UInt32");
  if (header != "UInt32" && header != "UInt64") throw IoError(file, "unsupported header_type '" + header + "'");
  ctx.header64 = header == "UInt64";
  const std::string compressor = doc.root.attributeOr("compressor", "");
  if (!compressor.empty() && compressor != "vtkZLibDataCompressor")
    throw IoError(file, "unsupported compressor '" + compressor + "' (only vtkZLibDataCompressor)");
  ctx.zlib = !compressor.empty();
  const XmlElement* dataset = doc.root.child(type);
  if (!dataset) throw IoError(file, "no <" + type + "> element");

  CellSoup soup;
  bool first = true;
  for (const auto& piece : dataset->children) {
    if (piece.name != "Piece") continue;
    const std::int64_t n_points = countAttribute(piece, "NumberOfPoints", ctx);
    const auto base = static_cast<std::int64_t>(soup.points.size());
    if (n_points > 0) {
      const XmlElement* points = piece.child("Points");
      const XmlElement* array = points ? points->child("DataArray") : nullptr;
      if (!array) throw IoError(file, "<Piece> has no <Points> array");
      Decoded d = decodeArray(*array, ctx);
      const std::size_t components = d.components;
      const std::vector<double> xyz = std::move(d).real();
      if (components != 3 || xyz.size() != static_cast<std::size_t>(n_points) * 3)
        throw IoError(file, "<Points> has " + std::to_string(xyz.size()) + " values, expected " +
                                std::to_string(n_points) + " x 3");
      soup.points.reserve(soup.points.size() + n_points);
      for (std::int64_t p = 0; p < n_points; ++p) soup.points.emplace_back(xyz[3 * p], xyz[3 * p + 1], xyz[3 * p + 2]);
    }
    const std::size_t cells_before = soup.cellCount();
    if (type == "UnstructuredGrid") {
      const std::int64_t n_cells = countAttribute(piece, "NumberOfCells", ctx);
      if (n_cells > 0) {
        const XmlElement* cells = piece.child("Cells");
        if (!cells) throw IoError(file, "<Piece> has no <Cells>");
        const auto types = integerArray(namedArray(*cells, "types", ctx), ctx, static_cast<std::size_t>(n_cells));
        addCells(soup, *cells, n_cells, base, &types, ctx, [](std::int64_t) { return 0; });
      }
    } else {
      // VTK orders PolyData cells (and their cell data) as verts, lines, polys, strips.
      const std::pair<const char*, const char*> sections[] = {
          {"Verts", "NumberOfVerts"}, {"Lines", "NumberOfLines"}, {"Polys", "NumberOfPolys"}, {"Strips", "NumberOfStrips"}};
      for (const auto& [section_name, count_name] : sections) {
        const std::int64_t n = countAttribute(piece, count_name, ctx);
        if (n == 0) continue;
        const XmlElement* section = piece.child(section_name);
        if (!section) throw IoError(file, "<Piece> says " + std::string(count_name) + "=" + std::to_string(n) + " but has no <" + section_name + ">");
        const std::string which = section_name;
        addCells(soup, *section, n, base, nullptr, ctx, [&](std::int64_t count) -> std::int64_t {
          if (which == "Verts") return count == 1 ? kVtkVertex : kVtkPolyVertex;
          if (which == "Lines") return count == 2 ? kVtkLine : kVtkPolyLine;
          if (which == "Polys") return count == 3 ? kVtkTriangle : kVtkPolygon;
          return kVtkTriangleStrip;
        });
      }
    }
    addDataArrays(soup.point_data, piece.child("PointData"), static_cast<std::size_t>(n_points), first, ctx);
    addDataArrays(soup.cell_data, piece.child("CellData"), soup.cellCount() - cells_before, first, ctx);
    first = false;
  }
  if (first) throw IoError(file, "no <Piece> in <" + type + ">");
  return soup;
}

std::string formatVtkXml(const CellSoup& soup, bool poly_data) {
  const std::size_t n_cells = soup.cellCount();
  std::string out = "<?xml version=\"1.0\"?>\n";
  std::size_t data_bytes = soup.points.size() * 24 + soup.connectivity.size() * 8 + n_cells * 9 + 4096;
  for (const auto* arrays : {&soup.point_data, &soup.cell_data})
    for (const auto& [name, array] : *arrays) data_bytes += array.values.size() * 8 + 256;
  out.reserve(data_bytes / 3 * 4 + 4096);
  const char* type = poly_data ? "PolyData" : "UnstructuredGrid";
  out += std::string("<VTKFile type=\"") + type + "\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n";
  out += std::string("  <") + type + ">\n";
  out += "    <Piece NumberOfPoints=\"" + std::to_string(soup.points.size()) + "\" ";
  out += poly_data ? "NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"" + std::to_string(n_cells) + "\">\n"
                   : "NumberOfCells=\"" + std::to_string(n_cells) + "\">\n";
  writeData(out, "PointData", soup.point_data);
  writeData(out, "CellData", soup.cell_data);
  std::vector<double> xyz;
  xyz.reserve(soup.points.size() * 3);
  for (const auto& p : soup.points) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
  out += "      <Points>\n";
  writeArray(out, "        ", "Float64", "Points", 3, packScalars<double>(xyz, false));
  out += "      </Points>\n";
  const char* section = poly_data ? "Polys" : "Cells";
  out += std::string("      <") + section + ">\n";
  writeArray(out, "        ", "Int64", "connectivity", 1, packScalars<std::int64_t>(soup.connectivity, false));
  // VTK offsets name where each cell ends: drop the leading zero.
  const std::vector<std::int64_t> ends(soup.offsets.begin() + 1, soup.offsets.end());
  writeArray(out, "        ", "Int64", "offsets", 1, packScalars<std::int64_t>(ends, false));
  if (!poly_data) writeArray(out, "        ", "UInt8", "types", 1, packScalars<std::uint8_t>(soup.types, false));
  out += std::string("      </") + section + ">\n";
  out += "    </Piece>\n";
  out += std::string("  </") + type + ">\n</VTKFile>\n";
  return out;
}

}  // namespace arteria::detail
