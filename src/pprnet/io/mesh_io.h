// pprnet/io/mesh_io.h — reading part meshes (PLY, OBJ, STL, anything Assimp
// reads) and writing PLY.
//
// Usage:
//   MeshLoadReport report;
//   TriangleMesh m = io::load_mesh("part.stl", {.units = "mm"}, &report);
//   if (!report.watertight) ...;            // also logged as a warning
//   io::write_mesh_ply("part.ply", m);       // binary, metres, atomic
//
// Loading: PLY, OBJ and STL with pprnet's own readers (io/mesh_formats.h:
// every count checked against the file size, every face index against the
// vertex count), anything else with Assimp's importer and its structure
// validation (no Assimp post-processing: its steps crash on malformed input).
// All meshes of the file are joined with their node transforms applied,
// polygons triangulated; then exactly equal positions are welded across the
// file, and unreferenced vertices dropped. Point and line primitives are
// ignored. Vertices are converted to metres. The own readers keep the file's
// precision; Assimp (as packaged) stores coordinates in single precision
// (~1e-7 relative round-off).
//
// Errors (pprnet::Error naming the file): missing or unreadable file,
// a file that cannot be parsed (with the line, element or record at fault),
// a face index out of range, no triangles, a non-finite vertex, a vertex
// farther than kMaxMeshCoordinate from the origin, zero total area (with the
// count of zero-area triangles). Warnings (spdlog and the
// report): open or non-manifold surface (edges not shared by exactly two
// triangles), inconsistent winding, zero-area triangles, and a size that
// looks like the wrong unit.
#pragma once

#include "pprnet/geometry/mesh.h"

#include <string>
#include <vector>

namespace pprnet::io {

/// Vertices farther than this (metres, any coordinate) are refused: no part is
/// that large, and such values come from corrupt files or wrong units.
constexpr double kMaxMeshCoordinate = 1e6;

struct MeshLoadOptions {
  /// Unit of the file's coordinates: "m" or "mm" (converted to metres).
  std::string units = "m";
  /// Bounding diameter (metres, after conversion) above which the file
  /// probably is in millimetres, and below which it probably is in metres
  /// while "mm" was given (or a micro part): warnings only.
  double warn_diameter_above = 5.0;
  double warn_diameter_below = 1e-3;
};

struct MeshLoadReport {
  std::string path;
  size_t vertices = 0;  ///< after welding
  size_t triangles = 0;
  size_t boundary_edges = 0;      ///< edges used by one triangle only
  size_t non_manifold_edges = 0;  ///< edges used by three or more triangles
  size_t inconsistent_edges = 0;  ///< edges whose two triangles traverse it the same way
  size_t zero_area_triangles = 0;
  size_t ignored_primitives = 0;  ///< points and lines in the file
  bool watertight = false;        ///< every edge shared by exactly two triangles
  double diameter = 0;            ///< metres, 2 × max vertex distance from the surface centroid
  double scale_to_metres = 1;     ///< factor applied to the file's coordinates
  std::vector<std::string> warnings;
};

/// Loads a triangle mesh in metres (see the header comment). Throws
/// pprnet::Error naming the file and the fault.
TriangleMesh load_mesh(const std::string& path, const MeshLoadOptions& options = {},
                       MeshLoadReport* report = nullptr);

/// The same from memory, for "ply", "obj" or "stl" bytes; `where` names the
/// source in errors and in the report.
TriangleMesh load_mesh_from_memory(const std::string& bytes, const std::string& format,
                                   const std::string& where, const MeshLoadOptions& options = {},
                                   MeshLoadReport* report = nullptr);

/// Edge statistics of a mesh (fills the edge fields and `watertight` of
/// `report`; other fields untouched).
void analyse_edges(const TriangleMesh& mesh, MeshLoadReport& report);

/// "m" -> 1, "mm" -> 0.001; throws for anything else.
double unit_scale(const std::string& units);

struct PlyWriteOptions {
  bool binary = true;             ///< binary little-endian, else ASCII
  bool double_precision = false;  ///< vertex coordinates as double instead of float
};

/// Writes `mesh` (metres) as PLY, atomically (temporary file + rename).
void write_mesh_ply(const std::string& path, const TriangleMesh& mesh,
                    const PlyWriteOptions& options = {});

}  // namespace pprnet::io
