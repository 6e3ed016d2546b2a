#include "pprnet/serve/server.h"

#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/data/scene_crop.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/infer/settings_json.h"
#include "pprnet/io/png_io.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <httplib.h>
#include <malloc.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <mutex>
#include <thread>
#include <vector>
#include <cmath>
#include <cctype>
#include <cstring>

namespace pprnet::serve {
namespace {

using nlohmann::json;

Reply error_reply(int status, const std::string& message) {
  return {status, json{{"error", message}}};
}

/// A request over a size limit: 413 rather than 400.
class TooLarge : public Error {
 public:
  using Error::Error;
};

/// Checks an image's declared size against the camera and the limit before
/// anything is decoded (a 479-byte PNG may declare 20000x20000 pixels).
void check_png_size(const std::string& bytes, const std::string& what, const Camera& cam,
                    const RequestLimits& limits) {
  PPRNET_CHECK(!bytes.empty(), "{} is empty", what);
  const auto [w, h] = png_header_size(bytes, what);
  if (static_cast<int64_t>(w) * static_cast<int64_t>(h) > limits.max_image_pixels)
    throw TooLarge(fmt::format("{} declares {}x{} pixels, over the limit of {} pixels", what, w,
                               h, limits.max_image_pixels));
  PPRNET_CHECK(static_cast<int64_t>(w) == cam.width && static_cast<int64_t>(h) == cam.height,
               "{} is {}x{} but the camera is {}x{}", what, w, h, cam.width, cam.height);
}

/// What the camera file parser leaves to its users: a usable size and
/// intrinsics, and the size limit.
void check_camera_size(const Camera& cam, const RequestLimits& limits) {
  PPRNET_CHECK(cam.width >= 1 && cam.height >= 1, "the camera's size {}x{} is not positive",
               cam.width, cam.height);
  PPRNET_CHECK(std::isfinite(cam.fu) && std::isfinite(cam.fv) && cam.fu > 0 && cam.fv > 0 &&
                   std::isfinite(cam.cu) && std::isfinite(cam.cv),
               "the camera's intrinsics (fu {}, fv {}, cu {}, cv {}) must be finite, fu and fv > 0",
               cam.fu, cam.fv, cam.cu, cam.cv);
  PPRNET_CHECK(std::isfinite(cam.clip_start) && std::isfinite(cam.clip_end) &&
                   cam.clip_start >= 0 && cam.clip_start < cam.clip_end,
               "the camera's clip range [{}, {}] must be finite with 0 <= clip_start < clip_end",
               cam.clip_start, cam.clip_end);
  if (static_cast<int64_t>(cam.width) * static_cast<int64_t>(cam.height) >
      limits.max_image_pixels)
    throw TooLarge(fmt::format("the camera is {}x{} pixels, over the limit of {} pixels",
                               cam.width, cam.height, limits.max_image_pixels));
}

/// A request's "options" over the server's defaults (one parser with a
/// model's inference.json: infer/settings_json.h).
infer::PredictOptions apply_options(const infer::PredictOptions& o, const json& j) {
  if (!j.contains("options")) return o;
  return infer::apply_options_json(j["options"], o, "\"options\"");
}

/// A request's bin removal: its own fields over the server's defaults.
struct RequestCrop {
  cloud::CropKind kind = cloud::CropKind::None;
  std::string empty_bin_png;  ///< bytes
  bool server_empty_bin = false;  ///< empty_bin_png is the server's start-up capture
  Eigen::AlignedBox3d box;
};

RequestCrop resolve_crop(const CropDefaults& d, const std::string& crop_name,
                         const std::string& request_empty_bin,
                         const std::optional<Eigen::AlignedBox3d>& request_box) {
  RequestCrop r;
  r.empty_bin_png = !request_empty_bin.empty() ? request_empty_bin : d.empty_bin_png;
  r.server_empty_bin = request_empty_bin.empty() && !d.empty_bin_png.empty();
  const auto box = request_box ? request_box : d.bin_box;
  if (box) r.box = *box;
  if (!crop_name.empty()) {
    r.kind = cloud::parse_crop_kind(crop_name);
    PPRNET_CHECK(r.kind != cloud::CropKind::OracleSegmentation,
                 "crop oracle-segmentation needs the ground truth: the service has none");
  } else if (!r.empty_bin_png.empty()) {
    r.kind = cloud::CropKind::EmptyBin;
  } else if (box) {
    r.kind = cloud::CropKind::BinBox;
  }
  PPRNET_CHECK(r.kind != cloud::CropKind::EmptyBin || !r.empty_bin_png.empty(),
               "crop empty-bin: no empty-bin image (send \"empty_bin_png_base64\" or start the "
               "server with --empty-bin)");
  PPRNET_CHECK(r.kind != cloud::CropKind::BinBox || box,
               "crop bin-box: no box (send \"bin_box\" or start the server with --bin-box)");
  return r;
}

Reply run_depth(const infer::Predictor& p, const infer::PredictOptions& o,
                const std::string& png, const Camera& cam, const RequestCrop& rc,
                const CropDefaults& d, const RequestLimits& limits) {
  if (rc.kind == cloud::CropKind::EmptyBin) {
    // The size from the header first: a large declared image is a 413, not
    // a decode.
    const auto [w, h] = png_header_size(rc.empty_bin_png, "the empty-bin PNG");
    if (static_cast<int64_t>(w) * static_cast<int64_t>(h) > limits.max_image_pixels)
      throw TooLarge(fmt::format("the empty-bin PNG declares {}x{} pixels, over the limit of {}",
                                 w, h, limits.max_image_pixels));
    PPRNET_CHECK(static_cast<int64_t>(w) == cam.width && static_cast<int64_t>(h) == cam.height,
                 "the empty-bin PNG is {}x{} but the camera is {}x{}: it must be a capture of "
                 "the same camera",
                 w, h, cam.width, cam.height);
  }
  data::CropSpec spec;
  spec.kind = rc.kind;
  spec.box_world = rc.box;
  spec.reference_margin = d.margin;
  spec.reference_sigmas = d.sigmas;
  spec.reference_median_radius = d.median_radius;
  const bool cached =
      rc.kind == cloud::CropKind::EmptyBin && rc.server_empty_bin && d.cache != nullptr;
  const data::SceneInput in =
      cached ? data::scene_input_from_memory(png, cam, spec,
                                             d.cache->get(rc.empty_bin_png, cam, d.median_radius))
             : data::scene_input_from_memory(png, cam, spec, rc.empty_bin_png);
  const infer::PredictResult r =
      p.predict_depth(in.depth, in.camera, o, in.crop.options, in.crop.segmentation());
  json body = infer::result_to_json(r);
  body["crop"] = cloud::to_string(rc.kind);
  if (r.cloud_points == 0)
    body["warnings"] = json::array(
        {fmt::format("the crop ({}) left no point: no detection", cloud::to_string(rc.kind))});
  return {200, body};
}

std::optional<Eigen::AlignedBox3d> box_from_json(const json& j) {
  if (!j.contains("bin_box")) return std::nullopt;
  const json& b = j["bin_box"];
  PPRNET_CHECK(b.is_array() && b.size() == 6, "\"bin_box\" must be [x0, y0, z0, x1, y1, z1]");
  double v[6];
  for (int i = 0; i < 6; ++i) {
    PPRNET_CHECK(b[i].is_number() && std::isfinite(b[i].get<double>()),
                 "\"bin_box\"[{}] must be a finite number", i);
    v[i] = b[i].get<double>();
  }
  PPRNET_CHECK(v[0] < v[3] && v[1] < v[4] && v[2] < v[5],
               "\"bin_box\": each minimum must be below its maximum");
  return Eigen::AlignedBox3d(Vec3(v[0], v[1], v[2]), Vec3(v[3], v[4], v[5]));
}

template <typename F>
Reply guarded(F&& f) {
  try {
    return f();
  } catch (const json::exception& e) {
    return error_reply(400, fmt::format("bad request: {}", e.what()));
  } catch (const TooLarge& e) {
    return error_reply(413, e.what());
  } catch (const Error& e) {
    return error_reply(400, e.what());
  } catch (const std::bad_alloc&) {
    return error_reply(413, "the request needs more memory than the service has");
  } catch (const std::invalid_argument& e) {  // a number parser given text
    return error_reply(400, fmt::format("bad request: malformed value ({})", e.what()));
  } catch (const std::out_of_range& e) {  // ... or a number out of its type's range
    return error_reply(400, fmt::format("bad request: value out of range ({})", e.what()));
  } catch (const std::exception& e) {
    return error_reply(500, fmt::format("internal error: {}", e.what()));
  }
}

}  // namespace

std::pair<uint32_t, uint32_t> png_header_size(const std::string& b, const std::string& what) {
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  PPRNET_CHECK(b.size() >= 24 && std::memcmp(b.data(), sig, 8) == 0 && b.compare(12, 4, "IHDR") == 0,
               "{}: not a PNG file (no PNG signature and IHDR header)", what);
  auto be32 = [&](size_t at) {
    return (uint32_t(uint8_t(b[at])) << 24) | (uint32_t(uint8_t(b[at + 1])) << 16) |
           (uint32_t(uint8_t(b[at + 2])) << 8) | uint32_t(uint8_t(b[at + 3]));
  };
  const uint32_t w = be32(16), h = be32(20);
  PPRNET_CHECK(w > 0 && h > 0 && w <= 0x7fffffffu && h <= 0x7fffffffu,
               "{}: invalid PNG size {}x{}", what, w, h);
  return {w, h};
}

std::string base64_decode(const std::string& in) {
  auto val = [](unsigned char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::string out;
  out.reserve(in.size() * 3 / 4);
  uint32_t acc = 0;
  int bits = 0, pad = 0;
  size_t n = 0;
  for (size_t i = 0; i < in.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(in[i]);
    if (c == ' ' || c == '\n' || c == '\r' || c == '\t') continue;
    ++n;
    if (c == '=') {
      ++pad;
      continue;
    }
    PPRNET_CHECK(pad == 0, "base64: data after '=' padding (character {})", i);
    const int v = val(c);
    PPRNET_CHECK(
        v >= 0, "base64: invalid character '{}' at position {}",
        std::isprint(c) ? std::string(1, static_cast<char>(c)) : fmt::format("\\x{:02x}", c), i);
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xFF));
    }
  }
  PPRNET_CHECK(n % 4 == 0 && pad <= 2, "base64: length {} is not a multiple of 4", n);
  return out;
}

std::string base64_encode(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8) | uint8_t(in[i + 2]);
    for (int k = 3; k >= 0; --k) out.push_back(t[(v >> (6 * k)) & 63]);
  }
  if (i + 1 == in.size()) {
    const uint32_t v = uint8_t(in[i]) << 16;
    out += {t[(v >> 18) & 63], t[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8);
    out += {t[(v >> 18) & 63], t[(v >> 12) & 63], t[(v >> 6) & 63], '='};
  }
  return out;
}

nlohmann::json health_json(const infer::Predictor& p) {
  json classes = json::array();
  for (const auto& c : p.classes()) classes.push_back(c.name);
  return {{"status", "ok"},
          {"model", p.model_path()},
          {"classes", classes},
          {"num_points", p.config().npoints},
          {"preset", p.config().preset}};
}

Reply handle_predict_depth(const infer::Predictor& p, const infer::PredictOptions& o,
                           const std::string& png_bytes, const std::string& camera_text,
                           const CropDefaults& crop, const std::string& empty_bin_png,
                           const RequestLimits& limits) {
  return guarded([&] {
    const Camera cam = io::parse_camera_params(camera_text, "camera_params");
    check_camera_size(cam, limits);
    const RequestCrop rc = resolve_crop(crop, "", empty_bin_png, std::nullopt);
    check_png_size(png_bytes, "the depth PNG", cam, limits);
    return run_depth(p, o, png_bytes, cam, rc, crop, limits);
  });
}

Reply handle_predict_json(const infer::Predictor& p, const infer::PredictOptions& defaults,
                          const std::string& body, const CropDefaults& crop,
                          const RequestLimits& limits) {
  return guarded([&]() -> Reply {
    json j;
    try {
      j = json::parse(body);
    } catch (const json::parse_error& e) {
      return error_reply(400, fmt::format("malformed JSON: {}", e.what()));
    }
    PPRNET_CHECK(j.is_object(), "the request body must be a JSON object");
    const infer::PredictOptions o = apply_options(defaults, j);
    Camera cam;
    const bool has_cam = j.contains("camera") || j.contains("camera_params");
    if (j.contains("camera_params")) {
      PPRNET_CHECK(j["camera_params"].is_string(), "\"camera_params\" must be a string");
      cam = io::parse_camera_params(j["camera_params"].get<std::string>(), "camera_params");
    } else if (j.contains("camera")) {
      cam = io::camera_from_json(j["camera"], "camera");
    }
    if (has_cam) check_camera_size(cam, limits);
    if (j.contains("depth_png_base64")) {
      PPRNET_CHECK(j["depth_png_base64"].is_string(), "\"depth_png_base64\" must be a string");
      PPRNET_CHECK(has_cam, "a depth image needs \"camera\" or \"camera_params\"");
      std::string crop_name, empty_bin;
      if (j.contains("crop")) {
        PPRNET_CHECK(j["crop"].is_string(), "\"crop\" must be a string");
        crop_name = j["crop"].get<std::string>();
      }
      if (j.contains("empty_bin_png_base64")) {
        PPRNET_CHECK(j["empty_bin_png_base64"].is_string(),
                     "\"empty_bin_png_base64\" must be a string");
        empty_bin = base64_decode(j["empty_bin_png_base64"].get<std::string>());
        PPRNET_CHECK(!empty_bin.empty(), "\"empty_bin_png_base64\" is empty");
      }
      const RequestCrop rc = resolve_crop(crop, crop_name, empty_bin, box_from_json(j));
      const std::string png = base64_decode(j["depth_png_base64"].get<std::string>());
      check_png_size(png, "the depth PNG", cam, limits);
      return run_depth(p, o, png, cam, rc, crop, limits);
    }
    if (j.contains("points")) {
      const json& pts = j["points"];
      PPRNET_CHECK(pts.is_array(), "\"points\" must be a list of [x,y,z]");
      cloud::PointCloud pc;
      pc.points.reserve(pts.size());
      for (size_t i = 0; i < pts.size(); ++i) {
        const json& q = pts[i];
        PPRNET_CHECK(q.is_array() && q.size() == 3 && q[0].is_number() && q[1].is_number() &&
                         q[2].is_number(),
                     "\"points\"[{}] must be [x, y, z] numbers", i);
        pc.points.emplace_back(q[0].get<float>(), q[1].get<float>(), q[2].get<float>());
      }
      pc.pixel.assign(pc.points.size(), -1);
      const infer::PredictResult r = p.predict_cloud(std::move(pc), cam, o);
      json reply = infer::result_to_json(r);
      if (r.cloud_points == 0)
        reply["warnings"] = json::array({"no finite point in the request: no detection"});
      return {200, reply};
    }
    fail(
        "the request needs \"depth_png_base64\" (with \"camera\" or \"camera_params\") or "
        "\"points\"");
  });
}

namespace {

// Debian's cpp-httplib (0.11) has no public entry point that serves one
// already-accepted socket: its own accept loop hands each connection to a
// thread at once, so idle or slow clients hold every thread (the audit's
// stall). We run our own accept loop (poll, no thread per waiting client)
// and hand a connection to httplib only when its headers are complete,
// through Server::process_and_close_socket — a private virtual member,
// reached with the standard's explicit-instantiation access rule
// ([temp.explicit]: access is not checked in the template arguments of an
// explicit instantiation). The call dispatches virtually to httplib's own
// implementation.
using ProcessSocketFn = bool (httplib::Server::*)(socket_t);
struct ProcessSocketTag {
  friend ProcessSocketFn process_socket_member(ProcessSocketTag);
};
template <ProcessSocketFn F>
struct ProcessSocketAccess {
  friend ProcessSocketFn process_socket_member(ProcessSocketTag) { return F; }
};
template struct ProcessSocketAccess<&httplib::Server::process_and_close_socket>;

class HttpCore : public httplib::Server {
 public:
  /// process_server_socket keeps serving while svr_sock_ is valid.
  void set_listening(socket_t s) { svr_sock_ = s; }
  /// Serves one request on `sock` and closes it (httplib's request handling).
  void serve_socket(socket_t sock) { (this->*process_socket_member(ProcessSocketTag{}))(sock); }
};

/// Fixed threads over a FIFO; drain() finishes every queued job and joins.
class Workers {
 public:
  explicit Workers(int n) {
    for (int i = 0; i < n; ++i) threads_.emplace_back([this] { loop(); });
  }
  ~Workers() { drain(); }
  void submit(std::function<void()> job) {
    {
      std::lock_guard<std::mutex> lk(mu_);
      jobs_.push_back(std::move(job));
    }
    cv_.notify_one();
  }
  void drain() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_)
      if (t.joinable()) t.join();
  }

 private:
  void loop() {
    for (;;) {
      std::function<void()> job;
      {
        std::unique_lock<std::mutex> lk(mu_);
        cv_.wait(lk, [&] { return stop_ || !jobs_.empty(); });
        if (jobs_.empty()) return;  // stop_ and nothing left
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      job();
    }
  }
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void set_timeout(double s, const std::function<void(time_t, time_t)>& f) {
  const auto sec = static_cast<time_t>(s);
  f(sec, static_cast<time_t>((s - static_cast<double>(sec)) * 1e6));
}

/// The JSON body of an error reply (also written raw for refused connections).
std::string error_body(const std::string& message) { return json{{"error", message}}.dump(); }

/// Constant-time comparison (the token must not leak through timing).
bool same_secret(const std::string& a, const std::string& b) {
  const size_t n = std::max(a.size(), b.size());
  unsigned d = a.size() == b.size() ? 0u : 1u;
  for (size_t i = 0; i < n; ++i)
    d |= unsigned(uint8_t(i < a.size() ? a[i] : 0) ^ uint8_t(i < b.size() ? b[i] : 0));
  return d == 0;
}

}  // namespace

struct PredictServer::Impl {
  HttpCore http;
  const infer::Predictor* predictor = nullptr;
  ServerOptions o;
  size_t discard_cap = 0;  ///< bytes of an oversized body read (and dropped) so the 413 arrives
  int listen_fd = -1;
  int wake[2] = {-1, -1};
  std::atomic<bool> stopping{false};
  std::atomic<bool> running{false};
  std::atomic<int> connections{0};
  std::atomic<int> predict_load{0};
  std::atomic<int64_t> last_request_ms{0};
  std::unique_ptr<Workers> io, infer;

  Reply predict_in_pool(std::function<Reply()> job);
  void on_predict(const httplib::Request& req, httplib::Response& res,
                  const httplib::ContentReader& reader);
  httplib::Server::HandlerResponse pre_route(const httplib::Request& req,
                                             httplib::Response& res);
  std::optional<Reply> auth_failure(const httplib::Request& req) const;
  void run_loop();
};

namespace {
void send_reply(httplib::Response& res, const Reply& r) {
  res.status = r.status;
  if (r.status == 503) res.set_header("Retry-After", "1");
  if (r.status == 401) res.set_header("WWW-Authenticate", "Bearer");
  res.set_content(r.body.dump(), "application/json");
}
}  // namespace

std::optional<Reply> PredictServer::Impl::auth_failure(const httplib::Request& req) const {
  if (o.token.empty()) return std::nullopt;
  const std::string h = req.get_header_value("Authorization");
  const std::string prefix = "Bearer ";
  if (h.empty()) return error_reply(401, "authentication required: send \"Authorization: Bearer <token>\"");
  if (h.size() <= prefix.size() || h.compare(0, prefix.size(), prefix) != 0 ||
      !same_secret(h.substr(prefix.size()), o.token))
    return error_reply(401, "wrong bearer token");
  return std::nullopt;
}

Reply PredictServer::Impl::predict_in_pool(std::function<Reply()> job) {
  const int capacity = o.threads + o.queue;
  if (predict_load.fetch_add(1) >= capacity) {
    predict_load.fetch_sub(1);
    return error_reply(503, fmt::format("busy: {} prediction requests are running or queued "
                                        "(--threads {} + --queue {}); retry later",
                                        capacity, o.threads, o.queue));
  }
  auto promise = std::make_shared<std::promise<Reply>>();
  std::future<Reply> done = promise->get_future();
  infer->submit([this, promise, job = std::move(job)] {
    Reply r;
    try {
      r = job();
    } catch (const std::exception& e) {
      r = error_reply(500, fmt::format("internal error: {}", e.what()));
    }
    last_request_ms = now_ms();
    predict_load.fetch_sub(1);
    promise->set_value(std::move(r));
  });
  return done.get();
}

httplib::Server::HandlerResponse PredictServer::Impl::pre_route(const httplib::Request& req,
                                                                httplib::Response& res) {
  using HR = httplib::Server::HandlerResponse;
  last_request_ms = now_ms();
  const bool health = req.path == "/health", predict = req.path == "/predict";
  const bool has_body = req.has_header("Transfer-Encoding") ||
                        (req.has_header("Content-Length") &&
                         req.get_header_value("Content-Length") != "0");
  // Everything but GET /health and POST /predict is answered here, before any
  // body is read (httplib would read an unknown route's chunked body whole).
  if (!health && !predict) {
    send_reply(res, error_reply(404, fmt::format("no such endpoint: {} {}", req.method, req.path)));
    return HR::Handled;
  }
  if ((health && req.method != "GET" && req.method != "HEAD") ||
      (predict && req.method != "POST")) {
    res.set_header("Allow", health ? "GET" : "POST");
    send_reply(res, error_reply(405, fmt::format("method {} not allowed on {}", req.method, req.path)));
    return HR::Handled;
  }
  if (health) {
    if (has_body) {
      send_reply(res, error_reply(400, "GET /health takes no body"));
      return HR::Handled;
    }
    return HR::Unhandled;
  }
  if (auto fail401 = auth_failure(req)) {
    send_reply(res, *fail401);
    return HR::Handled;
  }
  const std::string te = req.get_header_value("Transfer-Encoding");
  if (te.empty() && !req.has_header("Content-Length")) {
    // RFC 9112 §6.3: such a request has no body (httplib would read to the
    // connection's end, which a client that half-closes never sees answered).
    send_reply(res, error_reply(411, "POST /predict needs a Content-Length or a chunked body"));
    return HR::Handled;
  }
  if (!te.empty() && te != "chunked") {
    send_reply(res, error_reply(400, fmt::format("unsupported Transfer-Encoding \"{}\"", te)));
    return HR::Handled;
  }
  if (req.has_header("Content-Length")) {
    const std::string cl = req.get_header_value("Content-Length");
    const bool digits = !cl.empty() && cl.size() <= 19 &&
                        std::all_of(cl.begin(), cl.end(), [](char c) { return c >= '0' && c <= '9'; });
    if (!digits) {
      send_reply(res, error_reply(400, fmt::format("bad Content-Length \"{}\"", cl)));
      return HR::Handled;
    }
    const uint64_t n = std::stoull(cl);
    if (n > discard_cap) {  // not worth reading: refuse at once
      send_reply(res, error_reply(413, fmt::format("request body too large ({} bytes, limit {})",
                                                   n, o.max_body_bytes)));
      return HR::Handled;
    }
  }
  return HR::Unhandled;
}

void PredictServer::Impl::on_predict(const httplib::Request& req, httplib::Response& res,
                                     const httplib::ContentReader& reader) {
  // The body is read here, with the limit applied to what arrives (a chunked
  // or unframed body declares no length). Past the limit the bytes are
  // dropped, up to discard_cap, so that the client reads the 413.
  size_t total = 0;
  bool too_big = false;
  auto take = [&](std::string& dst, const char* data, size_t n) {
    total += n;
    if (total > o.max_body_bytes) {
      if (!too_big) std::string().swap(dst);
      too_big = true;
      return total <= discard_cap;
    }
    dst.append(data, n);
    return true;
  };
  Reply r;
  if (req.is_multipart_form_data()) {
    auto parts = std::make_shared<std::map<std::string, std::string>>();
    std::string* current = nullptr;
    int count = 0;
    const bool ok = reader(
        [&](const httplib::MultipartFormData& f) {
          if (++count > 16) return false;
          current = &(*parts)[f.name];
          current->clear();
          return true;
        },
        [&](const char* data, size_t n) { return current && take(*current, data, n); });
    if (too_big)
      r = error_reply(413, fmt::format("request body too large (limit {} bytes)", o.max_body_bytes));
    else if (!ok || count > 16)
      r = error_reply(400, "malformed or incomplete multipart body");
    else if (!parts->count("depth") || !parts->count("camera_params"))
      r = error_reply(400, "multipart request needs the parts \"depth\" and \"camera_params\"");
    else
      r = predict_in_pool([this, parts] {
        const auto eb = parts->find("empty_bin");
        return handle_predict_depth(*predictor, o.predict, parts->at("depth"),
                                    parts->at("camera_params"), o.crop,
                                    eb != parts->end() ? eb->second : std::string(), o.limits);
      });
  } else {
    auto body = std::make_shared<std::string>();
    const bool ok = reader([&](const char* data, size_t n) { return take(*body, data, n); });
    if (too_big)
      r = error_reply(413, fmt::format("request body too large (limit {} bytes)", o.max_body_bytes));
    else if (!ok)
      r = error_reply(400, "malformed or incomplete request body");
    else
      r = predict_in_pool([this, body] {
        return handle_predict_json(*predictor, o.predict, *body, o.crop, o.limits);
      });
  }
  if (r.status >= 500 && r.status != 503) log::error("POST /predict: {}", r.body.value("error", ""));
  send_reply(res, r);
}

std::shared_ptr<const cloud::EmptyBin> EmptyBinCache::get(const std::string& png,
                                                          const Camera& camera,
                                                          int median_radius) {
  const std::string key = io::camera_to_json(camera).dump() + "|" + std::to_string(median_radius);
  std::lock_guard<std::mutex> lock(m_);
  if (value_ && key == key_) return value_;
  value_ = std::make_shared<const cloud::EmptyBin>(
      data::empty_bin_from_png(png, "the empty-bin PNG", camera, median_radius));
  key_ = key;
  ++builds_;
  return value_;
}

int EmptyBinCache::builds() const {
  std::lock_guard<std::mutex> lock(m_);
  return builds_;
}

PredictServer::PredictServer(const infer::Predictor& predictor, ServerOptions o)
    : impl_(std::make_unique<Impl>()) {
  PPRNET_CHECK(o.threads >= 1, "ServerOptions.threads must be >= 1, got {}", o.threads);
  PPRNET_CHECK(o.queue >= 0, "ServerOptions.queue must be >= 0, got {}", o.queue);
  PPRNET_CHECK(o.io_threads >= 1, "ServerOptions.io_threads must be >= 1, got {}", o.io_threads);
  PPRNET_CHECK(o.max_connections >= 1, "ServerOptions.max_connections must be >= 1, got {}",
               o.max_connections);
  PPRNET_CHECK(o.max_body_bytes >= 1, "ServerOptions.max_body_bytes must be >= 1");
  PPRNET_CHECK(o.port >= 0 && o.port <= 65535, "ServerOptions.port {} out of range", o.port);
  PPRNET_CHECK(o.read_timeout_s > 0 && o.write_timeout_s > 0 && o.idle_timeout_s > 0,
               "ServerOptions: timeouts must be > 0");
  PPRNET_CHECK(o.limits.max_image_pixels >= 1, "ServerOptions.limits.max_image_pixels must be >= 1");
  o.predict.validate();
  if (!o.crop.empty_bin_png.empty() && !o.crop.cache) o.crop.cache = std::make_shared<EmptyBinCache>();
  Impl& m = *impl_;
  m.predictor = &predictor;
  m.discard_cap = std::max<size_t>(o.max_body_bytes * 2, size_t{256} << 20);
  m.o = std::move(o);
  auto& svr = m.http;
  svr.set_payload_max_length(m.discard_cap);
  set_timeout(m.o.read_timeout_s, [&](time_t s, time_t us) { svr.set_read_timeout(s, us); });
  set_timeout(m.o.write_timeout_s, [&](time_t s, time_t us) { svr.set_write_timeout(s, us); });
  svr.set_keep_alive_max_count(1);  // one request per connection: no thread waits for a next one
  svr.set_keep_alive_timeout(1);
  Impl* im = impl_.get();
  svr.set_pre_routing_handler(
      [im](const httplib::Request& req, httplib::Response& res) { return im->pre_route(req, res); });
  svr.set_expect_100_continue_handler([im](const httplib::Request& req, httplib::Response& res) {
    if (im->pre_route(req, res) == httplib::Server::HandlerResponse::Handled) return res.status;
    if (req.has_header("Content-Length") &&
        std::stoull(req.get_header_value("Content-Length")) > im->o.max_body_bytes) {
      send_reply(res, error_reply(413, fmt::format("request body too large (limit {} bytes)",
                                                   im->o.max_body_bytes)));
      return 413;
    }
    return 100;
  });
  svr.Get("/health", [im](const httplib::Request&, httplib::Response& res) {
    json j = health_json(*im->predictor);
    // The settings every request starts from (the model's inference.json
    // over the library's defaults): what a cell gets without "options".
    j["options"] = infer::settings_to_json(im->o.predict);
    j["load"] = {{"predict_in_progress", im->predict_load.load()},
                 {"predict_capacity", im->o.threads + im->o.queue},
                 {"connections", im->connections.load()}};
    send_reply(res, {200, j});
  });
  svr.Post("/predict", [im](const httplib::Request& req, httplib::Response& res,
                            const httplib::ContentReader& reader) { im->on_predict(req, res, reader); });
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // our own handlers wrote the error already
    std::string msg;
    if (res.status == 413)
      msg = "request body too large";
    else if (res.status == 404)
      msg = fmt::format("no such endpoint: {} {}", req.method, req.path);
    else if (res.status == 400)
      msg = "malformed HTTP request";
    else
      msg = fmt::format("HTTP {}", res.status);
    res.set_content(error_body(msg), "application/json");
  });
  svr.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string msg = "internal error";
        int status = 500;
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::invalid_argument& e) {  // e.g. a numeric header that is not one
          status = 400;
          msg = std::string("malformed request: ") + e.what();
        } catch (const std::out_of_range& e) {
          status = 400;
          msg = std::string("malformed request: ") + e.what();
        } catch (const std::exception& e) {
          msg += std::string(": ") + e.what();
        } catch (...) {
        }
        res.status = status;
        res.set_content(error_body(msg), "application/json");
      });
  // A /predict request holds its io thread while it waits for a worker, so
  // the io pool has room for every admitted prediction plus io_threads more:
  // /health and new requests never wait behind the network.
  m.io = std::make_unique<Workers>(m.o.io_threads + m.o.threads + m.o.queue);
  m.infer = std::make_unique<Workers>(m.o.threads);
  PPRNET_CHECK(::pipe2(m.wake, O_CLOEXEC | O_NONBLOCK) == 0, "cannot create a pipe ({})",
               std::strerror(errno));
  host_ = m.o.host;
  port_ = m.o.port;
}

PredictServer::~PredictServer() {
  if (!impl_) return;
  stop();
  impl_->io.reset();
  impl_->infer.reset();
  impl_->http.set_listening(INVALID_SOCKET);
  if (impl_->listen_fd >= 0) ::close(impl_->listen_fd);
  for (int fd : impl_->wake)
    if (fd >= 0) ::close(fd);
}

int PredictServer::bind() {
  Impl& m = *impl_;
  PPRNET_CHECK(m.listen_fd < 0, "PredictServer::bind: already bound");
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* res = nullptr;
  const std::string service = std::to_string(port_);
  const int gai = ::getaddrinfo(host_.c_str(), service.c_str(), &hints, &res);
  PPRNET_CHECK(gai == 0, "cannot resolve the listen address {} ({})", host_, ::gai_strerror(gai));
  std::string why = "no address";
  for (addrinfo* a = res; a; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    const int yes = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (::bind(fd, a->ai_addr, a->ai_addrlen) == 0 && ::listen(fd, 128) == 0) {
      m.listen_fd = fd;
      break;
    }
    why = std::strerror(errno);
    ::close(fd);
  }
  ::freeaddrinfo(res);
  PPRNET_CHECK(m.listen_fd >= 0, "cannot bind {}:{} ({})", host_, port_, why);
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  ::getsockname(m.listen_fd, reinterpret_cast<sockaddr*>(&ss), &len);
  port_ = ss.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port)
                                   : ntohs(reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
  m.http.set_listening(m.listen_fd);
  return port_;
}

void PredictServer::Impl::run_loop() {
  struct Waiting {
    int fd;
    int64_t deadline_ms;
    int64_t recheck_ms;  ///< headers incomplete: look again then (poll would spin on the data)
  };
  std::vector<Waiting> waiting;
  std::vector<pollfd> fds;
  bool trimmed = true;
  const auto idle_ms = static_cast<int64_t>(o.idle_timeout_s * 1000);
  auto close_waiting = [&](int fd) {
    ::close(fd);
    connections.fetch_sub(1);
  };
  auto dispatch = [&](int fd) {
    trimmed = false;
    io->submit([this, fd] {
      http.serve_socket(fd);
      connections.fetch_sub(1);
    });
  };
  while (!stopping) {
    const int64_t now = now_ms();
    fds.clear();
    fds.push_back({wake[0], POLLIN, 0});
    fds.push_back({listen_fd, POLLIN, 0});
    int64_t timeout = 1000;
    for (const auto& w : waiting) {
      const bool rechecking = w.recheck_ms > now;
      fds.push_back({w.fd, static_cast<short>(rechecking ? 0 : POLLIN), 0});
      timeout = std::min(timeout, std::max<int64_t>(0, (rechecking ? w.recheck_ms : w.deadline_ms) - now));
    }
    if (!trimmed && o.trim_after_idle_s >= 0) timeout = std::min<int64_t>(timeout, 250);
    const int n = ::poll(fds.data(), fds.size(), static_cast<int>(timeout));
    if (n < 0 && errno != EINTR) {
      log::error("pprnet serve: poll failed ({})", std::strerror(errno));
      break;
    }
    if (stopping) break;
    if (fds[0].revents & POLLIN) {
      char buf[64];
      while (::read(wake[0], buf, sizeof buf) > 0) {
      }
    }
    const int64_t t = now_ms();
    // Waiting connections: complete headers → a thread; past the deadline → closed.
    std::vector<Waiting> still;
    for (size_t i = 0; i < waiting.size(); ++i) {
      Waiting w = waiting[i];
      const short re = fds[i + 2].revents;
      const bool look = (re & (POLLIN | POLLHUP | POLLERR)) || (w.recheck_ms != 0 && w.recheck_ms <= t);
      if (look) {
        char peek[16384];
        const ssize_t k = ::recv(w.fd, peek, sizeof peek, MSG_PEEK | MSG_DONTWAIT);
        const bool complete = k > 0 && (memmem(peek, static_cast<size_t>(k), "\r\n\r\n", 4) ||
                                        static_cast<size_t>(k) == sizeof peek);
        if (k == 0 || (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) {
          close_waiting(w.fd);  // closed by the client
          continue;
        }
        if (complete) {
          dispatch(w.fd);
          continue;
        }
        if (k > 0) w.recheck_ms = t + 20;  // part of the headers: look again in 20 ms
      }
      if (t >= w.deadline_ms) {
        close_waiting(w.fd);  // sent nothing, or not whole headers, in idle_timeout_s
        continue;
      }
      still.push_back(w);
    }
    waiting.swap(still);
    // New connections.
    if (fds[1].revents & POLLIN) {
      for (;;) {
        const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
        if (fd < 0) break;  // EAGAIN (none left), EMFILE (retried at the next poll), ...
        if (connections.load() >= o.max_connections) {
          const std::string body =
              error_body(fmt::format("too many connections (limit {}); retry later", o.max_connections));
          const std::string reply = fmt::format(
              "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n"
              "Content-Length: {}\r\nRetry-After: 1\r\nConnection: close\r\n\r\n{}",
              body.size(), body);
          (void)::send(fd, reply.data(), reply.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
          ::close(fd);
          continue;
        }
        // httplib's stream expects a blocking socket (it waits with select).
        ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
        connections.fetch_add(1);
        waiting.push_back({fd, t + idle_ms, 0});
      }
    }
    // Idle: give freed memory back (see docs/serve.md).
    if (!trimmed && o.trim_after_idle_s >= 0 && predict_load.load() == 0 &&
        connections.load() == static_cast<int>(waiting.size()) &&
        t - last_request_ms.load() >= static_cast<int64_t>(o.trim_after_idle_s * 1000)) {
#ifdef __GLIBC__
      ::malloc_trim(0);
#endif
      trimmed = true;
    }
  }
  // Shutdown: refuse new connections, drop the ones whose request has not
  // arrived, finish the ones being served.
  ::close(listen_fd);
  for (const auto& w : waiting) close_waiting(w.fd);
  io->drain();
  infer->drain();
  http.set_listening(INVALID_SOCKET);
  listen_fd = -1;
}

void PredictServer::run() {
  Impl& m = *impl_;
  PPRNET_CHECK(m.listen_fd >= 0, "PredictServer::run: bind() first");
  PPRNET_CHECK(!m.running.exchange(true), "PredictServer::run: already running");
  std::signal(SIGPIPE, SIG_IGN);  // a client that goes away must not end the process
  m.run_loop();
}

void PredictServer::stop() {
  if (!impl_) return;
  impl_->stopping = true;
  if (impl_->wake[1] >= 0) {
    const char c = 1;
    (void)!::write(impl_->wake[1], &c, 1);
  }
}

PredictServer::Load PredictServer::load() const {
  return {impl_->predict_load.load(), impl_->connections.load()};
}

}  // namespace pprnet::serve
