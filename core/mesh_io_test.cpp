#include "core/mesh_io.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/detail_mesh_io.hpp"
#include "core/detail_mesh_test_util.hpp"
#include "core/error.hpp"
#include "core/hdf5.hpp"

namespace arteria {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path testDir() { return test::testDir("arteria_mesh_io"); }
bool oracle(const std::string& args) { return test::meshOracle(args); }

// One python start for many oracle commands (starting python costs about a second).
bool oracleBatch(const fs::path& dir, const std::vector<std::string>& jobs) {
  std::ofstream out(dir / "jobs.txt");
  for (const auto& job : jobs) out << job << "\n";
  out.close();
  return oracle("batch " + (dir / "jobs.txt").string());
}

json loadJson(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

void writeBytes(const fs::path& p, std::string_view bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string readBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A 4 x 3 grid of points, slightly warped so coordinates are not round numbers.
TriangleMesh makeSurface(bool float_exact = false) {
  TriangleMesh m;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 4; ++i) {
      const double warp = float_exact ? 0.25 * ((i * j) % 3) : std::sin(0.7 * i + 0.3 * j) / 3.0;
      m.points.emplace_back(1.5 * i - 2.0, 0.75 * j + (float_exact ? 0.125 : 0.1), warp);
    }
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 3; ++i) {
      const int a = j * 4 + i;
      m.cells.push_back({a, a + 1, a + 5});
      m.cells.push_back({a, a + 5, a + 4});
    }
  if (float_exact) return m;
  const int n = static_cast<int>(m.points.size()), c = static_cast<int>(m.cells.size());
  DataArray pressure, velocity{3, {}, false}, node_label{1, {}, true}, region{1, {}, true}, thickness, normal{3, {}, false};
  for (int p = 0; p < n; ++p) {
    pressure.values.push_back(100.0 / (p + 3));
    for (int a = 0; a < 3; ++a) velocity.values.push_back(std::cos(p + a) * 1e-3);
    node_label.values.push_back(p % 2 ? -p : 7 * p);
  }
  for (int k = 0; k < c; ++k) {
    region.values.push_back(k % 4 + 1);
    thickness.values.push_back(1.0 + k / 7.0);
    for (int a = 0; a < 3; ++a) normal.values.push_back(a == 2 ? 1.0 : k * 0.01);
  }
  m.point_data = {{"pressure", pressure}, {"velocity", velocity}, {"node_label", node_label}};
  m.cell_data = {{"region", region}, {"thickness", thickness}, {"normal", normal}};
  return m;
}

// The unit cube split into 6 tetrahedra, scaled and moved.
TetMesh makeVolume() {
  TetMesh m;
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) m.points.emplace_back(x * 2.5 + 0.1, y * 2.5 / 3.0, z * 1.1 - 5.0);
  m.cells = {{0, 1, 3, 7}, {0, 1, 7, 5}, {0, 5, 7, 4}, {0, 3, 2, 7}, {0, 2, 6, 7}, {0, 6, 4, 7}};
  DataArray temperature, tag{1, {}, true}, stress{6, {}, false};
  for (int p = 0; p < 8; ++p) temperature.values.push_back(37.0 + p / 9.0);
  for (int c = 0; c < 6; ++c) {
    tag.values.push_back(c < 3 ? 1 : 2);
    for (int k = 0; k < 6; ++k) stress.values.push_back(c * 10.0 + k / 3.0);
  }
  m.point_data = {{"temperature", temperature}};
  m.cell_data = {{"tag", tag}, {"stress", stress}};
  return m;
}

template <int N>
void expectSame(const SimplexMesh<N>& a, const SimplexMesh<N>& b, bool with_data = true) {
  ASSERT_EQ(a.points.size(), b.points.size());
  for (std::size_t p = 0; p < a.points.size(); ++p) EXPECT_EQ(a.points[p], b.points[p]) << "point " << p;
  EXPECT_EQ(a.cells, b.cells);
  if (!with_data) return;
  for (const auto* pair : {&a.point_data, &a.cell_data}) {
    const auto& other = pair == &a.point_data ? b.point_data : b.cell_data;
    ASSERT_EQ(pair->size(), other.size());
    for (const auto& [name, array] : *pair) {
      ASSERT_TRUE(other.count(name)) << name;
      const DataArray& o = other.at(name);
      EXPECT_EQ(array.components, o.components) << name;
      EXPECT_EQ(array.integer, o.integer) << name;
      EXPECT_EQ(array.values, o.values) << name;
    }
  }
}

// Data arrays of `json` (a mesh_oracle.py dump); PLY splits multi-component arrays into name_k.
std::vector<std::vector<double>> jsonArray(const json& arrays, const std::string& name, int components) {
  if (arrays.contains(name)) return arrays[name].get<std::vector<std::vector<double>>>();
  std::vector<std::vector<double>> out;
  for (int c = 0; c < components; ++c) {
    const auto column = arrays.at(name + "_" + std::to_string(c)).get<std::vector<std::vector<double>>>();
    out.resize(column.size());
    for (std::size_t t = 0; t < column.size(); ++t) out[t].push_back(column[t][0]);
  }
  return out;
}

template <int N>
void expectMatchesJson(const SimplexMesh<N>& mesh, const json& j, double tol = 0, bool with_data = true) {
  const auto points = j["points"].get<std::vector<std::vector<double>>>();
  ASSERT_EQ(points.size(), mesh.points.size());
  for (std::size_t p = 0; p < points.size(); ++p)
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(points[p][a], mesh.points[p][a], tol) << "point " << p;
  const char* type = N == 3 ? "triangle" : "tetra";
  ASSERT_TRUE(j["cells"].contains(type));
  const auto cells = j["cells"][type].get<std::vector<std::vector<int>>>();
  ASSERT_EQ(cells.size(), mesh.cells.size());
  for (std::size_t c = 0; c < cells.size(); ++c)
    for (int a = 0; a < N; ++a) EXPECT_EQ(cells[c][a], mesh.cells[c][a]) << "cell " << c;
  if (!with_data) return;
  for (const auto* pair : {&mesh.point_data, &mesh.cell_data}) {
    const json& arrays = pair == &mesh.point_data ? j["point_data"] : j["cell_data"];
    for (const auto& [name, array] : *pair) {
      const auto values = jsonArray(arrays, name, array.components);
      ASSERT_EQ(values.size(), array.tupleCount()) << name;
      for (std::size_t t = 0; t < values.size(); ++t) {
        ASSERT_EQ(values[t].size(), static_cast<std::size_t>(array.components)) << name;
        for (int c = 0; c < array.components; ++c)
          EXPECT_EQ(values[t][c], array.values[t * array.components + c]) << name << " tuple " << t;
      }
      if (j["integer"].contains(name)) {
        EXPECT_EQ(j["integer"][name].template get<bool>(), array.integer) << name;
      }
    }
  }
}

// Expects IoError whose message names `file` and contains `fragment`.
template <class F>
void expectIoError(F&& f, const fs::path& file, const std::string& fragment) {
  try {
    f();
    ADD_FAILURE() << "no IoError for " << file << " (expected '" << fragment << "')";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

// ---- round trips ------------------------------------------------------------------------

TEST(MeshIo, SurfaceRoundTripKeepsPointsCellsAndData) {
  const auto dir = testDir();
  const TriangleMesh mesh = makeSurface();
  for (const char* ext : {".vtp", ".vtu", ".vtk", ".ply"}) {
    SCOPED_TRACE(ext);
    const fs::path file = dir / (std::string("surface") + ext);
    writeSurface(file, mesh);
    expectSame(mesh, readSurface(file));
  }
}

TEST(MeshIo, StlRoundTripKeepsFloatPointsAndTopology) {
  const auto dir = testDir();
  const TriangleMesh mesh = makeSurface(true);
  writeSurface(dir / "s.stl", mesh);
  EXPECT_EQ(fs::file_size(dir / "s.stl"), 84u + 50u * mesh.cells.size());
  // Every point is used, and points come back in first-use order: compare through cells.
  const TriangleMesh back = readSurface(dir / "s.stl");
  ASSERT_EQ(back.points.size(), mesh.points.size());
  ASSERT_EQ(back.cells.size(), mesh.cells.size());
  for (std::size_t c = 0; c < mesh.cells.size(); ++c)
    for (int a = 0; a < 3; ++a) EXPECT_EQ(back.points[back.cells[c][a]], mesh.points[mesh.cells[c][a]]);
}

TEST(MeshIo, VolumeRoundTripKeepsPointsCellsAndData) {
  const auto dir = testDir();
  const TetMesh mesh = makeVolume();
  for (const char* ext : {".vtu", ".vtk"}) {
    SCOPED_TRACE(ext);
    const fs::path file = dir / (std::string("volume") + ext);
    writeVolumeMesh(file, mesh);
    expectSame(mesh, readVolumeMesh(file));
  }
}

TEST(MeshIo, ChainThroughEveryFormatIsLossless) {
  const auto dir = testDir();
  const TriangleMesh mesh = makeSurface();
  TriangleMesh current = mesh;
  for (const char* ext : {".vtk", ".ply", ".vtu", ".vtp", ".vtk"}) {
    const fs::path file = dir / (std::string("chain") + ext);
    writeSurface(file, current);
    current = readSurface(file);
  }
  expectSame(mesh, current);
}

TEST(MeshIo, LargeIntegerTagsUseInt64) {
  const auto dir = testDir();
  TetMesh mesh = makeVolume();
  mesh.cell_data["big"] = DataArray{1, {5e9, -5e9, 1, 2, 3, 4}, true};
  for (const char* ext : {".vtu", ".vtk"}) {
    writeVolumeMesh(dir / (std::string("big") + ext), mesh);
    expectSame(mesh, readVolumeMesh(dir / (std::string("big") + ext)));
  }
}

TEST(MeshIo, WritersAreAtomicAndRejectBrokenMeshes) {
  const auto dir = testDir();
  TriangleMesh bad = makeSurface();
  bad.cells[2][1] = 99;
  EXPECT_THROW(writeSurface(dir / "bad.vtp", bad), InvalidInput);
  EXPECT_TRUE(fs::is_empty(dir));  // no file, no temporary left behind
  EXPECT_THROW(writeSurface(dir / "x.obj", makeSurface()), IoError);
}

// ---- the project's files read by meshio (an independent reader) --------------------------

TEST(MeshIoOracle, MeshioReadsWhatWeWrite) {
  const auto dir = testDir();
  const TriangleMesh surface = makeSurface(), exact = makeSurface(true);
  // meshio 5's binary PLY reader reads face properties column by column (a meshio bug),
  // so its check of our PLY goes without cell data; the round-trip tests cover it.
  TriangleMesh ply_surface = surface;
  ply_surface.cell_data.clear();
  const TetMesh volume = makeVolume();
  const std::vector<std::string> surfaces = {".vtp", ".vtk", ".ply", ".vtu"}, volumes = {".vtu", ".vtk"};
  std::vector<std::string> jobs;
  auto job = [&](const fs::path& file) { jobs.push_back("read " + file.string() + " " + file.string() + ".json"); };
  for (const auto& ext : surfaces) {
    writeSurface(dir / ("surface" + ext), ext == ".ply" ? ply_surface : surface);
    job(dir / ("surface" + ext));
  }
  for (const auto& ext : volumes) {
    writeVolumeMesh(dir / ("volume" + ext), volume);
    job(dir / ("volume" + ext));
  }
  writeSurface(dir / "s.stl", exact);
  job(dir / "s.stl");
  ASSERT_TRUE(oracleBatch(dir, jobs));
  for (const auto& ext : surfaces) {
    SCOPED_TRACE(ext);
    expectMatchesJson(ext == ".ply" ? ply_surface : surface, loadJson(dir / ("surface" + ext + ".json")));
  }
  for (const auto& ext : volumes) {
    SCOPED_TRACE(ext);
    expectMatchesJson(volume, loadJson(dir / ("volume" + ext + ".json")));
  }
  // meshio does not merge STL vertices; check the facets' corners.
  const json j = loadJson(dir / "s.stl.json");
  const auto pts = j["points"].get<std::vector<std::vector<double>>>();
  const auto tris = j["cells"]["triangle"].get<std::vector<std::vector<int>>>();
  ASSERT_EQ(tris.size(), exact.cells.size());
  for (std::size_t c = 0; c < tris.size(); ++c)
    for (int a = 0; a < 3; ++a)
      for (int k = 0; k < 3; ++k) EXPECT_EQ(pts[tris[c][a]][k], exact.points[exact.cells[c][a]][k]);
}

// ---- files written by others read by the project ----------------------------------------

TEST(MeshIoOracle, ReadsFilesWrittenByMeshio) {
  const auto dir = testDir();
  std::vector<std::string> jobs;
  std::vector<fs::path> files;
  auto job = [&](const std::string& name, const std::string& mode) {
    files.push_back(dir / name);
    jobs.push_back("write " + files.back().string() + " " + mode + " " + files.back().string() + ".json");
  };
  for (const char* mode : {"ascii", "binary", "zlib"}) job(std::string("meshio-") + mode + ".vtu", mode);
  for (const char* mode : {"vtk42-ascii", "vtk42-binary", "vtk51-ascii", "vtk51-binary"}) {
    job(std::string(mode) + "-tet.vtk", mode);
    job(std::string(mode) + "-tri.vtk", mode);
  }
  for (const char* mode : {"ascii", "binary"}) {
    job(std::string(mode) + ".stl", mode);
    job(std::string(mode) + ".ply", mode);
  }
  ASSERT_TRUE(oracleBatch(dir, jobs));
  for (const auto& file : files) {
    SCOPED_TRACE(file.string());
    const json ref = loadJson(file.string() + ".json");
    const std::string name = file.filename().string();
    if (file.extension() == ".vtu" || name.find("-tet") != std::string::npos) {
      expectMatchesJson(readVolumeMesh(file), ref);
    } else if (file.extension() == ".stl") {
      const TriangleMesh s = readSurface(file);
      // meshio writes one STL vertex per used point, so merging recovers its 8 points.
      EXPECT_EQ(s.points.size(), 8u);
      const auto pts = ref["points"].get<std::vector<std::vector<double>>>();
      const auto tris = ref["cells"]["triangle"].get<std::vector<std::vector<int>>>();
      ASSERT_EQ(s.cells.size(), tris.size());
      for (std::size_t c = 0; c < tris.size(); ++c)
        for (int a = 0; a < 3; ++a)
          for (int k = 0; k < 3; ++k) EXPECT_FLOAT_EQ(s.points[s.cells[c][a]][k], pts[tris[c][a]][k]);
    } else {
      expectMatchesJson(readSurface(file), ref);
    }
  }
}

TEST(MeshIoOracle, ReadsEveryVtkXmlEncoding) {
  const auto dir = testDir();
  std::vector<std::string> jobs;
  std::vector<fs::path> files;
  for (const std::string kind : {"vtp", "vtu"})
    for (const std::string format : {"ascii", "binary", "raw", "base64"})
      for (const std::string compress : {"0", "1"})
        for (const std::string header : {"UInt32", "UInt64"})
          for (const std::string order : {"LittleEndian", "BigEndian"}) {
            if (format == "ascii" && (compress == "1" || header == "UInt64" || order == "BigEndian")) continue;
            const std::string name = kind + "-" + format + "-" + compress + "-" + header + "-" + order + "." + kind;
            files.push_back(dir / name);
            jobs.push_back("vtkxml " + files.back().string() + " " + files.back().string() + ".json " + kind + " " +
                           format + " " + compress + " " + header + " " + order);
          }
  ASSERT_TRUE(oracleBatch(dir, jobs));
  for (const auto& file : files) {
    SCOPED_TRACE(file.string());
    const json ref = loadJson(file.string() + ".json");
    if (file.extension() == ".vtu")
      expectMatchesJson(readVolumeMesh(file), ref);
    else
      expectMatchesJson(readSurface(file), ref);
  }
}

// ---- format details -----------------------------------------------------------------------

TEST(MeshIo, BinaryStlStartingWithSolidIsReadAsBinary) {
  const auto dir = testDir();
  const TriangleMesh mesh = makeSurface(true);
  std::string bytes = detail::formatStl(mesh);
  bytes.replace(0, 11, "solid cube ");
  writeBytes(dir / "solid.stl", bytes);
  EXPECT_EQ(readSurface(dir / "solid.stl").cells.size(), mesh.cells.size());
}

TEST(MeshIo, AsciiStlMergesSharedVerticesAndDropsCollapsedFacets) {
  const auto dir = testDir();
  writeBytes(dir / "a.stl",
             "solid two\n"
             " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n  endloop\n endfacet\n"
             " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 1 0\n   vertex 0 1 -0\n  endloop\n endfacet\n"
             " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 0 0 0\n   vertex 0 1 0\n  endloop\n endfacet\n"
             "endsolid two\n");
  const TriangleMesh m = readSurface(dir / "a.stl");
  EXPECT_EQ(m.points.size(), 4u);
  ASSERT_EQ(m.cells.size(), 2u);
  EXPECT_EQ(m.cells[1], (std::array<int, 3>{0, 2, 3}));
}

TEST(MeshIo, MixedCellsAreFilteredByDimension) {
  const auto dir = testDir();
  // A legacy grid with a vertex, a line, a triangle and a tetrahedron, with cell data.
  writeBytes(dir / "mixed.vtk",
             "# vtk DataFile Version 3.0\nmixed\nASCII\nDATASET UNSTRUCTURED_GRID\n"
             "POINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 1\n"
             "CELLS 4 14\n1 0\n2 0 1\n3 0 1 2\n4 0 1 2 3\nCELL_TYPES 4\n1 3 5 10\n"
             "CELL_DATA 4\nSCALARS id int 1\nLOOKUP_TABLE default\n10 11 12 13\n"
             "POINT_DATA 4\nVECTORS v double\n1 2 3 4 5 6 7 8 9 10 11 12\n");
  const TetMesh vol = readVolumeMesh(dir / "mixed.vtk");
  ASSERT_EQ(vol.cells.size(), 1u);
  EXPECT_EQ(vol.cell_data.at("id").values, std::vector<double>{13});
  EXPECT_EQ(vol.point_data.at("v").components, 3);
  expectIoError([&] { readSurface(dir / "mixed.vtk"); }, dir / "mixed.vtk", "tetrahedron");
}

TEST(MeshIo, PolygonsOtherThanTrianglesAreRejected) {
  const auto dir = testDir();
  writeBytes(dir / "quad.ply",
             "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
  expectIoError([&] { readSurface(dir / "quad.ply"); }, dir / "quad.ply", "polygon with 4 vertices");
}

TEST(MeshIo, BigEndianPlyWithExtraPropertiesAndElements) {
  const auto dir = testDir();
  std::string bytes =
      "ply\nformat binary_big_endian 1.0\ncomment made by hand\nelement vertex 3\nproperty double x\nproperty uchar red\n"
      "property double y\nproperty double z\nproperty list uchar int junk\nelement face 1\n"
      "property list uint uint vertex_indices\nproperty short part\nelement edge 1\nproperty int a\nend_header\n";
  const double xyz[3][3] = {{0, 0, 0}, {1.5, 0, 0}, {0, 2.25, -1}};
  for (int p = 0; p < 3; ++p) {
    detail::storeScalar<double>(bytes, xyz[p][0], true);
    bytes.push_back(static_cast<char>(200 + p));
    detail::storeScalar<double>(bytes, xyz[p][1], true);
    detail::storeScalar<double>(bytes, xyz[p][2], true);
    bytes.push_back(1);
    detail::storeScalar<std::int32_t>(bytes, 42, true);
  }
  detail::storeScalar<std::uint32_t>(bytes, 3, true);
  for (std::uint32_t v : {0u, 1u, 2u}) detail::storeScalar<std::uint32_t>(bytes, v, true);
  detail::storeScalar<std::int16_t>(bytes, -7, true);
  detail::storeScalar<std::int32_t>(bytes, 5, true);
  writeBytes(dir / "be.ply", bytes);
  const TriangleMesh m = readSurface(dir / "be.ply");
  ASSERT_EQ(m.points.size(), 3u);
  EXPECT_EQ(m.points[2], Vec3(0, 2.25, -1));
  EXPECT_EQ(m.point_data.at("red").values, (std::vector<double>{200, 201, 202}));
  EXPECT_TRUE(m.point_data.at("red").integer);
  EXPECT_EQ(m.cell_data.at("part").values, std::vector<double>{-7});
}

// ---- bad input ------------------------------------------------------------------------

TEST(MeshIoErrors, MissingEmptyAndUnknownFiles) {
  const auto dir = testDir();
  expectIoError([&] { readSurface(dir / "none.vtp"); }, dir / "none.vtp", "no such file");
  for (const char* ext : {".vtp", ".vtu", ".vtk", ".stl", ".ply"}) {
    const fs::path file = dir / (std::string("empty") + ext);
    writeBytes(file, "");
    expectIoError([&] { readSurface(file); }, file, "empty");
  }
  writeBytes(dir / "x.off", "OFF\n");
  expectIoError([&] { readSurface(dir / "x.off"); }, dir / "x.off", "unknown surface format");
  expectIoError([&] { readVolumeMesh(dir / "x.stl"); }, dir / "x.stl", "unknown volume mesh format");
}

TEST(MeshIoErrors, WrongMagic) {
  const auto dir = testDir();
  const std::pair<const char*, const char*> cases[] = {
      {"a.vtp", "not a VTK XML file"}, {"a.vtk", "not a legacy VTK file"}, {"a.ply", "not a PLY file"},
      {"a.stl", "not an STL file"}};
  for (const auto& [name, fragment] : cases) {
    writeBytes(dir / name, "<Something/>\n");
    expectIoError([&] { readSurface(dir / name); }, dir / name, fragment);
  }
  writeBytes(dir / "img.vti", "");
  writeBytes(dir / "img.vtu", "<VTKFile type=\"ImageData\"><ImageData/></VTKFile>");
  expectIoError([&] { readVolumeMesh(dir / "img.vtu"); }, dir / "img.vtu", "not a mesh");
}

TEST(MeshIoErrors, TruncatedFilesOfEveryFormat) {
  const auto dir = testDir();
  const TriangleMesh surface = makeSurface();
  for (const char* ext : {".vtp", ".vtk", ".ply", ".stl"}) {
    const fs::path good = dir / (std::string("good") + ext);
    writeSurface(good, ext == std::string(".stl") ? makeSurface(true) : surface);
    const std::string bytes = readBytes(good);
    for (double fraction : {0.3, 0.6, 0.9}) {
      const fs::path cut = dir / (std::string("cut") + std::to_string(static_cast<int>(fraction * 10)) + ext);
      writeBytes(cut, bytes.substr(0, static_cast<std::size_t>(bytes.size() * fraction)));
      SCOPED_TRACE(cut.string());
      EXPECT_THROW(readSurface(cut), IoError);
      try {
        readSurface(cut);
      } catch (const IoError& e) {
        EXPECT_EQ(e.file(), cut);
      }
    }
  }
  writeVolumeMesh(dir / "good.vtu", makeVolume());
  const std::string vtu = readBytes(dir / "good.vtu");
  writeBytes(dir / "cut.vtu", vtu.substr(0, vtu.size() / 2));
  expectIoError([&] { readVolumeMesh(dir / "cut.vtu"); }, dir / "cut.vtu", "");
}

TEST(MeshIoErrors, IndexOutOfRangeAndNanCoordinates) {
  const auto dir = testDir();
  writeBytes(dir / "range.vtk",
             "# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\n"
             "POLYGONS 1 4\n3 0 1 7\n");
  expectIoError([&] { readSurface(dir / "range.vtk"); }, dir / "range.vtk", "refers to point 7 of 3");
  writeBytes(dir / "nan.vtk",
             "# vtk DataFile Version 4.2\nt\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 nan 0 0 0 1 0\n"
             "POLYGONS 1 4\n3 0 1 2\n");
  expectIoError([&] { readSurface(dir / "nan.vtk"); }, dir / "nan.vtk", "non-finite");
  writeBytes(dir / "range.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n3 0 1 -1\n");
  expectIoError([&] { readSurface(dir / "range.ply"); }, dir / "range.ply", "refers to point -1");
  writeBytes(dir / "repeat.vtp",
             "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"3\" NumberOfPolys=\"1\"><Points>"
             "<DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0</DataArray></Points>"
             "<Polys><DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">0 1 1</DataArray>"
             "<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">3</DataArray></Polys></Piece></PolyData></VTKFile>");
  expectIoError([&] { readSurface(dir / "repeat.vtp"); }, dir / "repeat.vtp", "repeats point");
}

TEST(MeshIoErrors, CorruptVtkXml) {
  const auto dir = testDir();
  const std::pair<const char*, const char*> cases[] = {
      {"<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"1\"><Points><DataArray type=\"Float64\" "
       "NumberOfComponents=\"3\" format=\"binary\">AAAA!!</DataArray></Points></Piece></PolyData></VTKFile>",
       "invalid base64"},
      {"<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"1\"><Points><DataArray type=\"Float64\" "
       "NumberOfComponents=\"3\" format=\"binary\">GAAAAA==AAAA</DataArray></Points></Piece></PolyData></VTKFile>",
       "truncated"},
      {"<VTKFile type=\"PolyData\" compressor=\"vtkLZ4DataCompressor\"><PolyData/></VTKFile>", "unsupported compressor"},
      {"<VTKFile type=\"PolyData\"><PolyData><Piece></PolyData></VTKFile>", "does not match"},
      {"<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"1\"><Points><DataArray type=\"Float64\" "
       "NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/></Points></Piece></PolyData></VTKFile>",
       "no <AppendedData>"},
      {"<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"2\"><Points><DataArray type=\"Float64\" "
       "NumberOfComponents=\"3\" format=\"ascii\">1 2 3</DataArray></Points></Piece></PolyData></VTKFile>",
       "expected 2 x 3"},
  };
  int k = 0;
  for (const auto& [text, fragment] : cases) {
    const fs::path file = dir / ("bad" + std::to_string(k++) + ".vtp");
    writeBytes(file, text);
    expectIoError([&] { readSurface(file); }, file, fragment);
  }
}

// ---- points CSV -------------------------------------------------------------------------

TEST(PointsCsv, RoundTripIsExact) {
  const auto dir = testDir();
  const std::vector<Vec3> pts = {{0.1, -2.0 / 3.0, 1e-300}, {12345.678, 0, -0.0}, {1.0 / 7, 2e5, -3.25}};
  writePointsCsv(dir / "p.csv", pts);
  EXPECT_EQ(readPointsCsv(dir / "p.csv"), pts);
}

TEST(PointsCsv, ExtraAndReorderedColumns) {
  const auto dir = testDir();
  writeBytes(dir / "p.csv", "id, z ,\"x\",y,label\r\n1,3,1,2,a\r\n\r\n2,6.5,4,5,b\r\n");
  const auto pts = readPointsCsv(dir / "p.csv");
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_EQ(pts[0], Vec3(1, 2, 3));
  EXPECT_EQ(pts[1], Vec3(4, 5, 6.5));
}

TEST(PointsCsv, BadRowsNameTheLine) {
  const auto dir = testDir();
  writeBytes(dir / "bad.csv", "x,y,z\n1,2,3\n4,five,6\n");
  expectIoError([&] { readPointsCsv(dir / "bad.csv"); }, dir / "bad.csv", "line 3: column 'y' is not a number");
  writeBytes(dir / "short.csv", "x,y,z\n1,2\n");
  expectIoError([&] { readPointsCsv(dir / "short.csv"); }, dir / "short.csv", "line 2");
  writeBytes(dir / "nohead.csv", "1,2,3\n");
  expectIoError([&] { readPointsCsv(dir / "nohead.csv"); }, dir / "nohead.csv", "header");
  writeBytes(dir / "nan.csv", "x,y,z\nnan,1,2\n");
  expectIoError([&] { readPointsCsv(dir / "nan.csv"); }, dir / "nan.csv", "not finite");
  EXPECT_THROW(writePointsCsv(dir / "w.csv", {Vec3(NAN, 0, 0)}), InvalidInput);
}

// ---- surface series ---------------------------------------------------------------------

SurfaceSeries makeSeries() {
  SurfaceSeries s;
  const TriangleMesh m = makeSurface();
  s.triangles = m.cells;
  for (int f = 0; f < 4; ++f) {
    std::vector<Vec3> pts = m.points;
    for (auto& p : pts) p *= 1.0 + 0.01 * f;
    s.points.push_back(pts);
    s.time_s.push_back(0.05 * f);
  }
  return s;
}

TEST(SurfaceSeriesIo, RoundTripAndOracles) {
  const auto dir = testDir();
  const SurfaceSeries s = makeSeries();
  writeSurfaceSeries(dir / "surfaces.h5", s);
  ASSERT_TRUE(fs::exists(dir / "surfaces.xdmf"));
  const SurfaceSeries back = readSurfaceSeries(dir / "surfaces.h5");
  EXPECT_EQ(back.triangles, s.triangles);
  EXPECT_EQ(back.points, s.points);
  EXPECT_EQ(back.time_s, s.time_s);
  // Only the two results are left: no temporaries.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);

  ASSERT_TRUE(oracle("series " + (dir / "surfaces.h5").string() + " " + (dir / "series.json").string()));
  const json j = loadJson(dir / "series.json");
  const std::size_t nodes = s.points[0].size();
  EXPECT_EQ(j["points_shape"], json::array({4, nodes, 3}));
  EXPECT_EQ(j["points_dtype"], "<f8");
  EXPECT_EQ(j["triangles_shape"], json::array({s.triangles.size(), 3}));
  EXPECT_EQ(j["triangles_dtype"], "<i4");
  EXPECT_EQ(j["time_shape"], json::array({4}));
  ASSERT_EQ(j["frames"].size(), 4u);
  for (std::size_t f = 0; f < 4; ++f) {
    const json& frame = j["frames"][f];
    EXPECT_EQ(frame["time"].get<double>(), s.time_s[f]);
    const auto pts = frame["points"].get<std::vector<std::vector<double>>>();
    ASSERT_EQ(pts.size(), nodes);
    for (std::size_t n = 0; n < nodes; ++n)
      for (int a = 0; a < 3; ++a) EXPECT_EQ(pts[n][a], s.points[f][n][a]);
    EXPECT_EQ(frame["triangles"].get<std::vector<std::vector<int>>>().size(), s.triangles.size());
  }
}

TEST(SurfaceSeriesIo, InvalidSeriesAndBadFiles) {
  const auto dir = testDir();
  SurfaceSeries s = makeSeries();
  s.time_s.pop_back();
  EXPECT_THROW(writeSurfaceSeries(dir / "a.h5", s), InvalidInput);
  s = makeSeries();
  s.points[2].pop_back();
  EXPECT_THROW(writeSurfaceSeries(dir / "a.h5", s), InvalidInput);
  EXPECT_TRUE(fs::is_empty(dir));
  writeBytes(dir / "empty.h5", "");
  expectIoError([&] { readSurfaceSeries(dir / "empty.h5"); }, dir / "empty.h5", "empty");
  writeBytes(dir / "text.h5", "this is not HDF5 at all, just some text to fill the bytes");
  expectIoError([&] { readSurfaceSeries(dir / "text.h5"); }, dir / "text.h5", "not an HDF5 file");
  {
    H5File f(dir / "partial.h5", H5File::Mode::Create);
    const double t[2] = {0, 1};
    f.write("time", {2}, t);
  }
  expectIoError([&] { readSurfaceSeries(dir / "partial.h5"); }, dir / "partial.h5", "no dataset 'points'");
  writeSurfaceSeries(dir / "ok.h5", makeSeries());
  const std::string bytes = readBytes(dir / "ok.h5");
  writeBytes(dir / "cut.h5", bytes.substr(0, bytes.size() / 2));
  expectIoError([&] { readSurfaceSeries(dir / "cut.h5"); }, dir / "cut.h5", "");
}

}  // namespace
}  // namespace arteria
