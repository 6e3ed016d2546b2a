// The service under hostile or heavy use (issue 12 §2): slow and idle
// clients, the connection cap, body and image limits (chunked bodies too),
// the bearer token, a full predict queue, malformed requests (400, never
// 500), /health during inference, and a graceful stop.
#include "pprnet/core/error.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/model/net_config.h"
#include "pprnet/serve/server.h"

#include <gtest/gtest.h>

#include "model/tiny_config.h"
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <memory>
#include <thread>

namespace pprnet::serve {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

using model::testing::tiny_config;

infer::Predictor& predictor() {
  static infer::Predictor* p = [] {
    PoseUtils pu;
    pu.Lambda = Eigen::Vector3d(0.02, 0.015, 0.01).asDiagonal();
    pu.distance_threshold = 0.01;
    return new infer::Predictor(tiny_config(), {infer::ClassInfo::make("part", pu)});
  }();
  return *p;
}

/// A server on an ephemeral port, run in a thread for the test's lifetime.
struct Running {
  explicit Running(ServerOptions o) {
    o.host = "127.0.0.1";
    o.port = 0;
    o.predict.min_bin_freq = 1;
    o.predict.min_members = 1;
    o.predict.bandwidth = 0.05;
    server = std::make_unique<PredictServer>(predictor(), o);
    port = server->bind();
    thread = std::thread([this] { server->run(); });
  }
  ~Running() {
    server->stop();
    thread.join();
  }
  httplib::Client client(int timeout_s = 30) const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(timeout_s, 0);
    c.set_connection_timeout(timeout_s, 0);
    return c;
  }
  std::unique_ptr<PredictServer> server;
  int port = 0;
  std::thread thread;
};

/// A raw TCP connection to the server (requests httplib's client cannot send).
struct Raw {
  explicit Raw(int port) {
    fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Raw() {
    if (fd >= 0) ::close(fd);
  }
  bool send(const std::string& s) {
    size_t off = 0;
    while (off < s.size()) {
      const ssize_t n = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return false;
      off += static_cast<size_t>(n);
    }
    return true;
  }
  /// Everything until the server closes (or `timeout_ms` passes).
  std::string read_all(int timeout_ms = 10000) {
    std::string out;
    const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
    char buf[4096];
    while (Clock::now() < end) {
      pollfd p{fd, POLLIN, 0};
      const int left = static_cast<int>(
          std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count());
      if (::poll(&p, 1, std::max(1, left)) <= 0) break;
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      out.append(buf, static_cast<size_t>(n));
    }
    return out;
  }
  /// The status code of the reply ("HTTP/1.1 413 ..." → 413; 0 if none).
  int status(int timeout_ms = 10000) {
    const std::string r = read_all(timeout_ms);
    last = r;
    if (r.compare(0, 9, "HTTP/1.1 ") != 0 || r.size() < 12) return 0;
    return std::stoi(r.substr(9, 3));
  }
  int fd = -1;
  bool ok = false;
  std::string last;
};

std::string points_body(int n) {
  json pts = json::array();
  for (int i = 0; i < n; ++i) pts.push_back({0.0005 * (i % 400), 0.001 * (i % 17), 1.25});
  return json{{"points", pts}}.dump();
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

TEST(ServeHardening, SlowAndIdleClientsDoNotBlockOthers) {
  ServerOptions o;
  o.threads = 1;
  o.queue = 0;
  o.io_threads = 1;  // io pool: 1 + threads + queue = 2 threads
  o.idle_timeout_s = 30;
  o.read_timeout_s = 30;
  Running s(o);
  // Client 1 dribbles its headers; client 2 connects and sends nothing;
  // client 3 sends whole headers and then stalls in its body (it holds an io
  // thread); 20 more idle connections.
  Raw slow_headers(s.port), idle(s.port), slow_body(s.port);
  ASSERT_TRUE(slow_headers.ok && idle.ok && slow_body.ok);
  ASSERT_TRUE(slow_headers.send("POST /predict HTTP/1.1\r\nHost: x\r\n"));
  ASSERT_TRUE(slow_body.send(
      "POST /predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
      "Content-Length: 1000\r\n\r\n{\"points\""));
  std::vector<std::unique_ptr<Raw>> more;
  for (int i = 0; i < 20; ++i) more.push_back(std::make_unique<Raw>(s.port));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const auto t0 = Clock::now();
  auto h = s.client(5).Get("/health");
  ASSERT_TRUE(h) << "health did not answer while slow clients were connected";
  EXPECT_EQ(h->status, 200);
  auto p = s.client(5).Post("/predict", points_body(100), "application/json");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->status, 200) << p->body;
  EXPECT_LT(seconds_since(t0), 3.0);
}

TEST(ServeHardening, IdleConnectionsAreDroppedAndTheCapAnswers503) {
  ServerOptions o;
  o.max_connections = 4;
  o.idle_timeout_s = 0.5;
  Running s(o);
  std::vector<std::unique_ptr<Raw>> held;
  for (int i = 0; i < 4; ++i) held.push_back(std::make_unique<Raw>(s.port));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  Raw over(s.port);
  ASSERT_TRUE(over.ok);
  EXPECT_EQ(over.status(3000), 503) << over.last;
  // The idle ones are closed after idle_timeout_s (EOF), and the slots free.
  const auto t0 = Clock::now();
  EXPECT_EQ(held[0]->read_all(5000), "");
  EXPECT_LT(seconds_since(t0), 3.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto h = s.client(5).Get("/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST(ServeHardening, BodyLimitHoldsForChunkedUnframedAndDeclaredBodies) {
  ServerOptions o;
  o.max_body_bytes = 64u << 10;
  Running s(o);
  {  // chunked, 1 MiB in 16 KiB chunks
    Raw r(s.port);
    std::string req =
        "POST /predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        "Transfer-Encoding: chunked\r\n\r\n";
    const std::string chunk(16384, ' ');
    for (int i = 0; i < 64; ++i) req += "4000\r\n" + chunk + "\r\n";
    req += "0\r\n\r\n";
    ASSERT_TRUE(r.send(req));
    EXPECT_EQ(r.status(), 413) << r.last;
  }
  {  // declared far beyond the limit: refused before the body is read
    Raw r(s.port);
    ASSERT_TRUE(r.send("POST /predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                       "Content-Length: 200000000000\r\n\r\n"));
    EXPECT_EQ(r.status(), 413) << r.last;
  }
  {  // declared a little over: read, dropped, 413
    auto r = s.client().Post("/predict", std::string(100u << 10, ' '), "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 413);
  }
  {  // unframed (no length, no chunking): no body by RFC 9112, so 411
    Raw r(s.port);
    ASSERT_TRUE(r.send("POST /predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n\r\n"));
    EXPECT_EQ(r.status(), 411) << r.last;
  }
  {  // multipart over the limit
    httplib::MultipartFormDataItems items = {
        {"depth", std::string(100u << 10, 'x'), "depth.png", "image/png"},
        {"camera_params", "width\t64\n", "camera_params.txt", "text/plain"}};
    auto r = s.client().Post("/predict", items);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 413);
  }
  auto h = s.client().Get("/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

/// The first bytes of a PNG declaring w×h (no image data follows).
std::string png_header(uint32_t w, uint32_t h) {
  std::string b = "\x89PNG\r\n\x1a\n";
  b += std::string("\0\0\0\x0d", 4) + "IHDR";
  for (uint32_t v : {w, h})
    for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<char>((v >> s) & 0xff));
  b += std::string("\x10\0\0\0", 4);     // 16-bit grey
  b += std::string("\0\0\0\0", 4);       // a CRC (not checked before the size)
  return b;
}

Camera small_camera() {
  Camera c;
  c.width = 64;
  c.height = 48;
  c.fu = c.fv = 100;
  c.cu = 31.5;
  c.cv = 23.5;
  c.clip_start = 0.8;
  c.clip_end = 1.6;
  return c;
}

TEST(ServeHardening, ImageSizesAreCheckedFromThePngHeader) {
  const Camera cam = small_camera();
  const std::string cp = io::camera_params_to_string(cam);
  RequestLimits lim;
  lim.max_image_pixels = 100000;
  auto reply = [&](const json& j) {
    return handle_predict_json(predictor(), {}, j.dump(), {}, lim);
  };
  Reply r = reply({{"depth_png_base64", base64_encode(png_header(20000, 20000))},
                   {"camera_params", cp}});
  EXPECT_EQ(r.status, 413) << r.body.dump();
  r = reply({{"depth_png_base64", base64_encode(png_header(65, 48))}, {"camera_params", cp}});
  EXPECT_EQ(r.status, 400) << r.body.dump();
  EXPECT_NE(r.body["error"].get<std::string>().find("65x48"), std::string::npos);
  // A valid camera (within io's 2^26-pixel camera limit) over the service's
  // image limit: 413. A camera beyond io's limit is an invalid camera: 400.
  Camera big = cam;
  big.width = big.height = 8000;
  big.cu = big.cv = 4000;
  r = reply({{"depth_png_base64", base64_encode(png_header(8000, 8000))},
             {"camera_params", io::camera_params_to_string(big)}});
  EXPECT_EQ(r.status, 413) << r.body.dump();
  big.width = big.height = 20000;
  big.cu = big.cv = 10000;
  r = reply({{"depth_png_base64", base64_encode(png_header(20000, 20000))},
             {"camera_params", io::camera_params_to_string(big)}});
  EXPECT_EQ(r.status, 400) << r.body.dump();
  EXPECT_NE(r.body["error"].get<std::string>().find("exceeds the limit"), std::string::npos);
  const auto [w, h] = png_header_size(png_header(640, 480), "x");
  EXPECT_EQ(w, 640u);
  EXPECT_EQ(h, 480u);
  EXPECT_THROW(png_header_size("GIF89a......................", "x"), Error);
}

TEST(ServeHardening, BearerToken) {
  ServerOptions o;
  o.token = "0123456789abcdef-secret";
  Running s(o);
  const std::string body = points_body(100);
  auto c = s.client();
  auto r = c.Post("/predict", body, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(r->get_header_value("WWW-Authenticate"), "Bearer");
  r = c.Post("/predict", {{"Authorization", "Bearer wrong-token-0000000"}}, body, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = c.Post("/predict", {{"Authorization", "Bearer 0123456789abcdef-secret"}}, body,
             "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  auto h = c.Get("/health");  // open by design (docs/serve.md)
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST(ServeHardening, FullQueueGets503AndHealthAnswersDuringInference) {
  ServerOptions o;
  o.threads = 1;
  o.queue = 0;
  o.max_body_bytes = 64u << 20;
  Running s(o);
  // Large point requests: JSON parsing and resampling run in the worker, so
  // each holds it for a while.
  const std::string body = points_body(150000);
  std::vector<int> status(4, 0);
  std::atomic<int> done{0};
  std::vector<std::thread> ts;
  for (size_t k = 0; k < status.size(); ++k)
    ts.emplace_back([&, k] {
      auto r = s.client(120).Post("/predict", body, "application/json");
      status[k] = r ? r->status : -1;
      ++done;
    });
  // While the worker is busy /health answers at once.
  int health_busy = 0;
  double worst_health_s = 0;
  while (done < static_cast<int>(status.size())) {
    const auto t0 = Clock::now();
    auto h = s.client(5).Get("/health");
    ASSERT_TRUE(h);
    worst_health_s = std::max(worst_health_s, seconds_since(t0));
    const json j = json::parse(h->body);
    if (j["load"]["predict_in_progress"].get<int>() > 0) ++health_busy;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  for (auto& t : ts) t.join();
  int ok = 0, busy = 0;
  for (int st : status) {
    ok += st == 200;
    busy += st == 503;
  }
  EXPECT_GE(ok, 1);
  EXPECT_GE(busy, 1) << "four concurrent requests on one worker without a queue: some get 503";
  EXPECT_EQ(ok + busy, 4);
  EXPECT_GT(health_busy, 0);
  EXPECT_LT(worst_health_s, 1.0);
}

TEST(ServeHardening, MalformedRequestsGet400NotA500) {
  ServerOptions o;
  o.max_body_bytes = 1u << 20;
  o.read_timeout_s = 0.5;  // a body shorter than declared fails after this
  Running s(o);
  const std::string cp = io::camera_params_to_string(small_camera());
  const std::vector<std::string> raw = {
      "GARBAGE\r\n\r\n",
      "POST /predict HTTP/1.1\r\nContent-Length: abc\r\n\r\n",
      "POST /predict HTTP/1.1\r\nContent-Length: -1\r\n\r\n",
      "POST /predict HTTP/1.1\r\nContent-Length: 99999999999999999999999\r\n\r\n",
      "POST /predict HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\nxx\r\n0\r\n\r\n",
      "POST /predict HTTP/1.1\r\nTransfer-Encoding: gzip\r\n\r\n",
      "POST /predict HTTP/1.1\r\nContent-Type: multipart/form-data\r\nContent-Length: 4\r\n\r\nxxxx",
      "POST /predict HTTP/1.1\r\nContent-Type: multipart/form-data; boundary=b\r\n"
      "Content-Length: 10\r\n\r\n--b\r\nxxxxx",
      "POST /predict HTTP/1.1\r\nContent-Length: 10\r\n\r\n{\"a\":",
      "GET /health HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n",
      "POST /predict HTTP/1.1\r\nRange: bytes=zz\r\nContent-Length: 2\r\n\r\n{}",
  };
  for (const auto& req : raw) {
    Raw r(s.port);
    ASSERT_TRUE(r.send(req));
    const int st = r.status();
    EXPECT_TRUE(st >= 400 && st < 500) << st << " for " << req << "\n" << r.last;
  }
  // No usable point: zero detections and a warning, as a crop that leaves none.
  for (const json& none : {json{{"points", json::array()}}, json{{"points", {{1e300, 1e300, 1e300}}}},
                           json{{"points", json::array()},
                                {"options", {{"score", "visibility"}, {"passes", 2}}}},
                           json{{"points", json::array()},
                                {"options", {{"confidence_select", 0.5}, {"min_confidence", 0.1}}}}}) {
    auto r = s.client().Post("/predict", none.dump(), "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    EXPECT_TRUE(json::parse(r->body).contains("warnings")) << r->body;
  }
  const std::vector<json> bodies = {
      json{{"points", "x"}},
      json{{"points", {{1, 2, "a"}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"min_members", -5}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"bandwidth", -1}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"score", "best"}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"score", 1}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"passes", 0}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"passes", 1.5}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"confidence_select", 0}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"min_confidence", 2}}}},
      json{{"points", {{0, 0, 1}}}, {"options", {{"visibility_threshold", "high"}}}},
      json{{"points", {{0, 0, 1}}}, {"options", 3}},
      json{{"points", {{0, 0, 1}}}, {"camera", {{"width", 64}}}},
      json{{"points", {{0, 0, 1}}},
           {"camera", {{"width", -64}, {"height", 48}, {"fu", 100}, {"fv", 100}, {"cu", 1},
                       {"cv", 1}, {"clip_start", 0.5}, {"clip_end", 2}}}},
      json{{"points", {{0, 0, 1}}},
           {"camera", {{"width", 1e300}, {"height", 48}, {"fu", 100}, {"fv", 100}, {"cu", 1},
                       {"cv", 1}, {"clip_start", 0.5}, {"clip_end", 2}}}},
      json{{"points", {{0, 0, 1}}},
           {"camera", {{"width", 64}, {"height", 48}, {"fu", 0}, {"fv", 100}, {"cu", 1},
                       {"cv", 1}, {"clip_start", 2}, {"clip_end", 0.5}}}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", "width\tx"}},
      json{{"depth_png_base64", 5}, {"camera_params", cp}},
      json{{"depth_png_base64", ""}, {"camera_params", cp}},
      json{{"depth_png_base64", "===="}, {"camera_params", cp}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp},
           {"crop", "oracle-segmentation"}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp},
           {"crop", "nonsense"}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp},
           {"bin_box", {1, 2, 3}}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp},
           {"empty_bin_png_base64", base64_encode("junk")}},
      json{{"depth_png_base64", base64_encode(png_header(64, 48))}, {"camera_params", cp},
           {"empty_bin_png_base64", base64_encode(png_header(64, 48))}},
      json(nullptr),
      json("a string"),
      json(12),
  };
  auto c = s.client();
  for (const auto& b : bodies) {
    auto r = c.Post("/predict", b.dump(), "application/json");
    ASSERT_TRUE(r) << b.dump();
    EXPECT_TRUE(r->status >= 400 && r->status < 500) << r->status << " for " << b.dump() << ": "
                                                      << r->body;
    EXPECT_NO_THROW((void)json::parse(r->body).at("error")) << r->body;
  }
  // Multipart framing and parts.
  httplib::MultipartFormDataItems no_camera = {{"depth", png_header(64, 48), "d.png", "image/png"}};
  auto r = c.Post("/predict", no_camera);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  httplib::MultipartFormDataItems bad = {{"depth", png_header(64, 48), "d.png", "image/png"},
                                         {"camera_params", "nonsense", "c.txt", "text/plain"}};
  r = c.Post("/predict", bad);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  for (const char* m : {"PUT", "DELETE", "PATCH", "OPTIONS"}) {
    Raw q(s.port);
    ASSERT_TRUE(q.send(std::string(m) + " /predict HTTP/1.1\r\nContent-Length: 0\r\n\r\n"));
    EXPECT_EQ(q.status(), 405) << m << q.last;
  }
  Raw q(s.port);
  ASSERT_TRUE(q.send("POST /elsewhere HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n"));
  EXPECT_EQ(q.status(), 404) << q.last;
  auto h = c.Get("/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
}

TEST(ServeHardening, StopFinishesTheRequestInProgress) {
  ServerOptions o;
  o.threads = 1;
  o.max_body_bytes = 64u << 20;
  auto s = std::make_unique<Running>(o);
  const std::string body = points_body(150000);
  int status = 0;
  std::thread t([&] {
    auto r = s->client(120).Post("/predict", body, "application/json");
    status = r ? r->status : -1;
  });
  // Wait until the request is being worked on, then stop.
  for (int i = 0; i < 2000 && s->server->load().predict_in_progress == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_GT(s->server->load().predict_in_progress, 0);
  s->server->stop();
  s->thread.join();  // run() returns once the request is answered
  t.join();
  EXPECT_EQ(status, 200);
  // No longer accepting.
  Raw r(s->port);
  EXPECT_FALSE(r.ok && r.status(500) == 200);
  s->thread = std::thread([] {});  // for ~Running
}

}  // namespace
}  // namespace pprnet::serve
