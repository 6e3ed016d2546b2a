#include "pprnet/io/camera_io.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace pprnet;

namespace {

std::string tmp_path(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_test_camera_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

const std::string kSileane = std::string(PPRNET_SHARED_DATA_DIR) + "/sileane-camera_params.txt";

std::string valid_text() {
  return "width\t506\nheight\t474\nfu\t1152.31\nfv\t1152.31\ncu\t139.459\ncv\t237.001\n"
         "clip_start\t0.87599\nclip_end\t1.70602\nlocation\t-0.1\t0\t1.5\n"
         "rotation\t8.72098e-008\t1\t-4.57187e-009\t-9.94784e-010\n";
}

template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// A camera_params.txt as the Siléane dataset publishes it (tabs, the
// quaternion w x y z, "e-008" exponents): valid_text() holds its published
// values; the reference copy under PPRNET_SHARED_DATA_DIR is read as well
// when present.
TEST(CameraIo, ReadsSileaneCamera) {
  std::vector<std::string> files = {tmp_path("sileane_camera_params.txt")};
  write_text(files[0], valid_text());
  if (fs::exists(kSileane)) files.push_back(kSileane);
  for (const std::string& f : files) {
    SCOPED_TRACE(f);
    const Camera c = io::read_camera_params(f);
    EXPECT_EQ(c.width, 506);
    EXPECT_EQ(c.height, 474);
    EXPECT_DOUBLE_EQ(c.fu, 1152.31);
    EXPECT_DOUBLE_EQ(c.cu, 139.459);
    EXPECT_DOUBLE_EQ(c.cv, 237.001);
    EXPECT_DOUBLE_EQ(c.clip_start, 0.87599);
    EXPECT_DOUBLE_EQ(c.clip_end, 1.70602);
    EXPECT_TRUE(c.T_world_cam.t.isApprox(Vec3(-0.1, 0, 1.5)));
    // A half turn about x: the optical axis (+z) points down the world z.
    EXPECT_NEAR((c.T_world_cam.R - Vec3(1, -1, -1).asDiagonal().toDenseMatrix()).norm(), 0, 1e-6);
    EXPECT_NEAR((c.T_world_cam.R * Vec3(0, 0, 1) - Vec3(0, 0, -1)).norm(), 0, 1e-6);
  }
}

// The convention check: with "camera looks along +z" and u = fu x / z + cu,
// the bunny sample's visible instances project into the image at depths
// inside the clip range; fully hidden ones (rate 1) lie mostly outside.
TEST(CameraIo, SileaneGroundTruthProjectsIntoImage) {
  const std::string gt_dir = std::string(PPRNET_SHARED_DATA_DIR) + "/sileane-bunny-sample/gt";
  if (!fs::exists(kSileane) || !fs::exists(gt_dir)) GTEST_SKIP() << "no reference data";
  const Camera c = io::read_camera_params(kSileane);
  const Pose T_cam_world = c.T_world_cam.inverse();
  int visible = 0, visible_inside = 0, hidden = 0, hidden_outside = 0;
  for (const auto& entry : fs::directory_iterator(gt_dir)) {
    const nlohmann::json j = io::read_json_file(entry.path().string());
    for (const auto& inst : j) {
      const Vec3 t = io::get_vec3(inst.at("t"), entry.path().string());
      const double rate = inst.at("occlusion_rate").get<double>();
      const Vec3 p = T_cam_world * t;
      ASSERT_GT(p.z(), c.clip_start) << entry.path();
      ASSERT_LT(p.z(), c.clip_end) << entry.path();
      const Vec2 uv = c.project(p);
      // A centre may sit just outside the image while part of the object is
      // in view: allow 10 px (a bunny spans ~90 px).
      const double m = 10.0;
      const bool inside = uv.x() >= -0.5 - m && uv.x() < c.width - 0.5 + m && uv.y() >= -0.5 - m &&
                          uv.y() < c.height - 0.5 + m;
      if (rate < 0.5) {
        ++visible;
        visible_inside += inside;
        EXPECT_TRUE(inside) << entry.path() << " centre at " << uv.transpose() << " rate " << rate;
      } else if (rate > 0.999) {
        ++hidden;
        hidden_outside += !inside;
      }
    }
  }
  EXPECT_GT(visible, 100);
  EXPECT_EQ(visible_inside, visible);
  ASSERT_GT(hidden, 20);
  EXPECT_GT(hidden_outside, hidden / 2) << "fully occluded instances are mostly out of view";
}

TEST(CameraIo, RoundTripIsExact) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int k = 0; k < 8; ++k) {
    Camera c;
    c.width = 100 + k;
    c.height = 50 + 3 * k;
    c.fu = 500 + 100 * std::abs(U(rng));
    c.fv = 500 + 100 * std::abs(U(rng));
    c.cu = 50 + U(rng);
    c.cv = 25 + U(rng);
    c.clip_start = 0.5 + 0.1 * std::abs(U(rng));
    c.clip_end = 2.0 + std::abs(U(rng));
    c.T_world_cam.R = Quat(U(rng), U(rng), U(rng), U(rng)).normalized().toRotationMatrix();
    c.T_world_cam.t = Vec3(U(rng), U(rng), U(rng));
    const std::string path = tmp_path("cam.txt");
    io::write_camera_params(path, c);
    const Camera r = io::read_camera_params(path);
    EXPECT_EQ(r.width, c.width);
    EXPECT_EQ(r.height, c.height);
    EXPECT_EQ(r.fu, c.fu);
    EXPECT_EQ(r.fv, c.fv);
    EXPECT_EQ(r.cu, c.cu);
    EXPECT_EQ(r.cv, c.cv);
    EXPECT_EQ(r.clip_start, c.clip_start);
    EXPECT_EQ(r.clip_end, c.clip_end);
    EXPECT_EQ(r.T_world_cam.t, c.T_world_cam.t);
    EXPECT_LT((r.T_world_cam.R - c.T_world_cam.R).cwiseAbs().maxCoeff(), 1e-14);
  }
}

TEST(CameraIo, ProjectBackProjectRoundTrip) {
  const Camera c = default_camera();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0, 1);
  for (int k = 0; k < 1000; ++k) {
    const double u = U(rng) * c.width, v = U(rng) * c.height, z = 0.5 + U(rng);
    const Vec3 p = c.back_project(u, v, z);
    EXPECT_NEAR(p.z(), z, 1e-15);
    EXPECT_LT((c.project(p) - Vec2(u, v)).norm(), 1e-9);
    EXPECT_LT((c.ray_direction(u, v) * z - p).norm(), 1e-12);
  }
}

TEST(CameraIo, DefaultCameraSeesTheTote) {
  const Camera c = default_camera();
  EXPECT_NO_THROW(c.validate("default"));
  EXPECT_EQ(c.width, 506);
  EXPECT_EQ(c.height, 474);
  const Pose T_cw = c.T_world_cam.inverse();
  // Corners of a 600x400 mm tote, from the floor (z = 0) up to 0.25 m rims.
  for (double z : {0.0, 0.25}) {
    for (double x : {-0.3, 0.3}) {
      for (double y : {-0.2, 0.2}) {
        const Vec3 p = T_cw * Vec3(x, y, z);
        ASSERT_GT(p.z(), c.clip_start);
        ASSERT_LT(p.z(), c.clip_end);
        const Vec2 uv = c.project(p);
        EXPECT_GT(uv.x(), 10);
        EXPECT_LT(uv.x(), c.width - 10);
        EXPECT_GT(uv.y(), 10);
        EXPECT_LT(uv.y(), c.height - 10);
      }
    }
  }
}

TEST(CameraIo, ErrorsNameTheProblem) {
  const std::string path = tmp_path("bad.txt");
  EXPECT_NE(error_of([&] {
              io::read_camera_params(tmp_path("does_not_exist.txt"));
            }).find("does_not_exist.txt"),
            std::string::npos);

  std::string t = valid_text();
  t.erase(t.find("fv\t"), std::string("fv\t1152.31\n").size());
  write_text(path, t);
  std::string e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("missing key \"fv\""), std::string::npos) << e;
  EXPECT_NE(e.find(path), std::string::npos) << e;

  t = valid_text();
  t.replace(t.find("1152.31"), 7, "11x2.31");
  write_text(path, t);
  e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("\"fu\""), std::string::npos) << e;
  EXPECT_NE(e.find("11x2.31"), std::string::npos) << e;

  t = valid_text();
  t.replace(t.find("-0.1\t0\t1.5"), 10, "-0.1\t0");
  write_text(path, t);
  e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("\"location\" has 2 values, expected 3"), std::string::npos) << e;

  t = valid_text();
  t.replace(t.find("clip_end\t1.70602"), 16, "clip_end\t0.5");
  write_text(path, t);
  e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("clip"), std::string::npos) << e;

  t = valid_text();
  t.replace(t.find("rotation\t8.72098e-008\t1"), 23, "rotation\t8.72098e-008\t2");
  write_text(path, t);
  e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("quaternion"), std::string::npos) << e;

  t = valid_text() + "width\t10\n";
  write_text(path, t);
  e = error_of([&] { io::read_camera_params(path); });
  EXPECT_NE(e.find("twice"), std::string::npos) << e;

  Camera bad;
  bad.fu = -1;
  e = error_of([&] { io::write_camera_params(path, bad); });
  EXPECT_NE(e.find("focal"), std::string::npos) << e;
}

TEST(CameraIo, AcceptsSpacesAndCrLf) {
  std::string t = valid_text();
  for (auto& ch : t) {
    if (ch == '\t') ch = ' ';
  }
  std::string crlf;
  for (char ch : t) {
    if (ch == '\n') crlf += '\r';
    crlf += ch;
  }
  const Camera c = io::parse_camera_params(crlf, "text");
  EXPECT_EQ(c.width, 506);
  EXPECT_DOUBLE_EQ(c.T_world_cam.t.z(), 1.5);
}

// The camera as JSON (serve's "camera" object): round trip, and every
// missing or bad field named, as the file's keys are.
TEST(CameraIo, JsonRoundTripAndErrors) {
  Camera c = default_camera();
  c.T_world_cam.R = Quat(0.2, 0.9, -0.1, 0.3).normalized().toRotationMatrix();
  c.T_world_cam.t = Vec3(0.1, -0.2, 1.3);
  const nlohmann::json j = io::camera_to_json(c);
  const Camera r = io::camera_from_json(j, "camera");
  EXPECT_EQ(r.width, c.width);
  EXPECT_EQ(r.fu, c.fu);
  EXPECT_EQ(r.cv, c.cv);
  EXPECT_EQ(r.clip_end, c.clip_end);
  EXPECT_EQ(r.T_world_cam.t, c.T_world_cam.t);
  EXPECT_LT((r.T_world_cam.R - c.T_world_cam.R).cwiseAbs().maxCoeff(), 1e-14);
  // The file and the JSON give the same camera.
  const Camera f = io::parse_camera_params(io::camera_params_to_string(c), "t");
  EXPECT_EQ(f.cu, r.cu);

  auto broken = [&](const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json b = j;
    edit(b);
    return error_of([&] { io::camera_from_json(b, "camera"); });
  };
  EXPECT_NE(broken([](auto& b) { b.erase("fu"); }).find("\"fu\""), std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["width"] = 10.5; }).find("\"width\""), std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["width"] = -3; }).find("\"width\""), std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["cu"] = "1"; }).find("\"cu\""), std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["location"] = {1, 2}; }).find("\"location\""),
            std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["rotation"] = {2, 0, 0, 0}; }).find("quaternion"),
            std::string::npos);
  EXPECT_NE(broken([](auto& b) { b["fu"] = 1e300; }).find("camera"), std::string::npos);
  EXPECT_NE(error_of([] { io::camera_from_json(nlohmann::json::array(), "camera"); }).find("object"),
            std::string::npos);
}
