#include "pprnet/serve/server.h"

#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <fmt/format.h>
#include <httplib.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace pprnet::serve {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

Reply error_reply(int status, const std::string& message) {
  return {status, json{{"error", message}}};
}

/// Decodes PNG bytes through a private temporary file (io::read_png16 reads files).
Image16 decode_png16(const std::string& bytes) {
  static std::atomic<uint64_t> counter{0};
  PPRNET_CHECK(!bytes.empty(), "the depth PNG is empty");
  const fs::path tmp = fs::temp_directory_path() /
                       fmt::format("pprnet-serve-{}-{}.png", ::getpid(), counter.fetch_add(1));
  {
    std::ofstream f(tmp, std::ios::binary);
    PPRNET_CHECK(static_cast<bool>(f), "cannot write a temporary file {}", tmp.string());
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  try {
    Image16 img = io::read_png16(tmp.string());
    fs::remove(tmp);
    return img;
  } catch (const Error& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    std::string what = e.what();
    // The temporary name means nothing to the client.
    if (auto p = what.find(tmp.string()); p != std::string::npos)
      what.replace(p, tmp.string().size(), "the depth PNG");
    throw Error(what);
  }
}

/// A camera JSON object as camera_params.txt text (the file parser checks it).
std::string camera_text_from_json(const json& c) {
  PPRNET_CHECK(c.is_object(), "\"camera\" must be an object");
  std::ostringstream s;
  for (const char* k : {"width", "height", "fu", "fv", "cu", "cv", "clip_start", "clip_end"}) {
    PPRNET_CHECK(c.contains(k), "\"camera\" lacks the field \"{}\"", k);
    PPRNET_CHECK(c[k].is_number(), "\"camera\".{} must be a number", k);
    s << k << '\t' << fmt::format("{}", c[k].get<double>()) << '\n';
  }
  for (const auto& [k, n] : {std::pair<const char*, size_t>{"location", 3}, {"rotation", 4}}) {
    if (!c.contains(k)) continue;  // the parser names a missing key
    PPRNET_CHECK(c[k].is_array() && c[k].size() == n, "\"camera\".{} must be {} numbers", k, n);
    s << k;
    for (const auto& v : c[k]) {
      PPRNET_CHECK(v.is_number(), "\"camera\".{} must be {} numbers", k, n);
      s << '\t' << fmt::format("{}", v.get<double>());
    }
    s << '\n';
  }
  return s.str();
}

infer::PredictOptions apply_options(infer::PredictOptions o, const json& j) {
  if (!j.contains("options")) return o;
  const json& x = j["options"];
  PPRNET_CHECK(x.is_object(), "\"options\" must be an object");
  for (auto it = x.begin(); it != x.end(); ++it) {
    const std::string& k = it.key();
    if (k == "visibility_threshold" && it->is_number())
      o.visibility_threshold = it->get<float>();
    else if (k == "icp" && it->is_boolean())
      o.icp = it->get<bool>();
    else if (k == "min_members" && it->is_number_integer())
      o.min_members = it->get<int64_t>();
    else if (k == "bandwidth" && it->is_number())
      o.bandwidth = it->get<double>();
    else
      fail("\"options\".{}: unknown option or wrong type", k);
  }
  o.validate();
  return o;
}

/// A request's bin removal: its own fields over the server's defaults.
struct RequestCrop {
  cloud::CropKind kind = cloud::CropKind::None;
  std::string empty_bin_png;  ///< bytes
  Eigen::AlignedBox3d box;
};

RequestCrop resolve_crop(const CropDefaults& d, const std::string& crop_name,
                         const std::string& request_empty_bin,
                         const std::optional<Eigen::AlignedBox3d>& request_box) {
  RequestCrop r;
  r.empty_bin_png = !request_empty_bin.empty() ? request_empty_bin : d.empty_bin_png;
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

Reply run_depth(const infer::Predictor& p, const infer::PredictOptions& o, const Image16& png,
                const Camera& cam, const RequestCrop& rc, const CropDefaults& d) {
  PPRNET_CHECK(png.width == cam.width && png.height == cam.height,
               "the depth PNG is {}x{} but the camera is {}x{}", png.width, png.height, cam.width,
               cam.height);
  const DepthImage depth = io::decode_depth_image(png, cam.clip_start, cam.clip_end);
  cloud::CropOptions crop;
  cloud::EmptyBin reference;
  if (rc.kind == cloud::CropKind::EmptyBin) {
    Image16 eb;
    try {
      eb = decode_png16(rc.empty_bin_png);
    } catch (const Error& e) {
      fail("the empty-bin image: {}", e.what());
    }
    PPRNET_CHECK(eb.width == cam.width && eb.height == cam.height,
                 "the empty-bin PNG is {}x{} but the camera is {}x{}: it must be a capture of the "
                 "same camera",
                 eb.width, eb.height, cam.width, cam.height);
    const DepthImage e = io::decode_depth_image(eb, cam.clip_start, cam.clip_end);
    reference = cloud::make_empty_bin({&e}, d.median_radius);
    crop = cloud::empty_bin_crop(reference, d.margin, d.sigmas);
  } else if (rc.kind == cloud::CropKind::BinBox) {
    crop.mode = cloud::CropOptions::Mode::BinBox;
    crop.box_world = rc.box;
  }
  const infer::PredictResult r = p.predict_depth(depth, cam, o, crop);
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
  } catch (const Error& e) {
    return error_reply(400, e.what());
  } catch (const std::exception& e) {
    return error_reply(500, fmt::format("internal error: {}", e.what()));
  }
}

}  // namespace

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
                           const CropDefaults& crop, const std::string& empty_bin_png) {
  return guarded([&] {
    const Camera cam = io::parse_camera_params(camera_text, "camera_params");
    const RequestCrop rc = resolve_crop(crop, "", empty_bin_png, std::nullopt);
    return run_depth(p, o, decode_png16(png_bytes), cam, rc, crop);
  });
}

Reply handle_predict_json(const infer::Predictor& p, const infer::PredictOptions& defaults,
                          const std::string& body, const CropDefaults& crop) {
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
      cam = io::parse_camera_params(camera_text_from_json(j["camera"]), "camera");
    }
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
      return run_depth(p, o, decode_png16(base64_decode(j["depth_png_base64"].get<std::string>())),
                       cam, rc, crop);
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
      return {200, infer::result_to_json(p.predict_cloud(std::move(pc), cam, o))};
    }
    fail(
        "the request needs \"depth_png_base64\" (with \"camera\" or \"camera_params\") or "
        "\"points\"");
  });
}

struct PredictServer::Impl {
  httplib::Server svr;
};

PredictServer::PredictServer(const infer::Predictor& predictor, ServerOptions o)
    : impl_(std::make_unique<Impl>()) {
  PPRNET_CHECK(o.threads >= 1, "ServerOptions.threads must be >= 1, got {}", o.threads);
  PPRNET_CHECK(o.max_body_bytes >= 1, "ServerOptions.max_body_bytes must be >= 1");
  PPRNET_CHECK(o.port >= 0 && o.port <= 65535, "ServerOptions.port {} out of range", o.port);
  o.predict.validate();
  auto& svr = impl_->svr;
  const int threads = o.threads;
  svr.new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
  svr.set_payload_max_length(o.max_body_bytes);
  const infer::Predictor* p = &predictor;
  const infer::PredictOptions defaults = o.predict;
  const CropDefaults crop = o.crop;
  auto send = [](httplib::Response& res, const Reply& r) {
    res.status = r.status;
    res.set_content(r.body.dump(), "application/json");
  };
  svr.Get("/health", [p, send](const httplib::Request&, httplib::Response& res) {
    send(res, {200, health_json(*p)});
  });
  svr.Post("/predict", [p, defaults, crop, send](const httplib::Request& req,
                                                 httplib::Response& res) {
    Reply r;
    if (req.is_multipart_form_data()) {
      if (!req.has_file("depth") || !req.has_file("camera_params"))
        r = error_reply(400, "multipart request needs the parts \"depth\" and \"camera_params\"");
      else
        r = handle_predict_depth(
            *p, defaults, req.get_file_value("depth").content,
            req.get_file_value("camera_params").content, crop,
            req.has_file("empty_bin") ? req.get_file_value("empty_bin").content : std::string());
    } else {
      r = handle_predict_json(*p, defaults, req.body, crop);
    }
    if (r.status >= 500) log::error("POST /predict: {}", r.body.value("error", ""));
    send(res, r);
  });
  auto not_allowed = [send](const httplib::Request& req, httplib::Response& res) {
    send(res, error_reply(405, fmt::format("method {} not allowed on {}", req.method, req.path)));
  };
  svr.Get("/predict", not_allowed);
  svr.Put("/predict", not_allowed);
  svr.Delete("/predict", not_allowed);
  svr.Post("/health", not_allowed);
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // our own handlers wrote the error already
    std::string msg;
    if (res.status == 413)
      msg = "request body too large";
    else if (res.status == 404)
      msg = fmt::format("no such endpoint: {} {}", req.method, req.path);
    else
      msg = fmt::format("HTTP {}", res.status);
    res.set_content(json{{"error", msg}}.dump(), "application/json");
  });
  svr.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string msg = "internal error";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          msg += std::string(": ") + e.what();
        } catch (...) {
        }
        res.status = 500;
        res.set_content(json{{"error", msg}}.dump(), "application/json");
      });
  host_ = o.host;
  port_ = o.port;
}

PredictServer::~PredictServer() { stop(); }

int PredictServer::bind() {
  auto& svr = impl_->svr;
  if (port_ == 0) {
    port_ = svr.bind_to_any_port(host_);
    PPRNET_CHECK(port_ > 0, "cannot bind {} on any port", host_);
  } else {
    PPRNET_CHECK(svr.bind_to_port(host_, port_), "cannot bind {}:{} (in use?)", host_, port_);
  }
  return port_;
}

void PredictServer::run() {
  PPRNET_CHECK(port_ > 0, "PredictServer::run: bind() first");
  impl_->svr.listen_after_bind();
}

void PredictServer::stop() {
  if (impl_) impl_->svr.stop();
}

}  // namespace pprnet::serve
