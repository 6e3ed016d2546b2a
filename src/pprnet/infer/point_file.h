// pprnet/infer/point_file.h — point clouds from files (`pprnet predict --cloud`).
//
// Points are taken as CAMERA-frame coordinates in METRES (x right, y down,
// z along the optical axis, io/camera_io.h) — what a depth sensor's driver
// gives. Only x, y, z are read; other properties (normals, colours) are
// skipped. Non-finite points are kept here (the predictor drops and counts
// them).
//
// PLY: "format ascii 1.0", "binary_little_endian 1.0", "binary_big_endian
//   1.0"; the "vertex" element with float/double (or any integer type)
//   properties x, y, z; elements before "vertex" must be absent or have no
//   list properties. Faces after the vertices are ignored.
// PCD (PCL's format, v0.7): DATA ascii or binary (not binary_compressed);
//   FIELDS must include x y z; SIZE/TYPE/COUNT per field; WIDTH × HEIGHT
//   points (or POINTS).
// Errors (pprnet::Error) name the file and the header line or point at fault.
//
// Writing: write_points_ply — binary little-endian PLY, float x y z and
// named int / float properties per point (`predict --point-labels`: the
// detection each network point joined, −1 none; `--point-votes`: also each
// point's vote); read back by read_ply_points (x y z) or any PLY reader.
#pragma once

#include "pprnet/geometry/types.h"

#include <cstdint>
#include <string>
#include <variant>
#include <vector>

namespace pprnet::infer {

/// Reads a .ply or .pcd file (by extension, case-insensitive).
std::vector<Vec3f> read_point_file(const std::string& path);
std::vector<Vec3f> read_ply_points(const std::string& path);
std::vector<Vec3f> read_pcd_points(const std::string& path);
/// From memory; `where` names the source in errors.
std::vector<Vec3f> parse_ply_points(const std::string& bytes, const std::string& where);
std::vector<Vec3f> parse_pcd_points(const std::string& bytes, const std::string& where);

/// One per-point property for write_points_ply: int32 values (PLY int) or
/// float values (PLY float), as many as points.
struct PlyProperty {
  std::string name;
  std::variant<std::vector<int32_t>, std::vector<float>> values;
};

/// Writes `points` (float x y z) and then `properties` in their order, one
/// value of each per point, binary little-endian, atomically (no points: a
/// header of zero vertices). Throws pprnet::Error (naming the file and the
/// property) for a count that is not the points' or a name that is not one
/// word or repeats.
void write_points_ply(const std::string& path, const std::vector<Vec3f>& points,
                      const std::vector<PlyProperty>& properties);

}  // namespace pprnet::infer
