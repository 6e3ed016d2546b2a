#include "pprnet/io/json_io.h"

#include "pprnet/core/error.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace pprnet::io {

using nlohmann::json;

json read_json_file(const std::string& path) {
  // Regular files only, of a bounded size: a device or FIFO named as a JSON
  // file (e.g. "list:/dev/zero" in an object description) would read forever.
  constexpr std::uintmax_t kMaxJsonBytes = std::uintmax_t{1} << 30;  // 1 GiB
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  PPRNET_CHECK(!ec && std::filesystem::exists(st), "{}: cannot open file ({})", path,
               ec ? ec.message() : std::string("no such file"));
  PPRNET_CHECK(std::filesystem::is_regular_file(st), "{}: not a regular file", path);
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  PPRNET_CHECK(!ec && size <= kMaxJsonBytes,
               "{}: {} bytes: larger than the {} bytes a JSON file may have", path, ec ? 0 : size,
               kMaxJsonBytes);
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "{}: cannot open file ({})", path, std::strerror(errno));
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return json::parse(ss.str());
  } catch (const json::parse_error& e) {
    fail("{}: malformed JSON at byte {}: {}", path, e.byte, e.what());
  } catch (const json::exception& e) {  // e.g. out_of_range 406: a number like 1e309
    fail("{}: malformed JSON: {}", path, e.what());
  }
}

void write_file_atomic(const std::string& path, const std::string& content) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::string tmpl = (dir / ("." + target.filename().string() + ".tmpXXXXXX")).string();
  const int fd = mkstemp(tmpl.data());
  PPRNET_CHECK(fd >= 0, "{}: cannot create a temporary file in {} ({})", path, dir.string(),
               std::strerror(errno));
  size_t off = 0;
  while (off < content.size()) {
    const ssize_t n = ::write(fd, content.data() + off, content.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmpl.c_str());
      fail("{}: write failed ({})", path, std::strerror(err));
    }
    off += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmpl.c_str());
    fail("{}: write failed ({})", path, std::strerror(err));
  }
  // mkstemp creates 0600; give the usual 0644 (less umask).
  const mode_t um = ::umask(0);
  ::umask(um);
  ::chmod(tmpl.c_str(), 0666 & ~um);
  if (std::rename(tmpl.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmpl.c_str());
    fail("{}: cannot rename temporary file into place ({})", path, std::strerror(err));
  }
}

void write_json_file(const std::string& path, const json& j, int indent) {
  write_file_atomic(path, j.dump(indent) + "\n");
}

std::string describe(const json& j) {
  if (j.is_array()) return fmt::format("a list of {}", j.size());
  if (j.is_object()) return fmt::format("an object with {} fields", j.size());
  if (j.is_string()) {
    const auto& s = j.get_ref<const std::string&>();
    std::string out = s.substr(0, 40);
    for (char& c : out)
      if (static_cast<unsigned char>(c) < 0x20 || c == '"' || c == '\\') c = '?';
    return "\"" + out + (s.size() > 40 ? "...\"" : "\"");
  }
  if (j.is_binary()) return "binary data";
  return j.dump();  // number, boolean, null
}

const json& field(const json& j, const char* key, const std::string& where) {
  PPRNET_CHECK(j.is_object(), "{}: expected a JSON object", where);
  const auto it = j.find(key);
  PPRNET_CHECK(it != j.end(), "{}: missing field \"{}\"", where, key);
  return *it;
}

double get_number(const json& j, const std::string& where) {
  PPRNET_CHECK(j.is_number(), "{}: expected a number, got {}", where, describe(j));
  const double v = j.get<double>();
  PPRNET_CHECK(std::isfinite(v), "{}: non-finite number", where);
  return v;
}

Mat3 get_mat3(const json& j, const std::string& where) {
  PPRNET_CHECK(j.is_array() && j.size() == 3, "{}: expected a 3x3 matrix (3 rows)", where);
  Mat3 m;
  for (int r = 0; r < 3; ++r) {
    const auto& row = j[r];
    PPRNET_CHECK(row.is_array() && row.size() == 3, "{}: row {} is not 3 numbers", where, r);
    for (int c = 0; c < 3; ++c)
      m(r, c) = get_number(row[c], fmt::format("{}[{}][{}]", where, r, c));
  }
  return m;
}

Vec3 get_vec3(const json& j, const std::string& where) {
  PPRNET_CHECK(j.is_array() && j.size() == 3, "{}: expected 3 numbers", where);
  Vec3 v;
  for (int i = 0; i < 3; ++i) {
    const json* e = &j[i];
    if (e->is_array()) {  // column vector [[x],[y],[z]]
      PPRNET_CHECK(e->size() == 1, "{}[{}]: expected one number", where, i);
      e = &(*e)[0];
    }
    v[i] = get_number(*e, fmt::format("{}[{}]", where, i));
  }
  return v;
}

json to_json(const Mat3& m) {
  json j = json::array();
  for (int r = 0; r < 3; ++r) j.push_back({m(r, 0), m(r, 1), m(r, 2)});
  return j;
}

json to_json(const Vec3& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace pprnet::io
