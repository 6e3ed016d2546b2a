#include "pprnet/io/mesh_formats.h"

#include "pprnet/core/error.h"
#include "pprnet/io/binary_scalar.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string_view>

namespace pprnet::io {
namespace {

bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

// Whitespace-separated tokens of [pos, end) of a buffer.
class Tokens {
 public:
  Tokens(const std::string& s, size_t pos) : s_(s), pos_(pos) {}
  bool next(std::string_view& tok) {
    while (pos_ < s_.size() && is_space(s_[pos_])) ++pos_;
    if (pos_ >= s_.size()) return false;
    const size_t b = pos_;
    while (pos_ < s_.size() && !is_space(s_[pos_])) ++pos_;
    tok = std::string_view(s_.data() + b, pos_ - b);
    return true;
  }
  size_t remaining() const { return s_.size() - std::min(pos_, s_.size()); }

 private:
  const std::string& s_;
  size_t pos_;
};

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    if (i >= line.size()) break;
    const size_t b = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    out.push_back(line.substr(b, i - b));
  }
  return out;
}

/// A whole-token decimal number (strtod syntax: also nan/inf, rejected by
/// the callers where it matters). False when anything trails.
bool to_double(std::string_view tok, double& out) {
  if (tok.empty() || tok.size() > 400) return false;
  char buf[401];
  std::memcpy(buf, tok.data(), tok.size());
  buf[tok.size()] = '\0';
  char* end = nullptr;
  out = std::strtod(buf, &end);
  return end == buf + tok.size();
}

bool to_int64(std::string_view tok, int64_t& out) {
  if (!tok.empty() && tok[0] == '+') tok.remove_prefix(1);
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  return r.ec == std::errc() && r.ptr == tok.data() + tok.size() && !tok.empty();
}

std::string shown(std::string_view tok) {
  std::string s(tok.substr(0, 40));
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  return s;
}

// ---------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------

struct PlyProperty {
  std::string name;
  bool is_list = false;
  ScalarType type;        // scalar, or the list's item type
  ScalarType count_type;  // list only
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
};

// Reads one PLY value, binary or ascii, bounds-checked.
class PlyReader {
 public:
  PlyReader(const std::string& bytes, size_t body, bool ascii, bool big_endian,
            const std::string& where)
      : bytes_(bytes),
        pos_(body),
        ascii_(ascii),
        be_(big_endian),
        tokens_(bytes, body),
        where_(where) {}

  size_t remaining() const { return ascii_ ? tokens_.remaining() : bytes_.size() - pos_; }

  double value(const ScalarType& t, const std::string& element, uint64_t record) {
    if (ascii_) {
      std::string_view tok;
      if (!tokens_.next(tok))
        fail("{}: element '{}' record {}: the file ends (truncated)", where_, element, record);
      double v;
      if (!to_double(tok, v))
        fail("{}: element '{}' record {}: bad number '{}'", where_, element, record, shown(tok));
      return v;
    }
    if (bytes_.size() - pos_ < static_cast<size_t>(t.size))
      fail("{}: element '{}' record {}: the file ends (truncated)", where_, element, record);
    const double v = decode_scalar(bytes_.data() + pos_, t, be_);
    pos_ += static_cast<size_t>(t.size);
    return v;
  }

  /// A list length: a non-negative integer no larger than what the rest of
  /// the file can hold.
  uint64_t list_count(const PlyProperty& p, const std::string& element, uint64_t record) {
    const double c = value(p.count_type, element, record);
    if (!(c >= 0) || c != std::floor(c))
      fail("{}: element '{}' record {}: list '{}' has length {}", where_, element, record, p.name,
           c);
    const double per_item = ascii_ ? 2.0 : p.type.size;
    if (c * per_item > static_cast<double>(remaining()) + 1)
      fail(
          "{}: element '{}' record {}: list '{}' has {} items, more than the rest of the file "
          "holds (truncated or corrupt)",
          where_, element, record, p.name, c);
    return static_cast<uint64_t>(c);
  }

 private:
  const std::string& bytes_;
  size_t pos_;
  bool ascii_, be_;
  Tokens tokens_;
  const std::string& where_;
};

}  // namespace

void add_polygon(RawMesh& raw, const std::vector<int>& f) {
  const size_t n = f.size();
  if (n < 3) {
    ++raw.ignored_primitives;
    return;
  }
  if (n == 3) {
    raw.triangles.emplace_back(f[0], f[1], f[2]);
    return;
  }
  size_t start = 0;
  if (n == 4) {
    // Split from the reflex vertex, if any, so both triangles lie inside.
    const auto& v = raw.vertices;
    const Vec3 normal = (v[f[2]] - v[f[0]]).cross(v[f[3]] - v[f[1]]);
    for (size_t k = 0; k < 4; ++k) {
      const Vec3& a = v[f[(k + 3) % 4]];
      const Vec3& b = v[f[k]];
      const Vec3& c = v[f[(k + 1) % 4]];
      if ((b - a).cross(c - b).dot(normal) < 0) {
        start = k;
        break;
      }
    }
  }
  for (size_t k = 1; k + 1 < n; ++k)
    raw.triangles.emplace_back(f[start], f[(start + k) % n], f[(start + k + 1) % n]);
}

RawMesh parse_ply_mesh(const std::string& bytes, const std::string& where) {
  PPRNET_CHECK(bytes.compare(0, 4, "ply\n") == 0 || bytes.compare(0, 5, "ply\r\n") == 0,
               "{}: not a PLY file (no 'ply' magic line)", where);
  // Header.
  size_t pos = 0, body = std::string::npos;
  bool have_format = false, ascii = true, big_endian = false;
  std::vector<PlyElement> elements;
  for (int lineno = 1; pos < bytes.size(); ++lineno) {
    PPRNET_CHECK(lineno <= 10000, "{}: header longer than 10000 lines (no end_header)", where);
    size_t nl = bytes.find('\n', pos);
    PPRNET_CHECK(nl != std::string::npos, "{}: header not terminated (no end_header line)", where);
    const std::string_view line(bytes.data() + pos, nl - pos);
    pos = nl + 1;
    const auto w = split_ws(line);
    if (lineno == 1 || w.empty() || w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "end_header") {
      body = pos;
      break;
    }
    if (w[0] == "format") {
      PPRNET_CHECK(w.size() >= 2, "{}: header line {}: bad format line", where, lineno);
      if (w[1] == "ascii") {
        ascii = true;
      } else if (w[1] == "binary_little_endian") {
        ascii = false;
        big_endian = false;
      } else if (w[1] == "binary_big_endian") {
        ascii = false;
        big_endian = true;
      } else {
        fail("{}: header line {}: unknown format '{}'", where, lineno, shown(w[1]));
      }
      have_format = true;
    } else if (w[0] == "element") {
      PPRNET_CHECK(w.size() == 3, "{}: header line {}: bad element line", where, lineno);
      PlyElement e;
      e.name = std::string(w[1]);
      int64_t c = -1;
      PPRNET_CHECK(to_int64(w[2], c) && c >= 0, "{}: header line {}: bad element count '{}'", where,
                   lineno, shown(w[2]));
      e.count = static_cast<uint64_t>(c);
      elements.push_back(std::move(e));
    } else if (w[0] == "property") {
      PPRNET_CHECK(!elements.empty(), "{}: header line {}: property before any element", where,
                   lineno);
      PlyProperty p;
      if (w.size() == 5 && w[1] == "list") {
        p.is_list = true;
        PPRNET_CHECK(ply_scalar_type(w[2], p.count_type) && p.count_type.kind != 'f' &&
                         ply_scalar_type(w[3], p.type),
                     "{}: header line {}: bad list property", where, lineno);
        p.name = std::string(w[4]);
      } else {
        PPRNET_CHECK(w.size() == 3 && ply_scalar_type(w[1], p.type),
                     "{}: header line {}: bad property", where, lineno);
        p.name = std::string(w[2]);
      }
      elements.back().props.push_back(std::move(p));
    } else {
      fail("{}: header line {}: unknown keyword '{}'", where, lineno, shown(w[0]));
    }
  }
  PPRNET_CHECK(body != std::string::npos, "{}: header not terminated (no end_header line)", where);
  PPRNET_CHECK(have_format, "{}: no format line in the header", where);

  // Every record of an element with properties takes at least one byte.
  for (const auto& e : elements)
    PPRNET_CHECK(e.props.empty() || e.count <= bytes.size() - body,
                 "{}: element '{}' declares {} records, more than the rest of the file holds "
                 "(truncated or corrupt)",
                 where, e.name, e.count);
  const PlyElement* vertex = nullptr;
  for (const auto& e : elements)
    if (e.name == "vertex") {
      PPRNET_CHECK(vertex == nullptr, "{}: two 'vertex' elements", where);
      vertex = &e;
    }
  PPRNET_CHECK(vertex != nullptr, "{}: no 'vertex' element", where);
  int ix = -1, iy = -1, iz = -1;
  for (size_t k = 0; k < vertex->props.size(); ++k) {
    const auto& p = vertex->props[k];
    if (p.is_list) continue;
    if (p.name == "x") ix = static_cast<int>(k);
    if (p.name == "y") iy = static_cast<int>(k);
    if (p.name == "z") iz = static_cast<int>(k);
  }
  PPRNET_CHECK(ix >= 0 && iy >= 0 && iz >= 0, "{}: the vertex element lacks x, y or z", where);
  PPRNET_CHECK(vertex->count <= static_cast<uint64_t>(std::numeric_limits<int>::max()),
               "{}: {} vertices (more than pprnet handles)", where, vertex->count);
  const int nv = static_cast<int>(vertex->count);

  RawMesh raw;
  PlyReader in(bytes, body, ascii, big_endian, where);
  std::vector<int> polygon;
  for (const auto& e : elements) {
    if (e.props.empty() || e.count == 0) continue;
    // Each record takes at least this much of the file: counts beyond what
    // is left are refused before anything is allocated or looped over.
    size_t min_record = 0;
    for (const auto& p : e.props)
      min_record += ascii ? 2 : static_cast<size_t>(p.is_list ? p.count_type.size : p.type.size);
    PPRNET_CHECK(e.count <= (in.remaining() + 1) / min_record,
                 "{}: element '{}' declares {} records, more than the rest of the file holds "
                 "(truncated or corrupt)",
                 where, e.name, e.count);
    const bool is_vertex = &e == vertex;
    int face_list = -1;
    if (e.name == "face")
      for (size_t k = 0; k < e.props.size(); ++k)
        if (e.props[k].is_list &&
            (e.props[k].name == "vertex_indices" || e.props[k].name == "vertex_index")) {
          face_list = static_cast<int>(k);
          break;
        }
    if (is_vertex) raw.vertices.reserve(e.count);
    for (uint64_t r = 0; r < e.count; ++r) {
      Vec3 x(0, 0, 0);
      for (size_t k = 0; k < e.props.size(); ++k) {
        const PlyProperty& p = e.props[k];
        if (!p.is_list) {
          const double v = in.value(p.type, e.name, r);
          if (is_vertex) {
            if (static_cast<int>(k) == ix) x.x() = v;
            if (static_cast<int>(k) == iy) x.y() = v;
            if (static_cast<int>(k) == iz) x.z() = v;
          }
          continue;
        }
        const uint64_t n = in.list_count(p, e.name, r);
        const bool keep = static_cast<int>(k) == face_list;
        if (keep) polygon.clear();
        for (uint64_t j = 0; j < n; ++j) {
          const double v = in.value(p.type, e.name, r);
          if (!keep) continue;
          if (!(v >= 0 && v < nv) || v != std::floor(v))
            fail("{}: face {} refers to vertex {} (the file has {} vertices)", where, r, v, nv);
          polygon.push_back(static_cast<int>(v));
        }
      }
      if (is_vertex) raw.vertices.push_back(x);
      if (face_list >= 0) {
        // Polygons may need vertex positions (quads): faces before the
        // vertex element are triangulated once the vertices are known.
        if (static_cast<int>(raw.vertices.size()) == nv)
          add_polygon(raw, polygon);
        else
          fail("{}: the face element comes before the vertex element (not supported)", where);
      }
    }
  }
  return raw;
}

// ---------------------------------------------------------------------------
// OBJ
// ---------------------------------------------------------------------------

RawMesh parse_obj_mesh(const std::string& bytes, const std::string& where) {
  RawMesh raw;
  // Polygons as resolved 0-based indices; positive indices may refer to
  // vertices defined later, so they are range-checked at the end.
  std::vector<int> flat;
  std::vector<size_t> starts;
  std::vector<int> lines_of;
  size_t pos = 0;
  int lineno = 0;
  while (pos < bytes.size()) {
    ++lineno;
    size_t nl = bytes.find('\n', pos);
    if (nl == std::string::npos) nl = bytes.size();
    const std::string_view line(bytes.data() + pos, nl - pos);
    pos = nl + 1;
    if (line.empty() || line[0] == '#') continue;
    const auto w = split_ws(line);
    if (w.empty()) continue;
    if (w[0] == "v") {
      PPRNET_CHECK(w.size() >= 4, "{}: line {}: a vertex needs x y z", where, lineno);
      Vec3 x;
      for (int a = 0; a < 3; ++a)
        PPRNET_CHECK(to_double(w[1 + a], x[a]), "{}: line {}: bad number '{}'", where, lineno,
                     shown(w[1 + a]));
      PPRNET_CHECK(raw.vertices.size() < static_cast<size_t>(std::numeric_limits<int>::max()),
                   "{}: too many vertices", where);
      raw.vertices.push_back(x);
    } else if (w[0] == "f") {
      starts.push_back(flat.size());
      lines_of.push_back(lineno);
      for (size_t k = 1; k < w.size(); ++k) {
        const std::string_view t = w[k].substr(0, w[k].find('/'));
        int64_t i = 0;
        PPRNET_CHECK(to_int64(t, i) && i != 0, "{}: line {}: bad face index '{}'", where, lineno,
                     shown(w[k]));
        const int64_t nv = static_cast<int64_t>(raw.vertices.size());
        if (i < 0) {
          PPRNET_CHECK(-i <= nv, "{}: line {}: relative index {} before the first vertex", where,
                       lineno, i);
          i = nv + i;
        } else {
          PPRNET_CHECK(i <= std::numeric_limits<int>::max(),
                       "{}: line {}: face index {} out of range", where, lineno, i);
          i = i - 1;
        }
        flat.push_back(static_cast<int>(i));
      }
    } else if (w[0] == "p" || w[0] == "l") {
      ++raw.ignored_primitives;
    }
  }
  const int nv = static_cast<int>(raw.vertices.size());
  std::vector<int> polygon;
  for (size_t f = 0; f < starts.size(); ++f) {
    const size_t b = starts[f], e = f + 1 < starts.size() ? starts[f + 1] : flat.size();
    polygon.assign(flat.begin() + static_cast<std::ptrdiff_t>(b),
                   flat.begin() + static_cast<std::ptrdiff_t>(e));
    for (int i : polygon)
      PPRNET_CHECK(i >= 0 && i < nv, "{}: line {}: face refers to vertex {} (the file has {})",
                   where, lines_of[f], i + 1, nv);
    add_polygon(raw, polygon);
  }
  return raw;
}

// ---------------------------------------------------------------------------
// STL
// ---------------------------------------------------------------------------

RawMesh parse_stl_mesh(const std::string& bytes, const std::string& where) {
  RawMesh raw;
  bool binary = false;
  uint32_t n = 0;
  if (bytes.size() >= 84) {
    std::memcpy(&n, bytes.data() + 80, 4);  // little-endian file, little-endian host (checked)
    binary = 84 + 50 * static_cast<uint64_t>(n) == bytes.size();
  }
  size_t first = 0;
  while (first < bytes.size() && is_space(bytes[first])) ++first;
  const bool says_solid = bytes.compare(first, 5, "solid") == 0;
  if (binary || !says_solid) {
    const uint16_t probe = 1;
    uint8_t little = 0;
    std::memcpy(&little, &probe, 1);
    PPRNET_CHECK(little == 1, "{}: binary STL reading expects a little-endian machine", where);
    PPRNET_CHECK(bytes.size() >= 84, "{}: binary STL shorter than its 84-byte header ({} bytes)",
                 where, bytes.size());
    PPRNET_CHECK(binary,
                 "{}: binary STL header says {} triangles ({} bytes), the file has {} bytes "
                 "(truncated or not an STL file)",
                 where, n, 84 + 50 * static_cast<uint64_t>(n), bytes.size());
    raw.vertices.reserve(3 * static_cast<size_t>(n));
    raw.triangles.reserve(n);
    for (uint32_t t = 0; t < n; ++t) {
      const char* r = bytes.data() + 84 + 50 * static_cast<size_t>(t) + 12;
      for (int k = 0; k < 3; ++k) {
        float c[3];
        std::memcpy(c, r + 12 * k, 12);
        raw.vertices.emplace_back(c[0], c[1], c[2]);
      }
      const int b = static_cast<int>(3 * t);
      raw.triangles.emplace_back(b, b + 1, b + 2);
    }
    return raw;
  }
  Tokens tok(bytes, first);
  std::string_view t;
  std::vector<int> loop;
  auto flush = [&] {
    if (!loop.empty()) add_polygon(raw, loop);
    loop.clear();
  };
  while (tok.next(t)) {
    if (t == "vertex") {
      Vec3 x;
      for (int a = 0; a < 3; ++a) {
        std::string_view v;
        PPRNET_CHECK(tok.next(v), "{}: vertex {}: the file ends (truncated)", where,
                     raw.vertices.size());
        PPRNET_CHECK(to_double(v, x[a]), "{}: vertex {}: bad number '{}'", where,
                     raw.vertices.size(), shown(v));
      }
      PPRNET_CHECK(raw.vertices.size() < static_cast<size_t>(std::numeric_limits<int>::max()),
                   "{}: too many vertices", where);
      loop.push_back(static_cast<int>(raw.vertices.size()));
      raw.vertices.push_back(x);
    } else if (t == "endloop" || t == "endfacet" || t == "facet") {
      flush();
    }
  }
  flush();
  return raw;
}

}  // namespace pprnet::io
