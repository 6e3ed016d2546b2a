// pprnet/serve/server.h — PPR-Net as an HTTP service (`pprnet serve`).
//
//   infer::Predictor predictor("best.ckpt");
//   serve::ServerOptions o;  o.port = 0;            // 0: an ephemeral port
//   serve::PredictServer server(predictor, o);
//   int port = server.bind();                       // throws when it cannot bind
//   std::thread t([&] { server.run(); });           // blocks until stop()
//   ...; server.stop(); t.join();
//
// Endpoints:
//   GET  /health   → {"status": "ok", "model": path, "classes": [names],
//                     "num_points": N, "preset": ...}
//   POST /predict  → predict's result as JSON (infer::result_to_json:
//                    {"detections": [Siléane result entries, R/t object →
//                    world], "timings_ms": {...}, ...}); the request is one of
//     - multipart/form-data with parts "depth" (16-bit PNG, Siléane encoding
//       with the camera's clip range) and "camera_params" (the text of a
//       camera_params.txt);
//     - application/json {"depth_png_base64": "...", "camera": {width,
//       height, fu, fv, cu, cv, clip_start, clip_end, location: [x,y,z],
//       rotation: [w,x,y,z]} | "camera_params": "<file text>"};
//     - application/json {"points": [[x,y,z], ...]} (camera frame, metres;
//       optional "camera" as above for the world pose).
//     Optional JSON field "options": {"visibility_threshold", "icp",
//     "min_members", "bandwidth"} over the server's defaults.
//   Bin removal of a depth request (CropDefaults; no ground truth here): the
//   cell's empty-bin capture given at start-up (pprnet serve --empty-bin),
//   or the request's own ("empty_bin_png_base64", or the multipart part
//   "empty_bin"), or a world-frame box (--bin-box, or "bin_box": [x0, y0,
//   z0, x1, y1, z1]); "crop": "empty-bin" | "bin-box" | "none" picks one
//   (default: empty-bin when an empty-bin image is known, else bin-box when
//   a box is, else none). A crop that leaves no point gives zero detections
//   and a "warnings" entry, never an error.
// Errors: a bad request (malformed JSON, bad base64, corrupt PNG, size
// mismatch, missing field, malformed HTTP framing) → 400; a missing or wrong
// bearer token → 401; a body over max_body_bytes (declared, chunked or
// unframed alike) or an image over max_image_pixels → 413; an unknown path →
// 404; a wrong method → 405; the predict queue full or too many connections →
// 503 (with Retry-After); an internal failure → 500 — always with
// {"error": message}. No request can crash the server.
// Authentication: with ServerOptions::token, POST /predict needs the header
// "Authorization: Bearer <token>"; GET /health stays open (it tells no more
// than that the service is up, the model file, classes and load).
// Concurrency (docs/serve.md): the listener thread (run()) accepts
// connections and holds them — without a thread — until their request
// headers have arrived whole (a client that sends nothing or dribbles its
// headers for idle_timeout_s is dropped; more than max_connections open
// connections are answered 503 at once); io threads then read the body,
// answer /health and write replies (io_threads + threads + queue of them); `threads` inference workers run
// /predict with at most `queue` requests waiting (more → 503). /health never
// waits for the network. One request per connection (Connection: close).
// stop() is async-signal-safe; run() then stops accepting, finishes every
// request already read and returns.
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/infer/predictor.h"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>

namespace pprnet::serve {

/// The empty-bin reference of the server's start-up capture, made once per
/// camera and reused by every request that crops with it (decoding the PNG
/// and its median filter per request cost more than the crop). One entry:
/// a robot cell has one camera; a request with another camera replaces it.
/// Thread-safe.
class EmptyBinCache {
 public:
  /// The reference of `png` (the server's capture, the same bytes every
  /// call) for `camera`; built on a miss. Throws like
  /// data::empty_bin_from_png.
  std::shared_ptr<const cloud::EmptyBin> get(const std::string& png, const Camera& camera,
                                             int median_radius);
  /// References built so far (misses).
  int builds() const;

 private:
  mutable std::mutex m_;
  std::string key_;
  std::shared_ptr<const cloud::EmptyBin> value_;
  int builds_ = 0;
};

/// The server's bin removal (see the header comment).
struct CropDefaults {
  std::string empty_bin_png;  ///< PNG bytes of the empty bin's capture ("" = none)
  std::optional<Eigen::AlignedBox3d> bin_box;  ///< world frame, metres
  double margin = cloud::CropOptions{}.reference_margin;  ///< least empty-bin margin, metres
  double sigmas = 2.0;  ///< margin = max(least, this × the capture's measured noise)
  int median_radius = 2;                                   ///< cloud::empty_bin_reference
  /// Where the reference of empty_bin_png is kept between requests (shared
  /// by copies); null: made per request. PredictServer sets one.
  std::shared_ptr<EmptyBinCache> cache;
};

/// Per-request limits of the handlers (checked before anything is decoded).
struct RequestLimits {
  int64_t max_image_pixels = 4096 * 4096;  ///< a larger PNG or camera → 413
};

struct ServerOptions {
  std::string host = "127.0.0.1";     ///< listen address (loopback by default)
  int port = 8080;                    ///< 0: an ephemeral port (see bind())
  size_t max_body_bytes = 32u << 20;  ///< larger requests get 413 (chunked ones too)
  int threads = 2;                    ///< inference workers (>= 1)
  int queue = 8;                      ///< /predict requests waiting for a worker (>= 0)
  /// Threads reading bodies and writing replies besides those of the
  /// admitted predictions (the pool has io_threads + threads + queue).
  int io_threads = 4;
  int max_connections = 64;           ///< open connections; more are answered 503 (>= 1)
  double read_timeout_s = 10;         ///< a read of the body that stalls this long fails
  double write_timeout_s = 10;        ///< a write of the reply that stalls this long fails
  double idle_timeout_s = 10;         ///< headers not complete after this long: dropped
  std::string token;                  ///< bearer token of /predict ("" = none)
  /// Freed memory goes back to the OS once the service has had no request
  /// for this long (malloc_trim; < 0: never) — see docs/serve.md.
  double trim_after_idle_s = 2;
  RequestLimits limits;
  infer::PredictOptions predict;      ///< defaults of every request
  CropDefaults crop;                  ///< bin removal of depth requests
};

/// One HTTP reply (status + JSON body).
struct Reply {
  int status = 200;
  nlohmann::json body;
};

/// The /predict logic without sockets (tests, other transports): a JSON body
/// (see header comment). Never throws: errors become 4xx/5xx replies.
Reply handle_predict_json(const infer::Predictor& predictor, const infer::PredictOptions& defaults,
                          const std::string& body, const CropDefaults& crop = {},
                          const RequestLimits& limits = {});
/// The same for the multipart form's parts (raw PNG bytes, camera text, and
/// the optional empty-bin PNG bytes).
Reply handle_predict_depth(const infer::Predictor& predictor, const infer::PredictOptions& options,
                           const std::string& png_bytes, const std::string& camera_text,
                           const CropDefaults& crop = {}, const std::string& empty_bin_png = "",
                           const RequestLimits& limits = {});
/// GET /health's body.
nlohmann::json health_json(const infer::Predictor& predictor);

/// Width and height from a PNG's IHDR chunk (the first 24 bytes), without
/// decoding; throws pprnet::Error naming `what` when the bytes are no PNG.
std::pair<uint32_t, uint32_t> png_header_size(const std::string& bytes, const std::string& what);

/// Decodes standard base64 (RFC 4648, '=' padding, whitespace ignored);
/// throws pprnet::Error on any other character or a bad length.
std::string base64_decode(const std::string& text);
std::string base64_encode(const std::string& bytes);

class PredictServer {
 public:
  /// `predictor` must outlive the server. Throws on invalid options.
  PredictServer(const infer::Predictor& predictor, ServerOptions options);
  ~PredictServer();
  /// Binds host:port (port 0: any free port); returns the port. Throws
  /// pprnet::Error when the address cannot be bound.
  int bind();
  /// Serves until stop() (call bind() first).
  void run();
  /// Stops a running server: no new connection; requests already read are
  /// finished, then run() returns. Thread-safe and async-signal-safe.
  void stop();
  int port() const { return port_; }
  /// Current load (what /health reports).
  struct Load {
    int predict_in_progress = 0;  ///< running or queued /predict requests
    int connections = 0;          ///< open connections
  };
  Load load() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string host_;
  int port_ = -1;
};

}  // namespace pprnet::serve
