// pprnet/io/mesh_formats.h — pprnet's own readers for the simple mesh formats
// (PLY, OBJ, STL), used by io::load_mesh instead of Assimp.
//
// Why own readers: Assimp (as packaged) crashes, aborts or loops on hostile
// or corrupt files of exactly these formats — negative or out-of-range face
// indices, truncated data, list counts past the end — and those are the
// formats users and pprnet itself (big-endian PLY) write. These readers
// check every count against the bytes left before allocating and every index
// against the vertex count, and throw pprnet::Error naming `where`.
//
// PLY: ascii, binary_little_endian, binary_big_endian (1.0); any element
//   order; the "vertex" element's x, y, z (any scalar type) and the "face"
//   element's list "vertex_indices" (or "vertex_index"); other elements and
//   properties are skipped. Faces of 1 or 2 indices are point/line
//   primitives (counted, ignored).
// OBJ: "v x y z [w | r g b]" and "f" (indices i, i/t, i//n, i/t/n; negative
//   = relative to the last vertex); "p" and "l" are counted as ignored
//   primitives; every other statement is skipped.
// STL: ascii ("solid" ... "facet" ... "vertex x y z" ...) and binary (80-byte
//   header, uint32 count, 50 bytes per facet); a file that starts with
//   "solid" but has exactly the binary size is read as binary.
// Polygons are triangulated: a quad along the diagonal that keeps it inside
// (correct for non-convex quads), larger polygons as a fan from their first
// vertex (exact for convex polygons).
#pragma once

#include "pprnet/geometry/types.h"

#include <cstddef>
#include <string>
#include <vector>

namespace pprnet::io {

/// What a reader gives load_mesh: vertices in file units, triangles with
/// indices already checked to lie in [0, vertices.size()).
struct RawMesh {
  std::vector<Vec3> vertices;
  std::vector<Vec3i> triangles;
  size_t ignored_primitives = 0;  ///< points and lines
};

RawMesh parse_ply_mesh(const std::string& bytes, const std::string& where);
RawMesh parse_obj_mesh(const std::string& bytes, const std::string& where);
RawMesh parse_stl_mesh(const std::string& bytes, const std::string& where);

/// Appends the triangulation of a polygon (indices into raw.vertices, all in
/// range) to raw.triangles; 1 or 2 indices count as an ignored primitive.
void add_polygon(RawMesh& raw, const std::vector<int>& polygon);

}  // namespace pprnet::io
