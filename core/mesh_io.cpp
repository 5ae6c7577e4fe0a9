#include "core/mesh_io.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/atomic_file.hpp"
#include "core/csv.hpp"
#include "core/detail_mesh_io.hpp"
#include "core/hdf5.hpp"

namespace arteria {
namespace detail {

std::string readWholeFile(const fs::path& file) {
  std::error_code ec;
  const auto status = fs::status(file, ec);
  if (!fs::exists(status)) throw IoError(file, "no such file");
  if (fs::is_directory(status)) throw IoError(file, "is a directory, not a file");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError(file, std::string("cannot open: ") + std::strerror(errno));
  in.seekg(0, std::ios::end);
  const auto size = static_cast<std::streamoff>(in.tellg());
  in.seekg(0, std::ios::beg);
  std::string bytes(size > 0 ? static_cast<std::size_t>(size) : 0, '\0');
  if (!in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()))) throw IoError(file, "read failed");
  if (bytes.empty()) throw IoError(file, "file is empty");
  return bytes;
}

namespace {

// Topological dimension of a VTK cell type, -1 if unknown.
int cellDimension(int type) {
  switch (type) {
    case 1: case 2: return 0;
    case 3: case 4: case 21: case 35: case 68: case 75: return 1;
    case 5: case 6: case 7: case 8: case 9: case 22: case 23: case 28: case 30: case 34:
    case 36: case 69: case 70: case 76: case 77: return 2;
    case 10: case 11: case 12: case 13: case 14: case 15: case 16: case 24: case 25: case 26:
    case 27: case 29: case 31: case 32: case 33: case 37: case 41: case 42: case 71: case 72:
    case 73: case 74: case 78: case 79: case 80: case 81: return 3;
    default: return -1;
  }
}

std::string cellTypeName(int type) {
  switch (type) {
    case 6: return "triangle strip";
    case 7: return "polygon";
    case 8: return "pixel";
    case 9: return "quad";
    case 10: return "tetrahedron";
    case 11: return "voxel";
    case 12: return "hexahedron";
    case 13: return "wedge";
    case 14: return "pyramid";
    case 22: return "quadratic triangle";
    case 24: return "quadratic tetrahedron";
    case 42: return "polyhedron";
    default: return "cell";
  }
}

}  // namespace

template <int N>
SimplexMesh<N> toSimplexMesh(CellSoup&& soup, const fs::path& file) {
  const int want_type = N == 3 ? kVtkTriangle : kVtkTetra;
  const int want_dim = N == 3 ? 2 : 3;
  const char* what = N == 3 ? "triangles" : "tetrahedra";
  const std::size_t n_cells = soup.cellCount();
  if (soup.offsets.size() != n_cells + 1)
    throw IoError(file, "inconsistent cell offsets");
  SimplexMesh<N> mesh;
  std::vector<std::size_t> kept;
  std::size_t skipped = 0;
  const auto n_points = static_cast<std::int64_t>(soup.points.size());
  for (std::size_t c = 0; c < n_cells; ++c) {
    const int type = soup.types[c];
    const std::int64_t begin = soup.offsets[c], end = soup.offsets[c + 1];
    const std::int64_t count = end - begin;
    const int dim = cellDimension(type);
    const std::string where = "cell " + std::to_string(c);
    if (dim < 0) throw IoError(file, where + " has unsupported VTK cell type " + std::to_string(type));
    if (dim < want_dim) {
      ++skipped;
      continue;
    }
    if (type == kVtkPolygon && N == 3 && count != 3)
      throw IoError(file, where + " is a polygon with " + std::to_string(count) +
                              " vertices; only triangles are supported (triangulate it first)");
    if (type != want_type && !(N == 3 && type == kVtkPolygon))
      throw IoError(file, where + " is a " + cellTypeName(type) + " (VTK type " +
                              std::to_string(type) + "); only " + what + " are supported");
    if (count != N)
      throw IoError(file, where + " has " + std::to_string(count) + " nodes, expected " +
                              std::to_string(N));
    std::array<int, N> cell;
    for (int a = 0; a < N; ++a) {
      const std::int64_t p = soup.connectivity[begin + a];
      if (p < 0 || p >= n_points)
        throw IoError(file, where + " refers to point " + std::to_string(p) + " of " +
                                std::to_string(n_points));
      cell[a] = static_cast<int>(p);
    }
    mesh.cells.push_back(cell);
    kept.push_back(c);
  }
  if (mesh.cells.empty())
    throw IoError(file, std::string("holds no ") + what +
                            (skipped ? " (only lower-dimensional cells)" : ""));
  mesh.points = std::move(soup.points);
  mesh.point_data = std::move(soup.point_data);
  for (auto& [name, array] : soup.cell_data) {
    if (array.tupleCount() != n_cells || array.values.size() != n_cells * array.components)
      throw IoError(file, "cell data '" + name + "' has " + std::to_string(array.tupleCount()) +
                              " tuples for " + std::to_string(n_cells) + " cells");
    DataArray out{array.components, {}, array.integer};
    out.values.reserve(kept.size() * array.components);
    for (std::size_t c : kept)
      out.values.insert(out.values.end(), array.values.begin() + c * array.components,
                        array.values.begin() + (c + 1) * array.components);
    mesh.cell_data.emplace(name, std::move(out));
  }
  if (auto problem = validateMesh(mesh); !problem.empty()) throw IoError(file, problem);
  return mesh;
}

template <int N>
CellSoup toCellSoup(const SimplexMesh<N>& mesh) {
  CellSoup soup;
  soup.points = mesh.points;
  soup.connectivity.reserve(mesh.cells.size() * N);
  soup.offsets.reserve(mesh.cells.size() + 1);
  for (const auto& cell : mesh.cells) {
    std::int64_t nodes[N];
    for (int a = 0; a < N; ++a) nodes[a] = cell[a];
    soup.addCell(N == 3 ? kVtkTriangle : kVtkTetra, nodes, N);
  }
  soup.point_data = mesh.point_data;
  soup.cell_data = mesh.cell_data;
  return soup;
}

template SimplexMesh<3> toSimplexMesh<3>(CellSoup&&, const fs::path&);
template SimplexMesh<4> toSimplexMesh<4>(CellSoup&&, const fs::path&);
template CellSoup toCellSoup<3>(const SimplexMesh<3>&);
template CellSoup toCellSoup<4>(const SimplexMesh<4>&);

std::vector<Vec3> parsePointsCsv(std::string_view bytes, const fs::path& file) {
  const CsvTable t = parseCsv(bytes, file);
  int column[3];
  for (int a = 0; a < 3; ++a)
    if ((column[a] = t.column(std::string(1, static_cast<char>('x' + a)))) < 0)
      throw IoError(file, "header must name the columns x,y,z");
  std::vector<Vec3> points(t.rows.size());
  for (std::size_t r = 0; r < t.rows.size(); ++r)
    for (int a = 0; a < 3; ++a) points[r][a] = t.number(r, column[a]);
  return points;
}

}  // namespace detail

namespace {

using detail::CellSoup;
namespace fs = std::filesystem;

std::string lowerExtension(const fs::path& path) { return detail::lowerAscii(path.extension().string()); }

CellSoup parseByExtension(const fs::path& path, bool surface) {
  const std::string ext = lowerExtension(path);
  const bool xml = ext == ".vtp" || ext == ".vtu", legacy = ext == ".vtk";
  const bool stl = surface && ext == ".stl", ply = surface && ext == ".ply";
  if (!xml && !legacy && !stl && !ply)
    throw IoError(path, "unknown " + std::string(surface ? "surface" : "volume mesh") + " format '" + ext +
                            (surface ? "' (expected .vtp, .vtu, .vtk, .stl or .ply)" : "' (expected .vtu, .vtp or .vtk)"));
  const std::string bytes = detail::readWholeFile(path);
  if (xml) return detail::parseVtkXml(bytes, path);
  if (legacy) return detail::parseVtkLegacy(bytes, path);
  if (stl) return detail::parseStl(bytes, path);
  return detail::parsePly(bytes, path);
}

template <int N>
void checkWritable(const fs::path& path, const SimplexMesh<N>& mesh) {
  if (auto problem = validateMesh(mesh); !problem.empty())
    throw InvalidInput("mesh for '" + path.string() + "'", problem);
}

}  // namespace

TriangleMesh readSurface(const fs::path& path) {
  return detail::toSimplexMesh<3>(parseByExtension(path, true), path);
}

TetMesh readVolumeMesh(const fs::path& path) {
  return detail::toSimplexMesh<4>(parseByExtension(path, false), path);
}

void writeSurface(const fs::path& path, const TriangleMesh& mesh) {
  const std::string ext = lowerExtension(path);
  std::string content;
  if (ext == ".vtp" || ext == ".vtu" || ext == ".vtk") {
    checkWritable(path, mesh);
    const CellSoup soup = detail::toCellSoup(mesh);
    content = ext == ".vtk" ? detail::formatVtkLegacy(soup, true) : detail::formatVtkXml(soup, ext == ".vtp");
  } else if (ext == ".stl") {
    checkWritable(path, mesh);
    content = detail::formatStl(mesh);
  } else if (ext == ".ply") {
    checkWritable(path, mesh);
    content = detail::formatPly(mesh);
  } else {
    throw IoError(path, "unknown surface format '" + ext + "' (expected .vtp, .vtu, .vtk, .stl or .ply)");
  }
  writeFileAtomically(path, content);
}

void writeVolumeMesh(const fs::path& path, const TetMesh& mesh) {
  const std::string ext = lowerExtension(path);
  if (ext != ".vtu" && ext != ".vtk")
    throw IoError(path, "unknown volume mesh format '" + ext + "' (expected .vtu or .vtk)");
  checkWritable(path, mesh);
  const CellSoup soup = detail::toCellSoup(mesh);
  writeFileAtomically(path, ext == ".vtk" ? detail::formatVtkLegacy(soup, false) : detail::formatVtkXml(soup, false));
}

std::vector<Vec3> readPointsCsv(const fs::path& path) {
  return detail::parsePointsCsv(detail::readWholeFile(path), path);
}

void writePointsCsv(const fs::path& path, const std::vector<Vec3>& points) {
  std::string out = "x,y,z\n";
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite())
      throw InvalidInput("points for '" + path.string() + "'", "point " + std::to_string(i) + " is not finite");
    out += detail::formatDouble(points[i].x()) + ',' + detail::formatDouble(points[i].y()) + ',' +
           detail::formatDouble(points[i].z()) + '\n';
  }
  writeFileAtomically(path, out);
}

namespace {

std::string checkSeries(const SurfaceSeries& s) {
  if (s.points.empty()) return "has no frames";
  if (s.time_s.size() != s.points.size())
    return std::to_string(s.time_s.size()) + " times for " + std::to_string(s.points.size()) + " frames";
  for (std::size_t f = 0; f < s.points.size(); ++f) {
    if (s.points[f].size() != s.points[0].size())
      return "frame " + std::to_string(f) + " has " + std::to_string(s.points[f].size()) +
             " nodes, frame 0 has " + std::to_string(s.points[0].size());
    TriangleMesh m;
    m.points = s.points[f];
    if (f == 0) m.cells = s.triangles;
    if (auto problem = validateMesh(m); !problem.empty()) return "frame " + std::to_string(f) + ": " + problem;
    if (!std::isfinite(s.time_s[f])) return "time of frame " + std::to_string(f) + " is not finite";
  }
  return {};
}

std::string xdmfFor(const std::string& h5_name, const SurfaceSeries& s) {
  const std::string nodes = std::to_string(s.points[0].size());
  const std::string tris = std::to_string(s.triangles.size());
  const std::string frames = std::to_string(s.frameCount());
  std::ostringstream x;
  x << "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
    << "<Xdmf Version=\"3.0\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n"
    << "  <Domain>\n"
    << "    <Grid Name=\"surfaces\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t f = 0; f < s.frameCount(); ++f) {
    // Geometry is a hyperslab of the one points dataset, so the HDF5 file stays the
    // single copy of the data and the XDMF file stays small.
    x << "      <Grid Name=\"frame_" << f << "\" GridType=\"Uniform\">\n"
      << "        <Time Value=\"" << detail::formatDouble(s.time_s[f]) << "\"/>\n"
      << "        <Topology TopologyType=\"Triangle\" NumberOfElements=\"" << tris << "\">\n"
      << "          <DataItem Dimensions=\"" << tris << " 3\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">"
      << h5_name << ":/triangles</DataItem>\n"
      << "        </Topology>\n"
      << "        <Geometry GeometryType=\"XYZ\">\n"
      << "          <DataItem ItemType=\"HyperSlab\" Dimensions=\"1 " << nodes << " 3\" Type=\"HyperSlab\">\n"
      << "            <DataItem Dimensions=\"3 3\" Format=\"XML\">" << f << " 0 0 1 1 1 1 " << nodes << " 3</DataItem>\n"
      << "            <DataItem Dimensions=\"" << frames << " " << nodes << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
      << h5_name << ":/points</DataItem>\n"
      << "          </DataItem>\n"
      << "        </Geometry>\n"
      << "      </Grid>\n";
  }
  x << "    </Grid>\n  </Domain>\n</Xdmf>\n";
  return x.str();
}

}  // namespace

void writeSurfaceSeries(const fs::path& h5_path, const SurfaceSeries& series) {
  if (auto problem = checkSeries(series); !problem.empty())
    throw InvalidInput("surface series for '" + h5_path.string() + "'", problem);
  const std::size_t frames = series.frameCount(), nodes = series.points[0].size();
  std::vector<double> xyz;
  xyz.reserve(frames * nodes * 3);
  for (const auto& frame : series.points)
    for (const auto& p : frame) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
  std::vector<std::int32_t> tri;
  tri.reserve(series.triangles.size() * 3);
  for (const auto& t : series.triangles) tri.insert(tri.end(), t.begin(), t.end());
  writeAtomically(h5_path, [&](const fs::path& tmp) {
    try {
      H5File file(tmp, H5File::Mode::Create);
      file.write("points", {frames, nodes, 3}, xyz.data());
      file.write("triangles", {series.triangles.size(), 3}, tri.data());
      file.write("time", {frames}, series.time_s.data());
      file.setAttribute("frame", "LPS");
      file.setAttribute("units", "points mm, time s");
    } catch (const IoError& e) {
      throw IoError(h5_path, e.problem());  // name the target, not the temporary
    }
  });
  fs::path xdmf_path = h5_path;
  xdmf_path.replace_extension(".xdmf");
  writeFileAtomically(xdmf_path, xdmfFor(detail::xmlEscape(h5_path.filename().string()), series));
}

SurfaceSeries readSurfaceSeries(const fs::path& h5_path) {
  const H5File file(h5_path, H5File::Mode::Read);
  for (const char* name : {"points", "triangles", "time"})
    if (!file.has(name)) throw IoError(h5_path, std::string("no dataset '") + name + "'");
  const auto xyz = file.readDouble("points");
  const auto tri = file.readInt("triangles");
  const auto time = file.readDouble("time");
  if (xyz.shape.size() != 3 || xyz.shape[2] != 3)
    throw IoError(h5_path, "dataset 'points' must be frames x nodes x 3");
  if (tri.shape.size() != 2 || tri.shape[1] != 3)
    throw IoError(h5_path, "dataset 'triangles' must be M x 3");
  if (time.shape.size() != 1 || time.shape[0] != xyz.shape[0])
    throw IoError(h5_path, "dataset 'time' must have one value per frame (" + std::to_string(xyz.shape[0]) + ")");
  SurfaceSeries s;
  const std::size_t frames = xyz.shape[0], nodes = xyz.shape[1];
  s.points.assign(frames, std::vector<Vec3>(nodes));
  for (std::size_t f = 0; f < frames; ++f)
    for (std::size_t n = 0; n < nodes; ++n) {
      const double* p = &xyz.values[(f * nodes + n) * 3];
      s.points[f][n] = Vec3(p[0], p[1], p[2]);
    }
  s.triangles.resize(tri.shape[0]);
  for (std::size_t t = 0; t < tri.shape[0]; ++t)
    for (int a = 0; a < 3; ++a) {
      const std::int64_t v = tri.values[t * 3 + a];
      if (v < 0 || v >= static_cast<std::int64_t>(nodes))
        throw IoError(h5_path, "triangle " + std::to_string(t) + " refers to node " + std::to_string(v) + " of " + std::to_string(nodes));
      s.triangles[t][a] = static_cast<int>(v);
    }
  s.time_s = time.values;
  if (auto problem = checkSeries(s); !problem.empty()) throw IoError(h5_path, problem);
  return s;
}

}  // namespace arteria
