// Reading and writing meshes and points. Format is chosen from the file name:
// surfaces .vtp (VTK XML PolyData), .vtk (legacy), .stl (ASCII and binary), .ply
// (ASCII and binary); volumes .vtu (VTK XML UnstructuredGrid), .vtk (legacy).
// VTK XML read: ascii, binary (base64) and appended (raw or base64), with or without
// zlib compression, UInt32 or UInt64 headers; write: binary base64, uncompressed.
// Point and cell data arrays are kept where the format has them. Writers are atomic.
// Errors: IoError naming the file and the problem.
#pragma once

#include <filesystem>
#include <vector>

#include "core/mesh.hpp"

namespace arteria {

TriangleMesh readSurface(const std::filesystem::path& path);
void writeSurface(const std::filesystem::path& path, const TriangleMesh& mesh);
TetMesh readVolumeMesh(const std::filesystem::path& path);
void writeVolumeMesh(const std::filesystem::path& path, const TetMesh& mesh);

// CSV with header "x,y,z" (extra columns ignored on read), LPS mm.
std::vector<Vec3> readPointsCsv(const std::filesystem::path& path);
void writePointsCsv(const std::filesystem::path& path, const std::vector<Vec3>& points);

// Surface series as HDF5 (datasets `points` frames×nodes×3 float64 LPS mm, `triangles`
// M×3 int32 zero-based, `time` frames float64 s) plus an XDMF file beside it (same name,
// .xdmf) that ParaView opens as a time series.
void writeSurfaceSeries(const std::filesystem::path& h5_path, const SurfaceSeries& series);
SurfaceSeries readSurfaceSeries(const std::filesystem::path& h5_path);

}  // namespace arteria
