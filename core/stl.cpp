// STL, ASCII and binary. STL stores each facet with its own three vertices, so vertices
// with identical coordinates are merged on read to recover the topology.
#include <algorithm>
#include <cctype>
#include <Eigen/Geometry>
#include <unordered_map>

#include "core/detail_mesh_io.hpp"

namespace arteria::detail {
namespace {

struct VertexMerger {
  struct Hash {
    std::size_t operator()(const std::array<double, 3>& k) const {
      std::size_t h = 1469598103934665603ull;
      for (double v : k) {
        std::uint64_t bits;
        std::memcpy(&bits, &v, 8);
        h = (h ^ bits) * 1099511628211ull;
        h ^= h >> 29;
      }
      return h;
    }
  };
  CellSoup soup;
  std::unordered_map<std::array<double, 3>, std::int64_t, Hash> index;
  std::size_t dropped = 0;

  std::int64_t vertex(double x, double y, double z) {
    // + 0.0 folds -0 into +0, which compare equal but hash differently.
    const std::array<double, 3> key{x + 0.0, y + 0.0, z + 0.0};
    auto [it, inserted] = index.emplace(key, static_cast<std::int64_t>(soup.points.size()));
    if (inserted) soup.points.emplace_back(x, y, z);
    return it->second;
  }
  void facet(const std::int64_t v[3]) {
    // A facet whose corners coincide has no area and no place in the topology.
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) {
      ++dropped;
      return;
    }
    soup.addCell(kVtkTriangle, v, 3);
  }
};

CellSoup parseBinary(std::string_view s, std::uint32_t n) {
  VertexMerger m;
  m.soup.connectivity.reserve(3 * std::size_t{n});
  m.soup.offsets.reserve(std::size_t{n} + 1);
  m.soup.types.reserve(n);
  m.index.reserve(n / 2 + 3);
  const auto* p = reinterpret_cast<const unsigned char*>(s.data()) + 84;
  for (std::uint32_t f = 0; f < n; ++f, p += 50) {
    std::int64_t v[3];
    for (int k = 0; k < 3; ++k) {
      const unsigned char* c = p + 12 + 12 * k;
      v[k] = m.vertex(loadScalar(c, Scalar::Float32, false), loadScalar(c + 4, Scalar::Float32, false),
                      loadScalar(c + 8, Scalar::Float32, false));
    }
    m.facet(v);
  }
  return std::move(m.soup);
}

CellSoup parseAscii(std::string_view s, const fs::path& file) {
  VertexMerger m;
  std::size_t pos = 0;
  auto fail = [&](const std::string& what) {
    const auto line = 1 + std::count(s.begin(), s.begin() + std::min(pos, s.size()), '\n');
    throw IoError(file, "ASCII STL line " + std::to_string(line) + ": " + what);
  };
  auto token = [&]() {
    while (pos < s.size() && isSpace(s[pos])) ++pos;
    const std::size_t start = pos;
    while (pos < s.size() && !isSpace(s[pos])) ++pos;
    return lowerAscii(s.substr(start, pos - start));
  };
  auto skipLine = [&]() {
    while (pos < s.size() && s[pos] != '\n') ++pos;
  };
  auto number = [&]() {
    const std::string t = token();
    double v;
    if (!parseNumber(t, v)) fail("expected a number, got '" + t.substr(0, 40) + "'");
    return v;
  };
  std::vector<std::int64_t> loop;
  bool in_solid = false, in_facet = false;
  while (true) {
    const std::string t = token();
    if (t.empty()) break;
    if (t == "solid" && !in_solid) {
      in_solid = true;
      skipLine();
    } else if (t == "endsolid" && in_solid && !in_facet) {
      in_solid = false;
      skipLine();
    } else if (t == "facet" && in_solid && !in_facet) {
      in_facet = true;
      loop.clear();
      if (token() != "normal") fail("expected 'normal' after 'facet'");
      for (int k = 0; k < 3; ++k) number();
    } else if (t == "outer" && in_facet) {
      if (token() != "loop") fail("expected 'loop' after 'outer'");
    } else if (t == "vertex" && in_facet) {
      const double x = number(), y = number(), z = number();
      loop.push_back(m.vertex(x, y, z));
    } else if (t == "endloop" && in_facet) {
    } else if (t == "endfacet" && in_facet) {
      if (loop.size() != 3) fail("facet has " + std::to_string(loop.size()) + " vertices, expected 3");
      m.facet(loop.data());
      in_facet = false;
    } else {
      fail("unexpected '" + t.substr(0, 40) + "'");
    }
  }
  if (in_facet || in_solid) fail("truncated (missing " + std::string(in_facet ? "endfacet" : "endsolid") + ")");
  return std::move(m.soup);
}

bool startsWithSolid(std::string_view s) {
  while (!s.empty() && isSpace(s.front())) s.remove_prefix(1);
  if (s.size() < 5) return false;
  return lowerAscii(s.substr(0, 5)) == "solid";
}

// Binary files may start with "solid" too; real ASCII has no NUL bytes and says "facet"
// (or is an empty solid).
bool looksAscii(std::string_view s) {
  const std::string_view head = s.substr(0, 1024);
  if (head.find('\0') != std::string_view::npos) return false;
  return head.find("facet") != std::string_view::npos || head.find("endsolid") != std::string_view::npos;
}

}  // namespace

CellSoup parseStl(std::string_view s, const fs::path& file) {
  const bool solid = startsWithSolid(s);
  if (s.size() >= 84) {
    const auto n = static_cast<std::uint32_t>(loadInteger(reinterpret_cast<const unsigned char*>(s.data()) + 80, Scalar::UInt32, false));
    const bool size_matches = s.size() == 84 + 50 * static_cast<std::uint64_t>(n);
    if (size_matches && !(solid && looksAscii(s))) return parseBinary(s, n);
    if (!solid || s.substr(0, 1024).find('\0') != std::string_view::npos)
      throw IoError(file, "binary STL of " + std::to_string(s.size()) + " bytes does not hold the " + std::to_string(n) +
                              " triangles its header announces (84 + 50 x " + std::to_string(n) + " bytes): truncated or not an STL file");
  } else if (!solid) {
    throw IoError(file, "not an STL file (too short for binary, no 'solid' keyword)");
  }
  return parseAscii(s, file);
}

std::string formatStl(const TriangleMesh& mesh) {
  std::string out = "arteria binary STL, LPS mm";
  out.reserve(84 + 50 * mesh.cells.size());
  out.resize(80, ' ');
  storeScalar<std::uint32_t>(out, static_cast<std::uint32_t>(mesh.cells.size()), false);
  for (const auto& c : mesh.cells) {
    const Vec3& a = mesh.points[c[0]];
    const Vec3& b = mesh.points[c[1]];
    const Vec3& d = mesh.points[c[2]];
    Vec3 normal = (b - a).cross(d - a);
    if (normal.norm() > 0) normal.normalize();
    for (const Vec3* v : std::array<const Vec3*, 4>{&normal, &a, &b, &d})
      for (int k = 0; k < 3; ++k) storeScalar<float>(out, static_cast<float>((*v)[k]), false);
    storeScalar<std::uint16_t>(out, 0, false);
  }
  return out;
}

}  // namespace arteria::detail
