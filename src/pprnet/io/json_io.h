// pprnet/io/json_io.h — JSON files and atomic writes.
#pragma once

#include "pprnet/geometry/types.h"

#include <nlohmann/json_fwd.hpp>

#include <string>

namespace pprnet::io {

/// Reads and parses a JSON file; throws pprnet::Error naming the file and,
/// for a parse error, the byte position (also for numbers out of double
/// range such as 1e309).
nlohmann::json read_json_file(const std::string& path);
/// Writes `content` to `path` atomically (temporary file in the same folder,
/// fsync, rename): a reader never sees a half-written file.
void write_file_atomic(const std::string& path, const std::string& content);
/// write_file_atomic of j.dump(indent).
void write_json_file(const std::string& path, const nlohmann::json& j, int indent = 2);

/// A short description of a value for error messages: numbers, booleans and
/// null as written, strings quoted and cut to 40 characters, lists and
/// objects by kind and size (never a full dump: a hostile file may nest
/// deeply enough to overflow a recursive dump).
std::string describe(const nlohmann::json& j);

/// Field access with errors that name `where` (file / entry) and the field.
const nlohmann::json& field(const nlohmann::json& j, const char* key, const std::string& where);
double get_number(const nlohmann::json& j, const std::string& where);
/// A 3x3 matrix as a list of 3 rows.
Mat3 get_mat3(const nlohmann::json& j, const std::string& where);
/// A 3-vector as [x,y,z] or as a column [[x],[y],[z]].
Vec3 get_vec3(const nlohmann::json& j, const std::string& where);
nlohmann::json to_json(const Mat3& m);
nlohmann::json to_json(const Vec3& v);

}  // namespace pprnet::io
