// Checks a triangle surface before it is used as a template: registration moves its nodes,
// and the surfaces it produces are observed by the filter, so a broken topology must be
// refused up front, not discovered downstream.
#pragma once

#include <string>

#include "core/mesh.hpp"

namespace arteria::segmentation {

// Empty if `mesh` is a usable triangle surface: valid indices and finite points
// (validateMesh), at least one triangle, no triangle repeated, every edge shared by at
// most two triangles that traverse it in opposite directions (consistently oriented), and
// the triangles around every node forming a single fan (no two surfaces touching at a
// node). Boundaries (open tubes) are allowed. Else the first problem, one line.
std::string checkManifoldSurface(const TriangleMesh& mesh);

}  // namespace arteria::segmentation
