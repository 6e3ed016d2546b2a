#include "pprnet/core/error.h"
#include "pprnet/infer/point_file.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include <unistd.h>

namespace pprnet::infer {
namespace {

std::vector<Vec3f> random_points(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<Vec3f> p(n);
  for (auto& q : p) q = Vec3f(u(rng), u(rng), 1.f + u(rng));
  return p;
}

template <typename T>
void put(std::string& s, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

// A PLY with an extra property before x and a face element after the vertices.
std::string make_ply(const std::vector<Vec3f>& p, const std::string& format, bool doubles) {
  std::string s = "ply\nformat " + format + " 1.0\ncomment test\nelement vertex " +
                  std::to_string(p.size()) + "\nproperty uchar flag\n";
  const char* t = doubles ? "double" : "float";
  s += std::string("property ") + t + " x\nproperty " + t + " y\nproperty " + t + " z\n";
  s += "element face 0\nproperty list uchar int vertex_indices\nend_header\n";
  const bool be = format == "binary_big_endian";
  for (const auto& q : p) {
    if (format == "ascii") {
      char line[128];
      std::snprintf(line, sizeof line, "7 %.9g %.9g %.9g\n", q.x(), q.y(), q.z());
      s += line;
      continue;
    }
    put<uint8_t>(s, 7, be);
    for (int a = 0; a < 3; ++a) {
      if (doubles)
        put<double>(s, q[a], be);
      else
        put<float>(s, q[a], be);
    }
  }
  return s;
}

TEST(PointFile, PlyAsciiAndBinaryRoundTrip) {
  const auto p = random_points(257, 3);
  for (const char* f : {"ascii", "binary_little_endian", "binary_big_endian"})
    for (bool d : {false, true}) {
      const auto q = parse_ply_points(make_ply(p, f, d), "test.ply");
      ASSERT_EQ(q.size(), p.size()) << f;
      for (size_t i = 0; i < p.size(); ++i) EXPECT_LT((p[i] - q[i]).norm(), 1e-6) << f << i;
    }
}

TEST(PointFile, PcdAsciiAndBinaryRoundTrip) {
  const auto p = random_points(100, 5);
  std::string head =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
      "WIDTH 100\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 100\n";
  std::string ascii = head + "DATA ascii\n";
  std::string binary = head + "DATA binary\n";
  for (const auto& q : p) {
    char line[128];
    std::snprintf(line, sizeof line, "%.9g %.9g %.9g 4278190080\n", q.x(), q.y(), q.z());
    ascii += line;
    for (int a = 0; a < 3; ++a) put<float>(binary, q[a], false);
    put<uint32_t>(binary, 42, false);
  }
  for (const auto* s : {&ascii, &binary}) {
    const auto q = parse_pcd_points(*s, "test.pcd");
    ASSERT_EQ(q.size(), p.size());
    for (size_t i = 0; i < p.size(); ++i) EXPECT_LT((p[i] - q[i]).norm(), 1e-6);
  }
  // NaN points (organised clouds have them) are read as NaN.
  const std::string nan_pcd =
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nDATA ascii\n"
      "nan nan nan\n0.1 0.2 1.0\n";
  const auto q = parse_pcd_points(nan_pcd, "nan.pcd");
  ASSERT_EQ(q.size(), 2u);
  EXPECT_TRUE(std::isnan(q[0].x()));
  EXPECT_FLOAT_EQ(q[1].z(), 1.0f);
}

TEST(PointFile, BadFilesNameTheFault) {
  const auto p = random_points(10, 1);
  std::string ply = make_ply(p, "binary_little_endian", false);
  ply.resize(ply.size() - 5);
  try {
    parse_ply_points(ply, "cut.ply");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cut.ply: truncated"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_ply_points("not a ply", "x.ply"), Error);
  EXPECT_THROW(parse_ply_points("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                "end_header\n1\n",
                                "noyz.ply"),
               Error);
  EXPECT_THROW(parse_pcd_points("FIELDS x y z\nWIDTH 1\nDATA binary_compressed\n", "c.pcd"), Error);
  EXPECT_THROW(parse_pcd_points("FIELDS x y z\nWIDTH 3\nDATA ascii\n1 2 3\n", "short.pcd"), Error);
  EXPECT_THROW(read_point_file("/nonexistent/cloud.ply"), Error);
  EXPECT_THROW(read_point_file("cloud.xyz"), Error);
  // From a file on disk, by extension.
  const auto path = std::filesystem::temp_directory_path() / "pprnet_point_file_test.PLY";
  std::ofstream(path, std::ios::binary) << make_ply(p, "ascii", false);
  EXPECT_EQ(read_point_file(path.string()).size(), p.size());
  std::filesystem::remove(path);
}

TEST(PointFile, LabelledPointsRoundTripAndKeepTheirLabels) {
  const auto pts = random_points(257, 3);
  std::vector<int32_t> labels(pts.size());
  for (size_t i = 0; i < labels.size(); ++i) labels[i] = static_cast<int32_t>(i % 7) - 1;
  const auto path = (std::filesystem::temp_directory_path() /
                     ("pprnet_labelled_" + std::to_string(::getpid()) + ".ply"))
                        .string();
  write_points_ply(path, pts, {PlyProperty{"detection", labels}});
  const auto back = read_ply_points(path);
  ASSERT_EQ(back.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_EQ(back[i], pts[i]) << i;
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(bytes.find("property int detection\n"), std::string::npos);
  const size_t head = bytes.find("end_header\n") + 11;
  ASSERT_EQ(bytes.size(), head + 16 * pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    int32_t l;
    std::memcpy(&l, bytes.data() + head + 16 * i + 12, 4);
    EXPECT_EQ(l, labels[i]) << i;
  }
  std::filesystem::remove(path);
  labels.pop_back();
  EXPECT_THROW(write_points_ply(path, pts, {PlyProperty{"label", labels}}), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(PointFile, PointsWithPropertiesKeepEachInItsOrderAndRefuseBadOnes) {
  const auto pts = random_points(33, 5);
  std::vector<int32_t> det_v;
  std::vector<float> vis_v, cx_v;
  for (size_t i = 0; i < pts.size(); ++i) {
    det_v.push_back(static_cast<int32_t>(i) - 3);
    vis_v.push_back(0.25f * static_cast<float>(i));
    cx_v.push_back(-static_cast<float>(i));
  }
  const PlyProperty det{"detection", det_v}, vis{"visibility", vis_v}, cx{"cx", cx_v};
  const auto path = (std::filesystem::temp_directory_path() /
                     ("pprnet_props_" + std::to_string(::getpid()) + ".ply"))
                        .string();
  write_points_ply(path, pts, {det, vis, cx});
  const auto back = read_ply_points(path);
  ASSERT_EQ(back.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_EQ(back[i], pts[i]) << i;
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(bytes.find("property float z\nproperty int detection\nproperty float visibility\n"
                       "property float cx\nend_header\n"),
            std::string::npos);
  const size_t head = bytes.find("end_header\n") + 11;
  ASSERT_EQ(bytes.size(), head + 24 * pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    int32_t l;
    float v, c;
    std::memcpy(&l, bytes.data() + head + 24 * i + 12, 4);
    std::memcpy(&v, bytes.data() + head + 24 * i + 16, 4);
    std::memcpy(&c, bytes.data() + head + 24 * i + 20, 4);
    EXPECT_EQ(l, det_v[i]) << i;
    EXPECT_EQ(v, vis_v[i]) << i;
    EXPECT_EQ(c, cx_v[i]) << i;
  }
  std::filesystem::remove(path);
  std::vector<float> shorter = vis_v;
  shorter.pop_back();
  for (const auto& bad :
       std::vector<std::vector<PlyProperty>>{{PlyProperty{"short", shorter}},
                                             {PlyProperty{"none", std::vector<int32_t>{}}},
                                             {PlyProperty{"two words", vis_v}},
                                             {vis, vis},
                                             {PlyProperty{"x", vis_v}}}) {
    EXPECT_THROW(write_points_ply(path, pts, bad), Error);
    EXPECT_FALSE(std::filesystem::exists(path));
  }
  // No points (an empty crop): a valid file of zero vertices, each column declared by its type.
  write_points_ply(path, {},
                   {PlyProperty{"detection", std::vector<int32_t>{}},
                    PlyProperty{"visibility", std::vector<float>{}}});
  EXPECT_TRUE(read_ply_points(path).empty());
  std::ifstream in0(path, std::ios::binary);
  const std::string empty((std::istreambuf_iterator<char>(in0)), std::istreambuf_iterator<char>());
  EXPECT_NE(empty.find("element vertex 0\n"), std::string::npos);
  EXPECT_NE(empty.find("property int detection\nproperty float visibility\nend_header\n"),
            std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace pprnet::infer
