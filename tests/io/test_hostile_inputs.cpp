// Regression tests of the hostile-input audit (issue 12 §1, docs/robustness.md):
// every listed file that crashed, hung, over-allocated or gave an unnamed
// error now gives one pprnet::Error naming the file and the fault. Inputs
// are generated in a temporary folder.
#include "pprnet/core/error.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/object_io.h"
#include "pprnet/io/png_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/io/scene_io.h"

#include <gtest/gtest.h>

#include "test_errors.h"
#include <zlib.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

namespace pprnet::io {
namespace {

namespace fs = std::filesystem;

class HostileInputs : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pprnet_hostile_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& content) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  }
  fs::path dir_;
};

using pprnet::test_errors::error_of;

template <typename T>
void put_be(std::string& s, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

TriangleMesh tetra() {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.1, 0}, {0, 0, 0.1}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  return m;
}

const char* kAsciiTriangleHeader =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0\n1 0 0\n0 1 0\n";

// ---------------------------------------------------------------------------
// Meshes (Assimp used to segfault, abort in TriangulateProcess or loop).
// ---------------------------------------------------------------------------

TEST_F(HostileInputs, MeshPlyNegativeFaceIndex) {
  const std::string p = write("neg.ply", std::string(kAsciiTriangleHeader) + "3 0 1 -5\n");
  EXPECT_ERROR_WITH(load_mesh(p), p, "face 0 refers to vertex -5");
}

TEST_F(HostileInputs, MeshPlyOutOfRangeFaceIndexAndBigFaceCount) {
  const std::string p = write("range.ply", std::string(kAsciiTriangleHeader) + "3 0 1 3\n");
  EXPECT_ERROR_WITH(load_mesh(p), p, "refers to vertex 3");
  // A face count byte of 255 in pprnet's own big-endian format: the list
  // runs past the end of the file.
  write_mesh_ply((dir_ / "be.ply").string(), tetra(), {true, false});
  std::ifstream in(dir_ / "be.ply", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t faces = bytes.size() - 4 * 13;
  ASSERT_EQ(bytes[faces], 3);
  std::string b = bytes;
  b[faces] = static_cast<char>(255);
  const std::string q = write("count255.ply", b);
  EXPECT_ERROR_WITH(load_mesh(q), q, "list 'vertex_indices' has 255 items");
}

TEST_F(HostileInputs, MeshBigEndianPlyTruncationsAndMutationsNeverCrash) {
  // pprnet's own mesh format, every truncation and 400 random mutations:
  // each loads or gives pprnet::Error naming the file (no crash, no hang).
  write_mesh_ply((dir_ / "be.ply").string(), tetra(), {true, false});
  std::ifstream in(dir_ / "be.ply", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string p = (dir_ / "m.ply").string();
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t n = 1; n < bytes.size(); ++n) {
    std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes.substr(0, n);
    const std::string e = error_of([&] { load_mesh(p); });
    EXPECT_NE(e.find(p), std::string::npos) << "cut at " << n << ": " << e;
  }
  std::mt19937 rng(12);
  for (int trial = 0; trial < 400; ++trial) {
    std::string m = bytes;
    for (int k = 0; k < 1 + trial % 4; ++k) {
      const size_t at = rng() % m.size();
      m[at] = static_cast<char>(trial % 3 == 0 ? 255 : rng() % 256);
    }
    std::ofstream(p, std::ios::binary | std::ios::trunc) << m;
    const std::string e = error_of([&] { load_mesh(p); });
    if (!e.empty()) {
      EXPECT_NE(e.find(p), std::string::npos) << e;
    }
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 30.0);
}

TEST_F(HostileInputs, MeshPlyHugeCountsAreRefusedBeforeAllocating) {
  const std::string p = write(
      "huge.ply",
      "ply\nformat ascii 1.0\nelement junk 1000000000000000000\nproperty uchar a\n"
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1\n");
  EXPECT_ERROR_WITH(load_mesh(p), p, "'junk' declares 1000000000000000000 records");
  const std::string q = write("hugev.ply",
                              "ply\nformat binary_big_endian 1.0\nelement vertex "
                              "1000000000000000000\nproperty float x\nproperty float y\n"
                              "property float z\nend_header\n\x01\x02");
  EXPECT_ERROR_WITH(load_mesh(q), q, "more than the rest of the file holds");
}

TEST_F(HostileInputs, MeshObjAndStlBadIndicesAndTruncation) {
  const std::string o = write("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -5\n");
  EXPECT_ERROR_WITH(load_mesh(o), o, "line 4", "relative index -5");
  const std::string o2 = write("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n");
  EXPECT_ERROR_WITH(load_mesh(o2), o2, "refers to vertex 99");
  const std::string o3 = write("junk.obj", "v 0 0 0\nv 1 0 0\nv 0 1e309x 0\nf 1 2 3\n");
  EXPECT_ERROR_WITH(load_mesh(o3), o3, "line 3", "bad number");
  std::string stl(80, ' ');
  const uint32_t n = 1000;
  stl.append(reinterpret_cast<const char*>(&n), 4);
  stl += std::string(50, '\0');
  const std::string s = write("cut.stl", stl);
  EXPECT_ERROR_WITH(load_mesh(s), s, "header says 1000 triangles");
}

TEST_F(HostileInputs, MeshQuadIsSplitInsideAndFarVerticesAreRefused) {
  // A non-convex quad A B C D with D = (0.8, 0.2) inside triangle ABC: split
  // along AC it would cover 0.5 + 0.3 m²; split at the reflex D it covers
  // its true area 0.5 − 0.3 = 0.2 m².
  const std::string p = write("dart.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0.8 0.2 0\nf 1 2 3 4\n");
  MeshLoadReport r;
  const TriangleMesh m = load_mesh(p, {}, &r);
  ASSERT_EQ(m.num_triangles(), 2u);
  double area = 0;
  for (const auto& t : m.triangles)
    area += 0.5 * (m.vertices[t[1]] - m.vertices[t[0]])
                      .cross(m.vertices[t[2]] - m.vertices[t[0]])
                      .norm();
  EXPECT_NEAR(area, 0.2, 1e-9);
  const std::string far = write("far.obj", "v 0 0 0\nv 1e7 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_ERROR_WITH(load_mesh(far), far, "more than 1e+06 m from the origin");
}

TEST_F(HostileInputs, MeshOtherFormatsGoThroughAssimpValidation) {
  // OFF goes to Assimp (validation on, no Assimp post-processing): a valid
  // file loads; every truncation and corrupted index loads or is an error
  // naming the file — never a crash.
  const std::string off =
      "OFF\n4 4 0\n0 0 0\n0.1 0 0\n0 0.1 0\n0 0 0.1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  MeshLoadReport r;
  const TriangleMesh m = load_mesh(write("ok.off", off), {}, &r);
  EXPECT_EQ(m.num_triangles(), 4u);
  EXPECT_TRUE(r.watertight);
  std::vector<std::string> bad;
  for (size_t n = 1; n < off.size(); n += 3) bad.push_back(off.substr(0, n));
  for (const char* idx : {"-5", "7", "4294967295", "255"}) {
    std::string b = off;
    b.replace(b.rfind("3 1 2 3"), 7, std::string("3 1 2 ") + idx);
    bad.push_back(b);
    b = off;
    b.replace(b.rfind("3 1 2 3"), 1, idx);
    bad.push_back(b);
  }
  for (const auto& b : bad) {
    const std::string p = write("bad.off", b);
    const std::string e = error_of([&] { load_mesh(p); });
    if (!e.empty()) {
      EXPECT_NE(e.find(p), std::string::npos) << e;
    }
  }
}

// ---------------------------------------------------------------------------
// camera_params.txt
// ---------------------------------------------------------------------------

std::string camera_text() { return camera_params_to_string(default_camera()); }

std::string replace_line(std::string t, const std::string& key, const std::string& line) {
  const size_t b = t.find(key + "\t");
  const size_t e = t.find('\n', b);
  return t.replace(b, e - b, line);
}

TEST_F(HostileInputs, CameraNumbersAreWholeTokens) {
  // "fu 8\0 50" was read as 8.
  const std::string nul = replace_line(camera_text(), "fu", std::string("fu\t8\0" "50", 6));
  const std::string p = write("camera_params.txt", nul);
  EXPECT_ERROR_WITH(read_camera_params(p), p, "control character");
  EXPECT_ERROR_WITH(parse_camera_params(replace_line(camera_text(), "fu", "fu\t850abc"), "cam"),
                    "cam", "\"fu\"", "850abc", "not a number");
  EXPECT_ERROR_WITH(parse_camera_params(replace_line(camera_text(), "fu", "fu\t0x352"), "cam"),
                    "not a number");
  EXPECT_ERROR_WITH(parse_camera_params(replace_line(camera_text(), "fu", "fu\tinf"), "cam"),
                    "not a number");
}

TEST_F(HostileInputs, CameraValuesOutOfRange) {
  // cu = 3.4e39 is finite as a double but not as a float downstream.
  EXPECT_ERROR_WITH(parse_camera_params(replace_line(camera_text(), "cu", "cu\t3.4e39"), "cam"),
                    "cam", "principal point");
  EXPECT_ERROR_WITH(parse_camera_params(replace_line(camera_text(), "fu", "fu\t1e300"), "cam"),
                    "focal");
  EXPECT_ERROR_WITH(
      parse_camera_params(replace_line(replace_line(camera_text(), "width", "width\t65535"),
                                       "height", "height\t65535"),
                          "cam"),
      "cam", "exceeds the limit");
  EXPECT_ERROR_WITH(
      parse_camera_params(replace_line(camera_text(), "location", "location\t0\t0\t1e30"), "cam"),
      "location");
}

// ---------------------------------------------------------------------------
// PNG
// ---------------------------------------------------------------------------

void chunk(std::string& s, const char* type, const std::string& data) {
  put_be<uint32_t>(s, static_cast<uint32_t>(data.size()));
  const std::string td = std::string(type, 4) + data;
  s += td;
  put_be<uint32_t>(s, static_cast<uint32_t>(
                          crc32(0, reinterpret_cast<const Bytef*>(td.data()), td.size())));
}

/// A PNG that declares w × h 16-bit grey pixels and holds (almost) nothing.
std::string tiny_png(uint32_t w, uint32_t h) {
  std::string s = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  put_be<uint32_t>(ihdr, w);
  put_be<uint32_t>(ihdr, h);
  ihdr += std::string("\x10\x00\x00\x00\x00", 5);
  chunk(s, "IHDR", ihdr);
  chunk(s, "IDAT", std::string("\x78\x9c\x03\x00\x00\x00\x00\x01", 8));
  chunk(s, "IEND", "");
  return s;
}

TEST_F(HostileInputs, PngDeclaredSizeIsCheckedBeforeAllocation) {
  const std::string huge = tiny_png(65535, 65535);
  EXPECT_LT(huge.size(), 80u);
  const std::string p = write("huge.png", huge);
  EXPECT_ERROR_WITH(read_png16(p), p, "65535x65535 exceeds the limit");
  EXPECT_ERROR_WITH(read_png_rgba(p), p, "exceeds the limit");
  // Under the cap but more than the file could hold.
  const std::string q = write("big.png", tiny_png(5000, 5000));
  EXPECT_ERROR_WITH(read_png16(q), q, "too small to hold its declared 5000x5000 image");
  // The camera's size, when known, is checked from the header.
  Image16 img(8, 6, 1, 7);
  const std::string r = (dir_ / "small.png").string();
  write_png16(r, img);
  EXPECT_ERROR_WITH(read_png16(r, 506, 474), r, "8x6, expected 506x474");
  EXPECT_EQ(read_png16(r, 8, 6).width, 8);
}

// ---------------------------------------------------------------------------
// JSON (gt, results, poseutils, object descriptions)
// ---------------------------------------------------------------------------

TEST_F(HostileInputs, JsonNumberOverflowNamesTheFile) {
  const std::string p =
      write("gt.json", R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [1e309, 0, 0],)"
                       R"( "segmentation_id": 1, "occlusion_rate": 0}])");
  EXPECT_ERROR_WITH(read_ground_truth(p), p, "number overflow");
  EXPECT_ERROR_WITH(read_results(p), p);
  EXPECT_ERROR_WITH(read_poseutils(p), p);
  EXPECT_ERROR_WITH(read_object_description(p), p);
}

TEST_F(HostileInputs, JsonFromADeviceOrFolderIsRefusedNotReadForever) {
  // A symmetry list naming /dev/zero read forever before the fix.
  const std::string p = write("object.json", R"({"name": "x", "mesh": "m.ply", "symmetry": "list:/dev/zero"})");
  EXPECT_ERROR_WITH(read_object_description(p), "/dev/zero");
  EXPECT_ERROR_WITH(read_ground_truth("/dev/zero"), "/dev/zero", "not a regular file");
  EXPECT_ERROR_WITH(read_ground_truth("/tmp"), "/tmp", "not a regular file");
  EXPECT_ERROR_WITH(read_ground_truth("/nonexistent/gt.json"), "/nonexistent/gt.json");
}

}  // namespace
}  // namespace pprnet::io
