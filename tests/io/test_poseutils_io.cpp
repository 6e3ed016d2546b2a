#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/poseutils_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <random>

namespace pprnet::io {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kData = PPRNET_SHARED_DATA_DIR;

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  Quat q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

std::string error_of(const json& j) {
  try {
    poseutils_from_json(j, "pu.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

json affine_json() {
  return {{"type", "AffinePoseUtils"},
          {"Lambda", to_json(Mat3(Vec3(0.01, 0.02, 0.03).asDiagonal()))},
          {"G", json::array({to_json(Mat3(Mat3::Identity()))})},
          {"Rref2i", to_json(Mat3(Mat3::Identity()))},
          {"tref2i", json::array({json::array({0.0}), json::array({0.0}), json::array({0.0})})},
          {"distance_threshold", 0.02}};
}

// A poseutils.json laid out as the official evaluation tool's files are
// (line breaks inside the arrays, "-0.0", tref2i as a column), with values
// written for this test; then the official bunny file, where present.
TEST(PoseUtilsIo, ReadsTheOfficialLayout) {
  const std::string fixture =
      (fs::path(::testing::TempDir()) / "pprnet_poseutils_official_layout.json").string();
  std::ofstream(fixture)
      << "{\n\"type\": \"AffinePoseUtils\",\n"
         "\"Lambda\": [[0.0312, 0.0, 0.0], \n            [0.0, 0.0405, 0.0], \n"
         "            [-0.0, 0.0, 0.0517]],\n            \n"
         "\"G\": [[[1.0, 0.0, 0.0], \n    [0.0, 1.0, 0.0], \n    [0.0, 0.0, 1.0]],\n"
         "      [[-1.0, 0.0, 0.0], \n    [0.0, -1.0, 0.0], \n    [0.0, 0.0, 1.0]]], \n\n"
         "\"Rref2i\": [[ 0.0  , -1.0,  0.0],\n       [ 1.0,  0.0  , -0.0 ],\n"
         "       [ 0.0,  0.0 ,  1.0 ]], \n    \n"
         "\"tref2i\": [[-0.0021], [0.0013], [-0.0047]],\n\n"
         "\"distance_threshold\": 0.0185\n\n}\n";
  const PoseUtils f = read_poseutils(fixture);
  EXPECT_EQ(f.type, PoseUtils::Type::Affine);
  EXPECT_DOUBLE_EQ(f.Lambda(1, 1), 0.0405);
  EXPECT_DOUBLE_EQ(f.Lambda(2, 0), 0.0);
  ASSERT_EQ(f.G.size(), 2u);
  EXPECT_EQ(f.G[1], Mat3(Vec3(-1, -1, 1).asDiagonal()));
  EXPECT_DOUBLE_EQ(f.Rref2i(0, 1), -1.0);
  EXPECT_DOUBLE_EQ(f.tref2i.z(), -0.0047);
  EXPECT_DOUBLE_EQ(f.distance_threshold, 0.0185);
  fs::remove(fixture);

  const std::string path = kData + "/sileane-bunny-sample/poseutils.json";
  if (!fs::exists(path)) return;
  const PoseUtils p = read_poseutils(path);
  EXPECT_EQ(p.type, PoseUtils::Type::Affine);
  EXPECT_DOUBLE_EQ(p.Lambda(0, 0), 0.0263663);
  EXPECT_DOUBLE_EQ(p.Lambda(1, 1), 0.0338224);
  EXPECT_DOUBLE_EQ(p.Lambda(2, 2), 0.0484393);
  ASSERT_EQ(p.G.size(), 1u);
  EXPECT_EQ(p.G[0], Mat3::Identity());
  EXPECT_DOUBLE_EQ(p.Rref2i(1, 2), -0.0172903);
  EXPECT_DOUBLE_EQ(p.tref2i.z(), -0.00695449);
  EXPECT_DOUBLE_EQ(p.distance_threshold, 0.023435524106);
}

TEST(PoseUtilsIo, RoundTripIsExactForRandomContents) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.001, 0.1);
  const std::string path = ::testing::TempDir() + "/pprnet_poseutils_roundtrip.json";
  for (int trial = 0; trial < 40; ++trial) {
    PoseUtils p;
    p.Rref2i = random_rotation(rng);
    p.tref2i = Vec3(u(rng), -u(rng), u(rng));
    p.distance_threshold = u(rng);
    if (trial % 2) {
      p.type = PoseUtils::Type::Revolution;
      p.lambda = u(rng);
      p.rotoreflection = trial % 4 == 1;
    } else {
      const Mat3 B = random_rotation(rng);
      p.Lambda = B * Vec3(u(rng), u(rng), u(rng)).asDiagonal() * B.transpose();
      p.G = {Mat3::Identity(), random_rotation(rng)};
    }
    write_poseutils(path, p);
    const PoseUtils q = read_poseutils(path);
    EXPECT_EQ(q.type, p.type);
    EXPECT_EQ(q.Rref2i, p.Rref2i);
    EXPECT_EQ(q.tref2i, p.tref2i);
    EXPECT_EQ(q.distance_threshold, p.distance_threshold);
    if (p.type == PoseUtils::Type::Revolution) {
      EXPECT_EQ(q.lambda, p.lambda);
      EXPECT_EQ(q.rotoreflection, p.rotoreflection);
    } else {
      EXPECT_EQ(q.Lambda, p.Lambda);
      ASSERT_EQ(q.G.size(), p.G.size());
      for (size_t k = 0; k < p.G.size(); ++k) EXPECT_EQ(q.G[k], p.G[k]);
    }
  }
  // The official layout: tref2i as a column.
  const json j = read_json_file(path);
  ASSERT_TRUE(j["tref2i"].is_array() && j["tref2i"].size() == 3);
  EXPECT_TRUE(j["tref2i"][0].is_array());
  fs::remove(path);
}

TEST(PoseUtilsIo, AcceptsVariants) {
  json j = affine_json();
  j["tref2i"] = json::array({0.1, 0.2, 0.3});  // a flat list
  EXPECT_EQ(poseutils_from_json(j, "pu.json").tref2i, Vec3(0.1, 0.2, 0.3));
  j.erase("Rref2i");
  j.erase("tref2i");
  const PoseUtils p = poseutils_from_json(j, "pu.json");
  EXPECT_EQ(p.Rref2i, Mat3::Identity());
  EXPECT_EQ(p.tref2i, Vec3::Zero());
  const json r = {{"type", "RevolutionPoseUtils"},
                  {"lambda", 0.03},
                  {"rotoreflection_symmetry", 1},
                  {"distance_threshold", 0.01}};
  EXPECT_TRUE(poseutils_from_json(r, "pu.json").rotoreflection);
}

TEST(PoseUtilsIo, BadFilesNameTheField) {
  auto expect_error = [](const json& j, const std::string& what) {
    const std::string e = error_of(j);
    EXPECT_NE(e.find("pu.json"), std::string::npos) << e;
    EXPECT_NE(e.find(what), std::string::npos) << "expected '" << what << "' in: " << e;
  };
  json j = affine_json();
  j["type"] = "SphericalPoseUtils";
  expect_error(j, "SphericalPoseUtils");
  j = affine_json();
  j.erase("type");
  expect_error(j, "type");
  j = affine_json();
  j.erase("Lambda");
  expect_error(j, "Lambda");
  j = affine_json();
  j["G"] = json::array();
  expect_error(j, "G");
  j = affine_json();
  j["G"] = json::array({to_json(Mat3(2.0 * Mat3::Identity()))});
  expect_error(j, "G[0]");
  j = affine_json();
  j["Rref2i"] = to_json(Mat3(Vec3(1, 1, -1).asDiagonal()));
  expect_error(j, "Rref2i");
  j = affine_json();
  j["distance_threshold"] = -1;
  expect_error(j, "distance_threshold");
  j = affine_json();
  j["distance_threshold"] = "big";
  expect_error(j, "distance_threshold");
  j = affine_json();
  j["tref2i"] = json::array({1, 2});
  expect_error(j, "tref2i");
  json r = {{"type", "RevolutionPoseUtils"},
            {"lambda", 0.0},
            {"rotoreflection_symmetry", false},
            {"distance_threshold", 0.01}};
  expect_error(r, "lambda");
  r["lambda"] = 0.02;
  r["rotoreflection_symmetry"] = "yes";
  expect_error(r, "rotoreflection_symmetry");
  EXPECT_THROW(read_poseutils(::testing::TempDir() + "/pprnet_no_such_poseutils.json"), Error);
}

}  // namespace
}  // namespace pprnet::io
