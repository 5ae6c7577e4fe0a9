// Reading and writing meshes and points. Format is chosen from the file name:
// surfaces .vtp (VTK XML PolyData), .vtk (legacy), .stl (ASCII and binary), .ply
// (ASCII and binary); volumes .vtu (VTK XML UnstructuredGrid), .vtk (legacy).
// VTK XML read: ascii, binary (base64) and appended (raw or base64), with or without
// zlib compression, UInt32 or UInt64 headers; write: binary base64, uncompressed.
// Point and cell data arrays are kept where the format has them. Writers are atomic.
// Errors: IoError naming the file and the problem.
//
// Reading, every format:
// - Cells are selected by dimension. readSurface keeps triangles (VTK_TRIANGLE, or a
//   polygon of 3 vertices), skips vertex and line cells together with their cell data, and
//   rejects any other 2D or 3D cell (quads, larger polygons, triangle strips, tetrahedra)
//   naming the cell: triangulate first. readVolumeMesh keeps tetrahedra (VTK_TETRA = 10),
//   skips 0D/1D/2D cells (e.g. the boundary triangles of a gmsh export) and rejects other
//   3D cells. A file left with no triangles (tetrahedra) is an error.
// - The result is checked with validateMesh: an index out of range, a repeated index in a
//   cell, or a NaN/infinite coordinate is an IoError (a mesh with NaN is broken input).
// - Both .vtp and .vtu are accepted by both readers (the XML type says which it is);
//   several <Piece>s are concatenated. Numeric DataArrays are kept (integer types flagged
//   `integer`), String arrays skipped. Legacy: SCALARS, VECTORS, NORMALS, TENSORS,
//   TEXTURE_COORDINATES, GLOBAL_IDS, COLOR_SCALARS and FIELD arrays are kept, lookup
//   tables skipped. PLY: extra scalar vertex / face properties become 1-component arrays,
//   "name_0", "name_1"... are joined into one array. STL has no data.
// - STL: binary vs ASCII is decided by the size (84 + 50 N) and the content, not by a
//   leading "solid". Vertices with exactly equal coordinates are merged, so the topology is
//   recovered; facets that collapse (two equal corners) are dropped.
// Writing (the mesh is validated first: InvalidInput if validateMesh complains):
// - .vtp/.vtu: VTK XML 1.0, LittleEndian, UInt64 headers, inline base64, uncompressed;
//   Float64 points and data, Int64 connectivity; integer arrays Int32 (Int64 if a value
//   does not fit). writeSurface to .vtu writes an UnstructuredGrid of triangles.
// - .vtk: legacy 4.2 BINARY (big-endian, exact doubles), POLYDATA for surfaces,
//   UNSTRUCTURED_GRID for volumes, data as FIELD arrays (double, int or vtktypeint64);
//   blanks in names are %-encoded as VTK does.
// - .stl: binary, float32 coordinates, no data, unused points dropped.
// - .ply: binary_little_endian, double x y z, "list uchar int vertex_indices", data as
//   double / int properties, multi-component arrays as name_0, name_1, ...
#pragma once

#include <filesystem>
#include <vector>

#include "core/mesh.hpp"

namespace arteria {

TriangleMesh readSurface(const std::filesystem::path& path);
void writeSurface(const std::filesystem::path& path, const TriangleMesh& mesh);
TetMesh readVolumeMesh(const std::filesystem::path& path);
void writeVolumeMesh(const std::filesystem::path& path, const TetMesh& mesh);

// CSV with header "x,y,z" (extra columns ignored on read), LPS mm. The header is the first
// non-blank line and may order and quote the columns freely; blank lines and lines starting
// with '#' are skipped; a bad row is an IoError naming its line. Written with the shortest
// decimals that read back to the same doubles.
std::vector<Vec3> readPointsCsv(const std::filesystem::path& path);
void writePointsCsv(const std::filesystem::path& path, const std::vector<Vec3>& points);

// Surface series as HDF5 (datasets `points` frames×nodes×3 float64 LPS mm, `triangles`
// M×3 int32 zero-based, `time` frames float64 s) plus an XDMF file beside it (same name,
// .xdmf) that ParaView opens as a time series: an XDMF 3 temporal collection of uniform
// Triangle/XYZ grids whose geometry is a HyperSlab of `points`. Both files are written
// atomically, the HDF5 file first. The reader checks shapes, indices and finite values.
void writeSurfaceSeries(const std::filesystem::path& h5_path, const SurfaceSeries& series);
SurfaceSeries readSurfaceSeries(const std::filesystem::path& h5_path);

}  // namespace arteria
