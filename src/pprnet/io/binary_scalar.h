// pprnet/io/binary_scalar.h — the scalar types of binary PLY / PCD records
// and their decoding, shared by the mesh readers (io/mesh_formats.cpp) and
// the point-file readers (infer/point_file.cpp).
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string_view>

namespace pprnet::io {

/// A record field's type: size in bytes (1, 2, 4 or 8) and kind: 'i'
/// signed, 'u' unsigned, 'f' floating point (4 or 8 bytes).
struct ScalarType {
  int size = 0;
  char kind = 0;
};

/// A PLY property type name ("uchar", "int32", "float", "float64", ...);
/// false when the name is not one.
inline bool ply_scalar_type(std::string_view name, ScalarType& out) {
  static const struct {
    const char* name;
    ScalarType type;
  } table[] = {
      {"char", {1, 'i'}},  {"int8", {1, 'i'}},    {"uchar", {1, 'u'}},  {"uint8", {1, 'u'}},
      {"short", {2, 'i'}}, {"int16", {2, 'i'}},   {"ushort", {2, 'u'}}, {"uint16", {2, 'u'}},
      {"int", {4, 'i'}},   {"int32", {4, 'i'}},   {"uint", {4, 'u'}},   {"uint32", {4, 'u'}},
      {"float", {4, 'f'}}, {"float32", {4, 'f'}}, {"double", {8, 'f'}}, {"float64", {8, 'f'}}};
  for (const auto& e : table)
    if (name == e.name) {
      out = e.type;
      return true;
    }
  return false;
}

namespace detail {
template <typename T>
T load_as(const unsigned char* b) {
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}
}  // namespace detail

/// The value of one field at `p` (t.size bytes, any alignment), stored
/// big-endian when `big_endian`, else little-endian (this machine's order).
/// Sizes other than 1, 2, 4, 8 (4, 8 for floats) read as 0.
inline double decode_scalar(const char* p, const ScalarType& t, bool big_endian) {
  unsigned char b[8] = {};
  std::memcpy(b, p, static_cast<size_t>(std::clamp(t.size, 0, 8)));
  if (big_endian) std::reverse(b, b + t.size);
  if (t.kind == 'f')
    return t.size == 4 ? detail::load_as<float>(b) : t.size == 8 ? detail::load_as<double>(b) : 0;
  if (t.kind == 'i') {
    if (t.size == 1) return detail::load_as<int8_t>(b);
    if (t.size == 2) return detail::load_as<int16_t>(b);
    if (t.size == 4) return detail::load_as<int32_t>(b);
    if (t.size == 8) return static_cast<double>(detail::load_as<int64_t>(b));
    return 0;
  }
  if (t.size == 1) return b[0];
  if (t.size == 2) return detail::load_as<uint16_t>(b);
  if (t.size == 4) return detail::load_as<uint32_t>(b);
  if (t.size == 8) return static_cast<double>(detail::load_as<uint64_t>(b));
  return 0;
}

}  // namespace pprnet::io
