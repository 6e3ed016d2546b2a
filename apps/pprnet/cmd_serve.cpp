// pprnet serve — PPR-Net as an HTTP service (pprnet/serve/server.h).
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/settings_json.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/png_io.h"
#include "pprnet/serve/server.h"

#include <sys/stat.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>

namespace {

struct ServeCli {
  std::string model, objects, empty_bin, bin_box, token_file;
  pprnet::serve::ServerOptions server;
  double max_body_mb = 32;
  bool icp = false;
  int torch_threads = 0;
};

pprnet::serve::PredictServer* g_server = nullptr;
void on_signal(int) {
  if (g_server) g_server->stop();
}

/// The token of --token-file: the file's first line, without surrounding
/// whitespace; refused when empty or when others may read the file.
std::string read_token(const std::string& path) {
  using namespace pprnet;
  std::ifstream f(path);
  PPRNET_CHECK(static_cast<bool>(f), "--token-file {}: cannot open the file", path);
  std::string line;
  std::getline(f, line);
  const auto b = line.find_first_not_of(" \t\r\n");
  const auto e = line.find_last_not_of(" \t\r\n");
  PPRNET_CHECK(b != std::string::npos, "--token-file {}: the first line is empty", path);
  std::string token = line.substr(b, e - b + 1);
  PPRNET_CHECK(token.size() >= 16, "--token-file {}: the token has {} characters; use at least 16",
               path, token.size());
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && (st.st_mode & (S_IRWXG | S_IRWXO)))
    pprnet::log::warn("--token-file {}: others may read it (chmod 600)", path);
  return token;
}

void run_serve(ServeCli& c) {
  using namespace pprnet;
  PPRNET_CHECK(c.max_body_mb > 0 && c.max_body_mb <= 4096, "--max-body-mb must be in (0, 4096], got {}",
               c.max_body_mb);
  c.server.max_body_bytes = static_cast<size_t>(c.max_body_mb * 1024 * 1024);
  c.server.write_timeout_s = c.server.read_timeout_s;
  if (!c.token_file.empty()) c.server.token = read_token(c.token_file);
  if (c.server.host != "127.0.0.1" && c.server.host != "localhost" && c.server.host != "::1" &&
      c.server.token.empty())
    log::warn("--host {}: the service is reachable from other machines without authentication "
              "(give --token-file)",
              c.server.host);
  c.server.predict.icp = c.icp;
  // The model's own settings (MODEL_DIR/inference.json, chosen by `pprnet
  // fit` on validation) are the defaults of every request; a request's
  // "options" still win. --icp decides ICP.
  c.server.predict =
      infer::apply_model_settings_logged(c.model, c.server.predict, {"icp"}, "pprnet serve");
  if (!c.empty_bin.empty()) {
    std::ifstream f(c.empty_bin, std::ios::binary);
    PPRNET_CHECK(static_cast<bool>(f), "--empty-bin {}: cannot open the file", c.empty_bin);
    c.server.crop.empty_bin_png.assign(std::istreambuf_iterator<char>(f), {});
    PPRNET_CHECK(!c.server.crop.empty_bin_png.empty(), "--empty-bin {}: the file is empty",
                 c.empty_bin);
    (void)io::read_png16(c.empty_bin);  // a corrupt capture fails now, not at the first request
  }
  if (!c.bin_box.empty()) c.server.crop.bin_box = data::parse_box(c.bin_box);
  infer::PredictorSetup setup;
  setup.objects_dir = c.objects;
  setup.threads = c.torch_threads;
  const infer::Predictor predictor(c.model, setup);
  serve::PredictServer server(predictor, c.server);
  const int port = server.bind();
  g_server = &server;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::printf("pprnet serve: %s on http://%s:%d (POST /predict%s, GET /health)\n", c.model.c_str(),
              c.server.host.c_str(), port, c.server.token.empty() ? "" : " with a bearer token");
  std::fflush(stdout);
  server.run();  // returns after SIGTERM/SIGINT once the requests in progress are answered
  g_server = nullptr;
  std::printf("pprnet serve: stopped\n");
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(root, "serve", "Serve a model over HTTP (POST /predict)");
  auto c = std::make_shared<ServeCli>();
  cmd->add_option("--model", c->model, "Model checkpoint")->required();
  cmd->add_option("--port", c->server.port, "TCP port (0: any free port)")
      ->check(CLI::Range(0, 65535))
      ->capture_default_str();
  cmd->add_option("--host", c->server.host,
                  "Listen address (loopback by default; anything else wants --token-file)")
      ->capture_default_str();
  cmd->add_option("--max-body-mb", c->max_body_mb, "Largest request body, MiB (chunked too)")
      ->capture_default_str();
  cmd->add_option("--token-file", c->token_file,
                  "File whose first line is the bearer token POST /predict requires");
  cmd->add_option("--threads", c->server.threads, "Inference workers")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  cmd->add_option("--queue", c->server.queue,
                  "Predict requests that may wait for a worker; more get 503")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  cmd->add_option("--io-threads", c->server.io_threads,
                  "Threads for reading requests and writing replies (besides predictions)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->add_option("--max-connections", c->server.max_connections,
                  "Open connections; more are answered 503 at once")
      ->check(CLI::Range(1, 900))
      ->capture_default_str();
  cmd->add_option("--read-timeout", c->server.read_timeout_s,
                  "Seconds a read of a request body (or a write of a reply) may stall")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  cmd->add_option("--idle-timeout", c->server.idle_timeout_s,
                  "Seconds a connection may take to send its request headers")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  cmd->add_option("--max-image-pixels", c->server.limits.max_image_pixels,
                  "Largest depth image (width x height) a request may declare; more get 413")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 28))
      ->capture_default_str();
  cmd->add_option("--torch-threads", c->torch_threads, "Torch threads (0: default)")
      ->check(CLI::Range(0, 256))
      ->capture_default_str();
  cmd->add_option("--objects", c->objects, "Folder with the class meshes (for --icp)");
  cmd->add_flag("--icp", c->icp, "Refine poses with ICP");
  cmd->add_option("--empty-bin", c->empty_bin,
                  "Depth PNG of the cell's empty bin: the default crop of depth requests");
  cmd->add_option("--bin-box", c->bin_box,
                  "x0,y0,z0,x1,y1,z1 (world, metres): the crop when there is no empty bin");
  cmd->add_option("--empty-bin-margin", c->server.crop.margin,
                  "empty-bin: least margin (m) by which a kept pixel is nearer than the empty bin")
      ->capture_default_str();
  cmd->add_option("--empty-bin-sigmas", c->server.crop.sigmas,
                  "empty-bin: margin = max(least, this x the noise measured on the capture)")
      ->capture_default_str();
  cmd->callback([c] { run_serve(*c); });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
