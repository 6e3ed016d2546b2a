// Regression tests of the hostile-input audit (issue 12 §1) for point-cloud
// files (`predict --cloud`): wrapping sizes, huge declared counts and
// out-of-range coordinates give pprnet::Error naming the file, quickly.
#include "pprnet/cloud/point_cloud.h"
#include "pprnet/core/error.h"
#include "pprnet/infer/point_file.h"

#include <gtest/gtest.h>

#include "test_errors.h"

#include <chrono>
#include <cstring>
#include <functional>

namespace pprnet::infer {
namespace {

using pprnet::test_errors::error_of;

std::string le_floats(std::initializer_list<float> v) {
  std::string s;
  for (float f : v) s.append(reinterpret_cast<const char*>(&f), 4);
  return s;
}

TEST(HostilePointFiles, BinaryPlyElementSizeThatWrapsTheOffset) {
  // 2^61 records of 8 bytes before the vertices: rec * count wraps to 0.
  const std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement junk 2305843009213693952\n"
      "property double a\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n" +
      le_floats({1, 2, 3});
  EXPECT_ERROR_WITH(parse_ply_points(ply, "wrap.ply"), "wrap.ply", "'junk'",
                    "more than the file's");
}

TEST(HostilePointFiles, PcdCountSumThatWrapsTheRecordSize) {
  // Fields whose COUNTs make rec * n wrap: refused by the count limits.
  const std::string pcd =
      "FIELDS x y z w\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 4611686018427387904\n"
      "WIDTH 4\nHEIGHT 1\nDATA binary\n" +
      le_floats({1, 2, 3, 4});
  EXPECT_ERROR_WITH(parse_pcd_points(pcd, "wrap.pcd"), "wrap.pcd", "out of range");
  // A large (in-limit) COUNT and a point count whose product exceeds the data.
  const std::string pcd2 =
      "FIELDS x y z w\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1048576\nPOINTS 16\nDATA binary\n" +
      le_floats({1, 2, 3, 4});
  EXPECT_ERROR_WITH(parse_pcd_points(pcd2, "big.pcd"), "big.pcd", "truncated");
}

TEST(HostilePointFiles, AsciiPlyHugeElementBeforeVertexIsRefusedAtOnce) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement junk 1000000000000000000\nproperty float a\n"
      "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "1\n1 2 3\n";
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_ERROR_WITH(parse_ply_points(ply, "junk.ply"), "junk.ply", "1000000000000000000");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
}

TEST(HostilePointFiles, DeclaredCountsBeyondTheFileSizeAreRefusedBeforeReserve) {
  for (const char* fmt : {"ascii", "binary_big_endian"}) {
    const std::string ply = std::string("ply\nformat ") + fmt +
                            " 1.0\nelement vertex 1000000000000000000\nproperty float x\n"
                            "property float y\nproperty float z\nend_header\n1 2 3\n";
    EXPECT_ERROR_WITH(parse_ply_points(ply, "n.ply"), "n.ply", "1000000000000000000");
  }
  for (const char* data : {"ascii", "binary"}) {
    const std::string pcd =
        std::string("FIELDS x y z\nPOINTS 1000000000000000000\nDATA ") + data + "\n1 2 3\n";
    EXPECT_ERROR_WITH(parse_pcd_points(pcd, "n.pcd"), "n.pcd", "1000000000000000000");
    const std::string wh = std::string("FIELDS x y z\nWIDTH 4294967296\nHEIGHT 4294967296\nDATA ") +
                           data + "\n1 2 3\n";
    EXPECT_ERROR_WITH(parse_pcd_points(wh, "wh.pcd"), "wh.pcd", "4294967296");
  }
  EXPECT_ERROR_WITH(parse_pcd_points("FIELDS x y z\nCOUNT 1 1 1x\nPOINTS 1\nDATA ascii\n1 2 3\n",
                                     "t.pcd"),
                    "t.pcd", "bad integer '1x'");
}

TEST(HostilePointFiles, FarPointsAreDroppedLikeNonFiniteOnes) {
  // x = -1.7e38 used to reach the network (millimetres: -inf) and end in a
  // stack trace from three_interpolate; the reader keeps it, the predictor
  // drops it with the non-finite points (cloud::remove_non_finite).
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n-1.7e38 0 1\n0.1 0.1 1.2\nnan 0 1\n";
  cloud::PointCloud pc;
  pc.points = parse_ply_points(ply, "far.ply");
  ASSERT_EQ(pc.points.size(), 3u);
  EXPECT_EQ(cloud::remove_non_finite(pc), 2u);
  ASSERT_EQ(pc.points.size(), 1u);
  EXPECT_FLOAT_EQ(pc.points[0].z(), 1.2f);
}

}  // namespace
}  // namespace pprnet::infer
