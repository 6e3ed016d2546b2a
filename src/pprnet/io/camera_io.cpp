#include "pprnet/io/camera_io.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/png_io.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

namespace pprnet {

namespace io {
namespace {

// What the messages show of a token: printable ASCII, at most 40 characters.
std::string shown(const std::string& tok) {
  std::string s = tok.substr(0, 40);
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  return s;
}

// A whole-token decimal number: digits, sign, point and exponent only
// (no hex, no "inf"/"nan", nothing trailing — an embedded NUL included).
double parse_number(const std::string& tok, const std::string& where, const std::string& key) {
  const bool chars_ok = !tok.empty() && tok.size() <= 64 &&
                        tok.find_first_not_of("0123456789+-.eE") == std::string::npos;
  const char* s = tok.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = chars_ok ? std::strtod(s, &end) : 0.0;
  PPRNET_CHECK(chars_ok && end == s + tok.size(), "{}: key \"{}\": \"{}\" is not a number",
               where, key, shown(tok));
  PPRNET_CHECK(std::isfinite(v), "{}: key \"{}\": value {} is not finite", where, key, shown(tok));
  return v;
}

/// The camera from its fields, given by `get(key, n)` (n numbers) and
/// `get_int(key)` (a positive integer), both throwing a named error; the
/// rotation quaternion (w x y z) must have norm 1 ± 1e-3 and is normalised.
template <typename Get, typename GetInt>
Camera build_camera(const Get& get, const GetInt& get_int, const std::string& where) {
  Camera c;
  c.width = get_int("width");
  c.height = get_int("height");
  c.fu = get("fu", 1)[0];
  c.fv = get("fv", 1)[0];
  c.cu = get("cu", 1)[0];
  c.cv = get("cv", 1)[0];
  c.clip_start = get("clip_start", 1)[0];
  c.clip_end = get("clip_end", 1)[0];
  const auto loc = get("location", 3);
  const auto rot = get("rotation", 4);
  c.T_world_cam.t = Vec3(loc[0], loc[1], loc[2]);
  Quat q(rot[0], rot[1], rot[2], rot[3]);
  const double n = q.norm();
  PPRNET_CHECK(std::abs(n - 1.0) < 1e-3, "{}: key \"rotation\": quaternion norm {} is not 1", where,
               n);
  q.normalize();
  c.T_world_cam.R = q.toRotationMatrix();
  c.validate(where);
  return c;
}

}  // namespace

Camera parse_camera_params(const std::string& text, const std::string& where) {
  std::map<std::string, std::vector<std::string>> fields;
  std::istringstream in(text);
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    for (const char ch : line)
      PPRNET_CHECK(ch == '\t' || static_cast<unsigned char>(ch) >= 0x20,
                   "{}: line {}: control character 0x{:02x} (not a text file?)", where, lineno,
                   static_cast<unsigned>(static_cast<unsigned char>(ch)));
    std::istringstream ls(line);
    std::string key;
    if (!(ls >> key) || key[0] == '#') continue;
    std::vector<std::string> vals;
    std::string tok;
    while (ls >> tok) vals.push_back(tok);
    PPRNET_CHECK(!fields.count(key), "{}: line {}: key \"{}\" given twice", where, lineno,
                 shown(key));
    fields[key] = std::move(vals);
  }
  auto get = [&](const std::string& key, size_t n) {
    const auto it = fields.find(key);
    PPRNET_CHECK(it != fields.end(), "{}: missing key \"{}\"", where, key);
    PPRNET_CHECK(it->second.size() == n, "{}: key \"{}\" has {} values, expected {}", where, key,
                 it->second.size(), n);
    std::vector<double> out;
    for (const auto& t : it->second) out.push_back(parse_number(t, where, key));
    return out;
  };
  auto get_int = [&](const std::string& key) {
    const double v = get(key, 1)[0];
    PPRNET_CHECK(v == std::floor(v) && v > 0 && v < 1e6,
                 "{}: key \"{}\": {} is not a positive "
                 "integer",
                 where, key, v);
    return static_cast<int>(v);
  };
  return build_camera(get, get_int, where);
}

Camera read_camera_params(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "{}: cannot open camera parameters ({})", path, std::strerror(errno));
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_camera_params(ss.str(), path);
}

std::string camera_params_to_string(const Camera& c) {
  const Quat q(c.T_world_cam.R);
  std::string s;
  s += fmt::format("width\t{}\n", c.width);
  s += fmt::format("height\t{}\n", c.height);
  s += fmt::format("fu\t{}\n", c.fu);
  s += fmt::format("fv\t{}\n", c.fv);
  s += fmt::format("cu\t{}\n", c.cu);
  s += fmt::format("cv\t{}\n", c.cv);
  s += fmt::format("clip_start\t{}\n", c.clip_start);
  s += fmt::format("clip_end\t{}\n", c.clip_end);
  s += fmt::format("location\t{}\t{}\t{}\n", c.T_world_cam.t.x(), c.T_world_cam.t.y(),
                   c.T_world_cam.t.z());
  s += fmt::format("rotation\t{}\t{}\t{}\t{}\n", q.w(), q.x(), q.y(), q.z());
  return s;
}

void write_camera_params(const std::string& path, const Camera& cam) {
  cam.validate(path);
  write_file_atomic(path, camera_params_to_string(cam));
}

Camera camera_from_json(const nlohmann::json& j, const std::string& where) {
  PPRNET_CHECK(j.is_object(), "{}: the camera must be a JSON object", where);
  auto get = [&](const std::string& key, size_t n) {
    PPRNET_CHECK(j.contains(key), "{}: missing field \"{}\"", where, key);
    const nlohmann::json& v = j[key];
    std::vector<double> out;
    if (n == 1 && v.is_number()) {
      out.push_back(v.get<double>());
    } else {
      PPRNET_CHECK(v.is_array() && v.size() == n, "{}: \"{}\" must be {} {}", where, key,
                   n == 1 ? "a" : std::to_string(n), n == 1 ? "number" : "numbers");
      for (const auto& x : v) {
        PPRNET_CHECK(x.is_number(), "{}: \"{}\" must be {} numbers", where, key, n);
        out.push_back(x.get<double>());
      }
    }
    for (const double x : out)
      PPRNET_CHECK(std::isfinite(x), "{}: \"{}\" is not finite", where, key);
    return out;
  };
  auto get_int = [&](const std::string& key) {
    PPRNET_CHECK(j.contains(key), "{}: missing field \"{}\"", where, key);
    const nlohmann::json& v = j[key];
    PPRNET_CHECK(v.is_number_integer() && v.get<int64_t>() >= 1 && v.get<int64_t>() < 1000000,
                 "{}: \"{}\" must be a positive integer below 1000000", where, key);
    return static_cast<int>(v.get<int64_t>());
  };
  return build_camera(get, get_int, where);
}

nlohmann::json camera_to_json(const Camera& c) {
  const Quat q(c.T_world_cam.R);
  return {{"width", c.width},
          {"height", c.height},
          {"fu", c.fu},
          {"fv", c.fv},
          {"cu", c.cu},
          {"cv", c.cv},
          {"clip_start", c.clip_start},
          {"clip_end", c.clip_end},
          {"location", {c.T_world_cam.t.x(), c.T_world_cam.t.y(), c.T_world_cam.t.z()}},
          {"rotation", {q.w(), q.x(), q.y(), q.z()}}};
}

}  // namespace io
}  // namespace pprnet
