#include "pprnet/core/error.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"
#include "pprnet/model/net_config.h"
#include "pprnet/serve/server.h"

#include <gtest/gtest.h>

#include "model/tiny_config.h"
#include <httplib.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

namespace pprnet::serve {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A small camera and a depth image of a floor with a raised block on it.
using model::testing::tiny_config;

Camera test_camera() {
  Camera c;
  c.width = 64;
  c.height = 48;
  c.fu = c.fv = 100;
  c.cu = 31.5;
  c.cv = 23.5;
  c.clip_start = 0.8;
  c.clip_end = 1.6;
  c.T_world_cam.R = Eigen::Vector3d(1, -1, -1).asDiagonal();
  c.T_world_cam.t = Vec3(0, 0, 1.4);
  return c;
}

std::string depth_png_bytes(const Camera& cam, int width_override = 0) {
  DepthImage d(width_override ? width_override : cam.width, cam.height, 1, 1.4f);
  for (int y = 15; y < 30; ++y)
    for (int x = 20; x < 40 && x < d.width; ++x) d(x, y) = 1.33f;
  const fs::path p =
      fs::temp_directory_path() / ("pprnet_serve_depth_" + std::to_string(::getpid()) + "_" +
                                   std::to_string(width_override) + ".png");
  io::write_png16(p.string(), io::encode_depth_image(d, cam.clip_start, cam.clip_end));
  std::ifstream in(p, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(p);
  return bytes;
}

class ServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    PoseUtils pu;
    pu.Lambda = Eigen::Vector3d(0.02, 0.015, 0.01).asDiagonal();
    pu.distance_threshold = 0.01;
    predictor_ = new infer::Predictor(tiny_config(), {infer::ClassInfo::make("part", pu)});
    ServerOptions o;
    o.host = "127.0.0.1";
    o.port = 0;
    o.max_body_bytes = 256u << 10;
    o.threads = 2;
    // Let an untrained network's votes become detections.
    o.predict.visibility_threshold = -1e9f;
    o.predict.min_bin_freq = 1;
    o.predict.min_members = 1;
    o.predict.bandwidth = 0.05;
    server_ = new PredictServer(*predictor_, o);
    port_ = server_->bind();
    thread_ = new std::thread([] { server_->run(); });
  }
  static void TearDownTestSuite() {
    server_->stop();
    thread_->join();
    delete thread_;
    delete server_;
    delete predictor_;
  }

  static httplib::Client client() {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(60, 0);
    return c;
  }
  static json body_of(const httplib::Result& r) { return json::parse(r->body); }

  static infer::Predictor* predictor_;
  static PredictServer* server_;
  static std::thread* thread_;
  static int port_;
};
infer::Predictor* ServerTest::predictor_ = nullptr;
PredictServer* ServerTest::server_ = nullptr;
std::thread* ServerTest::thread_ = nullptr;
int ServerTest::port_ = 0;

TEST(Base64, RoundTripsAndRejectsGarbage) {
  std::mt19937 rng(3);
  for (int n = 0; n < 40; ++n) {
    std::string s(n, '\0');
    for (auto& c : s) c = static_cast<char>(rng() & 0xFF);
    EXPECT_EQ(base64_decode(base64_encode(s)), s) << n;
  }
  EXPECT_EQ(base64_encode("Man"), "TWFu");
  EXPECT_EQ(base64_decode("TWE="), "Ma");
  EXPECT_THROW(base64_decode("TW!u"), Error);
  EXPECT_THROW(base64_decode("TWF"), Error);
  EXPECT_THROW(base64_decode("TQ==TQ=="), Error);
}

TEST_F(ServerTest, HealthNamesTheModelAndClasses) {
  auto r = client().Get("/health");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const json j = body_of(r);
  EXPECT_EQ(j.at("status"), "ok");
  EXPECT_EQ(j.at("classes"), json::array({"part"}));
  EXPECT_EQ(j.at("num_points"), 64);
}

TEST_F(ServerTest, JsonDepthRequestGivesDetections) {
  const Camera cam = test_camera();
  const json req = {{"depth_png_base64", base64_encode(depth_png_bytes(cam))},
                    {"camera_params", io::camera_params_to_string(cam)}};
  auto r = client().Post("/predict", req.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json j = body_of(r);
  ASSERT_TRUE(j.at("detections").is_array());
  EXPECT_FALSE(j.at("detections").empty());
  EXPECT_TRUE(j.at("timings_ms").contains("end_to_end_ms"));
  EXPECT_EQ(j.at("num_points"), 64 * infer::PredictOptions().network_passes);  // every pass
  // The entries are Siléane result entries.
  EXPECT_NO_THROW(io::results_from_json(j.at("detections"), "reply"));

  // The same with the camera as a JSON object.
  const Quat q(cam.T_world_cam.R);
  const json req2 = {
      {"depth_png_base64", base64_encode(depth_png_bytes(cam))},
      {"camera",
       {{"width", cam.width},
        {"height", cam.height},
        {"fu", cam.fu},
        {"fv", cam.fv},
        {"cu", cam.cu},
        {"cv", cam.cv},
        {"clip_start", cam.clip_start},
        {"clip_end", cam.clip_end},
        {"location", {cam.T_world_cam.t.x(), cam.T_world_cam.t.y(), cam.T_world_cam.t.z()}},
        {"rotation", {q.w(), q.x(), q.y(), q.z()}}}}};
  auto r2 = client().Post("/predict", req2.dump(), "application/json");
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->status, 200) << r2->body;
}

TEST_F(ServerTest, MultipartAndPointRequests) {
  const Camera cam = test_camera();
  httplib::MultipartFormDataItems items = {
      {"depth", depth_png_bytes(cam), "depth.png", "image/png"},
      {"camera_params", io::camera_params_to_string(cam), "camera_params.txt", "text/plain"}};
  auto r = client().Post("/predict", items);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;

  json pts = json::array();
  for (int i = 0; i < 100; ++i) pts.push_back({0.001 * i, -0.0005 * i, 1.3});
  const std::string body2 = json{{"points", pts}}.dump();
  auto r2 = client().Post("/predict", body2, "application/json");
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->status, 200) << r2->body << " for " << body2.substr(0, 200);
  EXPECT_EQ(body_of(r2).at("cloud_points"), 100);
}

// The bin is removed with what a cell has: its empty-bin capture or a box.
TEST_F(ServerTest, DepthRequestsCropWithTheEmptyBinOrABox) {
  const Camera cam = test_camera();
  // The empty bin: the floor at 1.4 m everywhere; the scene adds a 20×15 patch.
  DepthImage floor(cam.width, cam.height, 1, 1.4f);
  const fs::path p = fs::temp_directory_path() / ("pprnet_serve_empty_" + std::to_string(::getpid()) + ".png");
  io::write_png16(p.string(), io::encode_depth_image(floor, cam.clip_start, cam.clip_end));
  std::ifstream in(p, std::ios::binary);
  const std::string empty((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(p);
  json req = {{"depth_png_base64", base64_encode(depth_png_bytes(cam))},
              {"camera_params", io::camera_params_to_string(cam)},
              {"empty_bin_png_base64", base64_encode(empty)}};
  auto r = client().Post("/predict", req.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(body_of(r).at("cloud_points"), 20 * 15);
  EXPECT_EQ(body_of(r).at("crop"), "empty-bin");

  // "crop": "none" keeps every pixel even with an empty-bin image given.
  req["crop"] = "none";
  r = client().Post("/predict", req.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(body_of(r).at("cloud_points"), cam.width * cam.height);

  // A box that holds no point: zero detections and a warning, not an error.
  json box_req = {{"depth_png_base64", base64_encode(depth_png_bytes(cam))},
                  {"camera_params", io::camera_params_to_string(cam)},
                  {"bin_box", {10, 10, 10, 11, 11, 11}}};
  r = client().Post("/predict", box_req.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(body_of(r).at("cloud_points"), 0);
  EXPECT_TRUE(body_of(r).at("detections").empty());
  EXPECT_FALSE(body_of(r).at("warnings").empty());

  // An empty-bin image of another size, an oracle crop, a crop without its input: 400.
  json bad = req;
  bad.erase("crop");
  bad["empty_bin_png_base64"] = base64_encode(depth_png_bytes(cam, cam.width / 2));
  r = client().Post("/predict", bad.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(body_of(r).at("error").get<std::string>().find("empty-bin"), std::string::npos);
  json oracle = box_req;
  oracle["crop"] = "oracle-segmentation";
  r = client().Post("/predict", oracle.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  json nothing = {{"depth_png_base64", base64_encode(depth_png_bytes(cam))},
                  {"camera_params", io::camera_params_to_string(cam)},
                  {"crop", "empty-bin"}};
  r = client().Post("/predict", nothing.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
}

TEST_F(ServerTest, TheStartUpEmptyBinIsDecodedOncePerCamera) {
  const Camera cam = test_camera();
  DepthImage floor(cam.width, cam.height, 1, 1.4f);
  const fs::path p =
      fs::temp_directory_path() / ("pprnet_serve_cache_" + std::to_string(::getpid()) + ".png");
  io::write_png16(p.string(), io::encode_depth_image(floor, cam.clip_start, cam.clip_end));
  std::ifstream in(p, std::ios::binary);
  const std::string empty((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(p);
  infer::PredictOptions o;
  o.pick_order = false;
  CropDefaults plain;
  plain.empty_bin_png = empty;  // no cache: the reference is made per request
  CropDefaults cached = plain;
  cached.cache = std::make_shared<EmptyBinCache>();
  const json req = {{"depth_png_base64", base64_encode(depth_png_bytes(cam))},
                    {"camera_params", io::camera_params_to_string(cam)}};
  const Reply a = handle_predict_json(*predictor_, o, req.dump(), plain);
  ASSERT_EQ(a.status, 200) << a.body.dump();
  for (int k = 0; k < 3; ++k) {
    const Reply b = handle_predict_json(*predictor_, o, req.dump(), cached);
    ASSERT_EQ(b.status, 200) << b.body.dump();
    EXPECT_EQ(b.body.at("cloud_points"), 20 * 15);
    EXPECT_EQ(b.body.at("detections"), a.body.at("detections"));  // the same crop
  }
  EXPECT_EQ(cached.cache->builds(), 1);
  // A request's own empty bin does not touch the cache; another camera
  // replaces the entry (and is cropped with its own reference).
  json own = req;
  own["empty_bin_png_base64"] = base64_encode(empty);
  EXPECT_EQ(handle_predict_json(*predictor_, o, own.dump(), cached).status, 200);
  EXPECT_EQ(cached.cache->builds(), 1);
  Camera other = cam;
  other.fu = other.fv = 120;
  json moved = req;
  moved["camera_params"] = io::camera_params_to_string(other);
  const Reply c = handle_predict_json(*predictor_, o, moved.dump(), cached);
  ASSERT_EQ(c.status, 200) << c.body.dump();
  EXPECT_EQ(cached.cache->builds(), 2);
  EXPECT_EQ(c.body.at("cloud_points"), 20 * 15);
  // Back to the first camera: one entry, so its reference is made again.
  EXPECT_EQ(handle_predict_json(*predictor_, o, req.dump(), cached).status, 200);
  EXPECT_EQ(cached.cache->builds(), 3);
}

TEST_F(ServerTest, BadRequestsGet4xxWithAnError) {
  auto expect_error = [](const httplib::Result& r, int status, const std::string& needle) {
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, status) << r->body;
    json j;
    ASSERT_NO_THROW(j = json::parse(r->body)) << r->body;
    ASSERT_TRUE(j.contains("error")) << r->body;
    EXPECT_NE(j["error"].get<std::string>().find(needle), std::string::npos) << j["error"];
  };
  const Camera cam = test_camera();
  const std::string cp = io::camera_params_to_string(cam);
  auto c = client();
  expect_error(c.Post("/predict", "{\"points\": [1, 2", "application/json"), 400, "malformed JSON");
  expect_error(c.Post("/predict", json{{"depth_png_base64", "@@@@"}, {"camera_params", cp}}.dump(),
                      "application/json"),
               400, "base64");
  expect_error(c.Post("/predict",
                      json{{"depth_png_base64", base64_encode("not a png at all, sorry")},
                           {"camera_params", cp}}
                          .dump(),
                      "application/json"),
               400, "depth PNG");
  expect_error(c.Post("/predict",
                      json{{"depth_png_base64", base64_encode(depth_png_bytes(cam, 40))},
                           {"camera_params", cp}}
                          .dump(),
                      "application/json"),
               400, "40x48");
  expect_error(
      c.Post("/predict", json{{"depth_png_base64", base64_encode(depth_png_bytes(cam))}}.dump(),
             "application/json"),
      400, "camera");
  expect_error(c.Post("/predict", json{{"points", {{0, 0}}}}.dump(), "application/json"), 400,
               "points");
  expect_error(c.Post("/predict", "[]", "application/json"), 400, "object");
  expect_error(c.Post("/predict", std::string(300u << 10, 'x'), "application/json"), 413,
               "too large");
  expect_error(c.Get("/nowhere"), 404, "no such endpoint");
  expect_error(c.Get("/predict"), 405, "not allowed");
  // Still alive.
  auto h = c.Get("/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST_F(ServerTest, ConcurrentRequestsAreServed) {
  json pts = json::array();
  for (int i = 0; i < 200; ++i) pts.push_back({0.0005 * i, 0.001 * (i % 17), 1.25});
  const std::string body = json{{"points", pts}}.dump();
  std::vector<int> status(6, 0);
  std::vector<std::thread> ts;
  for (size_t k = 0; k < status.size(); ++k)
    ts.emplace_back([&, k] {
      auto r = client().Post("/predict", body, "application/json");
      status[k] = r ? r->status : -1;
    });
  for (auto& t : ts) t.join();
  for (int s : status) EXPECT_EQ(s, 200);
}

TEST(Server, RefusesBadOptions) {
  infer::Predictor p(tiny_config(), {infer::ClassInfo::make("part", [] {
                       PoseUtils pu;
                       pu.distance_threshold = 0.01;
                       return pu;
                     }())});
  ServerOptions o;
  o.threads = 0;
  EXPECT_THROW(PredictServer(p, o), Error);
}

}  // namespace
}  // namespace pprnet::serve
