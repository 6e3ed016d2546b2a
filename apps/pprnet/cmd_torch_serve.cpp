// pprnet serve — PPR-Net as an HTTP service (pprnet/serve/server.h).
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/png_io.h"
#include "pprnet/serve/server.h"

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>

namespace {

struct ServeCli {
  std::string model, objects, empty_bin, bin_box;
  pprnet::serve::ServerOptions server;
  double max_body_mb = 32;
  bool icp = false;
  int torch_threads = 0;
};

pprnet::serve::PredictServer* g_server = nullptr;
void on_signal(int) {
  if (g_server) g_server->stop();
}

void run_serve(ServeCli& c) {
  using namespace pprnet;
  PPRNET_CHECK(c.max_body_mb > 0, "--max-body-mb must be > 0");
  c.server.max_body_bytes = static_cast<size_t>(c.max_body_mb * 1024 * 1024);
  c.server.predict.icp = c.icp;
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
  std::printf("pprnet serve: %s on http://%s:%d (POST /predict, GET /health)\n", c.model.c_str(),
              c.server.host.c_str(), port);
  std::fflush(stdout);
  server.run();
  g_server = nullptr;
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(root, "serve", "Serve a model over HTTP (POST /predict)");
  auto c = std::make_shared<ServeCli>();
  cmd->add_option("--model", c->model, "Model checkpoint")->required();
  cmd->add_option("--port", c->server.port, "TCP port (0: any free port)")->capture_default_str();
  cmd->add_option("--host", c->server.host, "Listen address")->capture_default_str();
  cmd->add_option("--max-body-mb", c->max_body_mb, "Largest request body, MiB")
      ->capture_default_str();
  cmd->add_option("--threads", c->server.threads, "Worker threads")->capture_default_str();
  cmd->add_option("--torch-threads", c->torch_threads, "Torch threads (0: default)")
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
