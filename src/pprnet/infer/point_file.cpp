#include "pprnet/infer/point_file.h"

#include "pprnet/core/error.h"
#include "pprnet/io/binary_scalar.h"
#include "pprnet/io/json_io.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <variant>

namespace pprnet::infer {
namespace {

std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  PPRNET_CHECK(static_cast<bool>(f), "cannot open point cloud file {}", path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::vector<std::string> split(const std::string& line) {
  std::istringstream s(line);
  std::vector<std::string> out;
  for (std::string w; s >> w;) out.push_back(w);
  return out;
}

using io::ScalarType;

/// A whole-token integer (nothing trailing).
int64_t strict_int(const std::string& tok, const std::string& where, size_t line) {
  int64_t v = 0;
  const char* b = tok.data();
  const char* e = b + tok.size();
  if (b != e && *b == '+') ++b;
  const auto r = std::from_chars(b, e, v);
  PPRNET_CHECK(r.ec == std::errc() && r.ptr == e && b != e, "{}: header line {}: bad integer '{}'",
               where, line, tok);
  return v;
}

/// Splits the header (up to and including the `end` line) from the body.
size_t header_end(const std::string& bytes, const std::string& end_token, const std::string& where,
                  std::vector<std::string>& lines) {
  size_t pos = 0;
  while (pos < bytes.size()) {
    size_t nl = bytes.find('\n', pos);
    PPRNET_CHECK(nl != std::string::npos, "{}: header not terminated (no '{}' line)", where,
                 end_token);
    std::string line = bytes.substr(pos, nl - pos);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
    pos = nl + 1;
    const auto w = split(line);
    if (!w.empty() && w[0] == end_token) return pos;
    PPRNET_CHECK(lines.size() < 10000, "{}: header too long (no '{}' line)", where, end_token);
  }
  fail("{}: header not terminated (no '{}' line)", where, end_token);
}

}  // namespace

std::vector<Vec3f> parse_ply_points(const std::string& bytes, const std::string& where) {
  PPRNET_CHECK(bytes.rfind("ply", 0) == 0, "{}: not a PLY file (no 'ply' magic)", where);
  std::vector<std::string> lines;
  const size_t body = header_end(bytes, "end_header", where, lines);
  enum { kAscii, kLE, kBE } format = kAscii;
  bool have_format = false;
  struct Element {
    std::string name;
    int64_t count = 0;
    std::vector<std::pair<std::string, ScalarType>> props;
    bool has_list = false;
  };
  std::vector<Element> elements;
  for (size_t i = 1; i < lines.size(); ++i) {
    const auto w = split(lines[i]);
    if (w.empty() || w[0] == "comment" || w[0] == "obj_info" || w[0] == "end_header") continue;
    if (w[0] == "format") {
      PPRNET_CHECK(w.size() >= 2, "{}: header line {}: bad format line", where, i + 1);
      if (w[1] == "ascii")
        format = kAscii;
      else if (w[1] == "binary_little_endian")
        format = kLE;
      else if (w[1] == "binary_big_endian")
        format = kBE;
      else
        fail("{}: header line {}: unknown format '{}'", where, i + 1, w[1]);
      have_format = true;
    } else if (w[0] == "element") {
      PPRNET_CHECK(w.size() == 3, "{}: header line {}: bad element line", where, i + 1);
      Element e;
      e.name = w[1];
      e.count = strict_int(w[2], where, i + 1);
      PPRNET_CHECK(e.count >= 0, "{}: header line {}: negative element count", where, i + 1);
      // Every record takes at least one byte: a larger count is a corrupt
      // header (checked here, before anything is skipped or allocated).
      PPRNET_CHECK(static_cast<uint64_t>(e.count) <= bytes.size(),
                   "{}: header line {}: element '{}' declares {} records, more than the file's {} "
                   "bytes can hold",
                   where, i + 1, e.name, e.count, bytes.size());
      elements.push_back(e);
    } else if (w[0] == "property") {
      PPRNET_CHECK(!elements.empty(), "{}: header line {}: property before any element", where,
                   i + 1);
      if (w.size() >= 2 && w[1] == "list") {
        elements.back().has_list = true;
        continue;
      }
      ScalarType t;
      PPRNET_CHECK(w.size() == 3 && io::ply_scalar_type(w[1], t),
                   "{}: header line {}: bad property '{}'", where, i + 1, lines[i]);
      elements.back().props.emplace_back(w[2], t);
    } else {
      fail("{}: header line {}: unknown keyword '{}'", where, i + 1, w[0]);
    }
  }
  PPRNET_CHECK(have_format, "{}: no format line in the header", where);
  size_t vi = 0;
  while (vi < elements.size() && elements[vi].name != "vertex") ++vi;
  PPRNET_CHECK(vi < elements.size(), "{}: no 'vertex' element", where);
  const Element& v = elements[vi];
  PPRNET_CHECK(!v.has_list, "{}: the vertex element has a list property (not supported)", where);
  int ix = -1, iy = -1, iz = -1;
  for (size_t k = 0; k < v.props.size(); ++k) {
    if (v.props[k].first == "x") ix = static_cast<int>(k);
    if (v.props[k].first == "y") iy = static_cast<int>(k);
    if (v.props[k].first == "z") iz = static_cast<int>(k);
  }
  PPRNET_CHECK(ix >= 0 && iy >= 0 && iz >= 0, "{}: the vertex element lacks x, y or z", where);
  for (size_t e = 0; e < vi; ++e)
    PPRNET_CHECK(!elements[e].has_list || elements[e].count == 0,
                 "{}: element '{}' with list properties before the vertices (not supported)", where,
                 elements[e].name);

  std::vector<Vec3f> out;
  if (format == kAscii) {
    // One line per record: counts were bounded by the file size above.
    std::istringstream s(bytes.substr(body));
    std::string line;
    for (size_t e = 0; e < vi; ++e)
      for (int64_t k = 0; k < elements[e].count; ++k)
        PPRNET_CHECK(static_cast<bool>(std::getline(s, line)),
                     "{}: element '{}' record {} missing (file ends)", where, elements[e].name, k);
    PPRNET_CHECK(static_cast<uint64_t>(v.count) <= (bytes.size() - body) / 2 + 1,
                 "{}: {} vertices declared, more than the {} bytes of data can hold", where,
                 v.count, bytes.size() - body);
    out.reserve(static_cast<size_t>(v.count));
    for (int64_t k = 0; k < v.count; ++k) {
      PPRNET_CHECK(static_cast<bool>(std::getline(s, line)), "{}: vertex {} missing (file ends)",
                   where, k);
      const auto w = split(line);
      PPRNET_CHECK(w.size() >= v.props.size(), "{}: vertex {} has {} values, expected {}", where, k,
                   w.size(), v.props.size());
      Vec3f p;
      for (int a = 0; a < 3; ++a) {
        const std::string& tok = w[a == 0 ? ix : a == 1 ? iy : iz];
        char* end = nullptr;
        const double d = std::strtod(tok.c_str(), &end);  // accepts nan / inf
        PPRNET_CHECK(end != tok.c_str() && *end == '\0', "{}: vertex {}: bad number '{}'", where, k,
                     tok);
        p[a] = static_cast<float>(d);
      }
      out.push_back(p);
    }
  } else {
    // Sizes in bytes, each step checked against what is left of the file
    // (no products that could wrap).
    size_t pos = body;
    for (size_t e = 0; e < vi; ++e) {
      size_t rec = 0;
      for (const auto& pr : elements[e].props) rec += pr.second.size;
      if (rec == 0 || elements[e].count == 0) continue;
      const size_t left = bytes.size() - pos;
      PPRNET_CHECK(static_cast<uint64_t>(elements[e].count) <= left / rec,
                   "{}: truncated: element '{}' needs {} records of {} bytes, {} bytes are left",
                   where, elements[e].name, elements[e].count, rec, left);
      pos += rec * static_cast<size_t>(elements[e].count);
    }
    std::vector<size_t> offset(v.props.size());
    size_t rec = 0;
    for (size_t k = 0; k < v.props.size(); ++k) {
      offset[k] = rec;
      rec += v.props[k].second.size;
    }
    const size_t left = bytes.size() - pos;
    PPRNET_CHECK(static_cast<uint64_t>(v.count) <= left / rec,
                 "{}: truncated: {} vertices of {} bytes need more than the {} bytes left", where,
                 v.count, rec, left);
    out.reserve(static_cast<size_t>(v.count));
    const bool be = format == kBE;
    for (int64_t k = 0; k < v.count; ++k) {
      const char* r = bytes.data() + pos + rec * static_cast<size_t>(k);
      out.emplace_back(
          static_cast<float>(io::decode_scalar(r + offset[ix], v.props[ix].second, be)),
          static_cast<float>(io::decode_scalar(r + offset[iy], v.props[iy].second, be)),
          static_cast<float>(io::decode_scalar(r + offset[iz], v.props[iz].second, be)));
    }
  }
  return out;
}

std::vector<Vec3f> parse_pcd_points(const std::string& bytes, const std::string& where) {
  std::vector<std::string> lines;
  const size_t body = header_end(bytes, "DATA", where, lines);
  std::vector<std::string> fields;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  int64_t width = -1, height = 1, points = -1;
  std::string data;
  for (size_t i = 0; i < lines.size(); ++i) {
    const auto w = split(lines[i]);
    if (w.empty() || w[0][0] == '#') continue;
    const std::string& k = w[0];
    auto ints = [&](std::vector<int>& dst) {
      for (size_t j = 1; j < w.size(); ++j) {
        const int64_t v = strict_int(w[j], where, i + 1);
        PPRNET_CHECK(v >= 0 && v <= (1 << 20), "{}: header line {}: '{}' out of range", where,
                     i + 1, w[j]);
        dst.push_back(static_cast<int>(v));
      }
    };
    auto one = [&]() -> int64_t {
      PPRNET_CHECK(w.size() == 2, "{}: header line {}: expected one value", where, i + 1);
      const int64_t v = strict_int(w[1], where, i + 1);
      // Every point takes at least one byte of the file.
      PPRNET_CHECK(v >= 0 && static_cast<uint64_t>(v) <= bytes.size(),
                   "{}: header line {}: {} {} is negative or more than the file's {} bytes hold",
                   where, i + 1, k, v, bytes.size());
      return v;
    };
    if (k == "FIELDS" || k == "COLUMNS")
      fields.assign(w.begin() + 1, w.end());
    else if (k == "SIZE")
      ints(sizes);
    else if (k == "COUNT")
      ints(counts);
    else if (k == "TYPE")
      for (size_t j = 1; j < w.size(); ++j) types.push_back(w[j].empty() ? '?' : w[j][0]);
    else if (k == "WIDTH")
      width = one();
    else if (k == "HEIGHT")
      height = one();
    else if (k == "POINTS")
      points = one();
    else if (k == "DATA")
      data = w.size() >= 2 ? w[1] : "";
  }
  PPRNET_CHECK(!fields.empty(), "{}: no FIELDS line", where);
  const size_t nf = fields.size();
  if (counts.empty()) counts.assign(nf, 1);
  if (sizes.empty()) sizes.assign(nf, 4);
  if (types.empty()) types.assign(nf, 'F');
  PPRNET_CHECK(sizes.size() == nf && types.size() == nf && counts.size() == nf,
               "{}: FIELDS, SIZE, TYPE and COUNT have different lengths", where);
  PPRNET_CHECK(points >= 0 || width >= 0, "{}: no WIDTH/HEIGHT or POINTS", where);
  const int64_t n = points >= 0 ? points : width * height;  // both ≤ file size: no overflow
  PPRNET_CHECK(static_cast<uint64_t>(n) <= bytes.size(),
               "{}: {} points declared, more than the file's {} bytes hold", where, n,
               bytes.size());
  int col[3] = {-1, -1, -1};
  std::vector<size_t> offset(nf);
  std::vector<size_t> value_index(nf);
  size_t rec = 0, vals = 0;
  for (size_t f = 0; f < nf; ++f) {
    const char t = types[f];
    PPRNET_CHECK((t == 'F' && (sizes[f] == 4 || sizes[f] == 8)) ||
                     ((t == 'I' || t == 'U') && (sizes[f] == 1 || sizes[f] == 2 || sizes[f] == 4)),
                 "{}: field '{}' has unsupported TYPE {} SIZE {}", where, fields[f], t, sizes[f]);
    PPRNET_CHECK(counts[f] >= 1, "{}: field '{}' has COUNT {}", where, fields[f], counts[f]);
    for (int a = 0; a < 3; ++a)
      if (fields[f] == std::string(1, "xyz"[a])) col[a] = static_cast<int>(f);
    offset[f] = rec;
    value_index[f] = vals;
    rec += static_cast<size_t>(sizes[f]) * counts[f];
    vals += counts[f];
  }
  PPRNET_CHECK(col[0] >= 0 && col[1] >= 0 && col[2] >= 0, "{}: FIELDS lacks x, y or z", where);
  auto st = [&](int f) {
    return ScalarType{sizes[f], types[f] == 'F' ? 'f' : types[f] == 'I' ? 'i' : 'u'};
  };
  std::vector<Vec3f> out;
  if (data == "ascii") {
    PPRNET_CHECK(static_cast<uint64_t>(n) <= (bytes.size() - body) / 2 + 1,
                 "{}: {} points declared, more than the {} bytes of data can hold", where, n,
                 bytes.size() - body);
    out.reserve(static_cast<size_t>(n));
    std::istringstream s(bytes.substr(body));
    std::string line;
    for (int64_t k = 0; k < n;) {
      PPRNET_CHECK(static_cast<bool>(std::getline(s, line)), "{}: point {} missing (file ends)",
                   where, k);
      const auto w = split(line);
      if (w.empty()) continue;
      PPRNET_CHECK(w.size() >= vals, "{}: point {} has {} values, expected {}", where, k, w.size(),
                   vals);
      Vec3f p;
      for (int a = 0; a < 3; ++a) {
        const std::string& tok = w[value_index[col[a]]];
        char* end = nullptr;
        const double d = std::strtod(tok.c_str(), &end);  // accepts nan / inf
        PPRNET_CHECK(end && *end == '\0', "{}: point {}: bad number '{}'", where, k, tok);
        p[a] = static_cast<float>(d);
      }
      out.push_back(p);
      ++k;
    }
  } else if (data == "binary") {
    PPRNET_CHECK(rec > 0 && static_cast<uint64_t>(n) <= (bytes.size() - body) / rec,
                 "{}: truncated: {} points of {} bytes need more than the {} bytes of data", where,
                 n, rec, bytes.size() - body);
    out.reserve(static_cast<size_t>(n));
    for (int64_t k = 0; k < n; ++k) {
      const char* r = bytes.data() + body + rec * static_cast<size_t>(k);
      out.emplace_back(
          static_cast<float>(io::decode_scalar(r + offset[col[0]], st(col[0]), false)),
          static_cast<float>(io::decode_scalar(r + offset[col[1]], st(col[1]), false)),
          static_cast<float>(io::decode_scalar(r + offset[col[2]], st(col[2]), false)));
    }
  } else {
    fail("{}: DATA '{}' is not supported (ascii or binary)", where, data);
  }
  return out;
}

std::vector<Vec3f> read_ply_points(const std::string& path) {
  return parse_ply_points(read_all(path), path);
}
std::vector<Vec3f> read_pcd_points(const std::string& path) {
  return parse_pcd_points(read_all(path), path);
}

std::vector<Vec3f> read_point_file(const std::string& path) {
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".ply") return read_ply_points(path);
  if (ext == ".pcd") return read_pcd_points(path);
  fail("point cloud file {}: unknown extension (expected .ply or .pcd)", path);
}

void write_points_ply(const std::string& path, const std::vector<Vec3f>& points,
                      const std::vector<PlyProperty>& properties) {
  std::string header = fmt::format(
      "ply\nformat binary_little_endian 1.0\ncomment pprnet\nelement vertex {}\nproperty float "
      "x\nproperty float y\nproperty float z\n",
      points.size());
  std::vector<std::string> names = {"x", "y", "z"};
  for (const auto& pr : properties) {
    PPRNET_CHECK(!pr.name.empty() && pr.name.find_first_of(" \t\r\n") == std::string::npos,
                 "{}: property name \"{}\" must be one word", path, pr.name);
    PPRNET_CHECK(std::find(names.begin(), names.end(), pr.name) == names.end(),
                 "{}: property \"{}\" given twice", path, pr.name);
    names.push_back(pr.name);
    const bool ints = std::holds_alternative<std::vector<int32_t>>(pr.values);
    const size_t count = std::visit([](const auto& v) { return v.size(); }, pr.values);
    PPRNET_CHECK(count == points.size(), "{}: {} points but {} values of \"{}\"", path,
                 points.size(), count, pr.name);
    header += fmt::format("property {} {}\n", ints ? "int" : "float", pr.name);
  }
  header += "end_header\n";
  const size_t stride = 4 * (3 + properties.size());
  std::string out = header;
  out.resize(header.size() + points.size() * stride);
  char* p = out.data() + header.size();
  auto put = [&p](const void* v) {  // little-endian hosts (x86, arm64)
    std::memcpy(p, v, 4);
    p += 4;
  };
  for (size_t i = 0; i < points.size(); ++i) {
    const float x = points[i].x(), y = points[i].y(), z = points[i].z();
    put(&x);
    put(&y);
    put(&z);
    for (const auto& pr : properties) std::visit([&](const auto& v) { put(&v[i]); }, pr.values);
  }
  io::write_file_atomic(path, out);
}

}  // namespace pprnet::infer
