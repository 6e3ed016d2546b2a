// pprnet model — model files: `info` (what a checkpoint holds) and
// `export` (the network without the optimiser state, to ship or deploy).
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/model/checkpoint.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json describe(const std::string& path) {
  const pprnet::model::LoadedModel m = pprnet::model::load_model(path);
  int64_t params = 0;
  for (const auto& p : m.net->parameters()) params += p.numel();
  json classes = json::array();
  if (m.meta.is_object() && m.meta.contains("classes") && m.meta["classes"].is_array())
    for (const auto& c : m.meta["classes"])
      classes.push_back(c.is_object() && c.contains("name") ? c["name"] : c);
  return {{"file", path},
          {"bytes", static_cast<int64_t>(fs::file_size(path))},
          {"config", pprnet::model::to_json(m.net->config())},
          {"parameters", params},
          {"step", m.step},
          {"optimizer", m.has_optimizer},
          {"classes", classes}};
}

void setup(CLI::App& root) {
  auto* model = pprnet::cli::subcommand(root, "model", "Model files: inspect, export");

  auto* info = pprnet::cli::subcommand(
      *model, "info", "What a checkpoint holds: network config, classes, step, optimiser state");
  auto path = std::make_shared<std::string>();
  auto as_json = std::make_shared<bool>(false);
  info->add_option("MODEL", *path, "Checkpoint (.ckpt)")->required();
  info->add_flag("--json", *as_json, "Print JSON");
  info->callback([path, as_json] {
    const json d = describe(*path);
    if (*as_json) {
      std::printf("%s\n", d.dump(2).c_str());
      return;
    }
    std::string names;
    for (const auto& c : d["classes"]) names += (names.empty() ? "" : ", ") + c.dump();
    const bool confidence = d["config"].contains("confidence_head") &&
                            !d["config"]["confidence_head"].empty();
    // A point-features network reads more than xyz: say what, and how the
    // normals are estimated (their neighbour count), so a user knows.
    std::string features;
    const std::string pf = d["config"].value("point_features", std::string());
    if (!pf.empty()) {
      features = ", point features " + pf;
      if (pf == "normals" && d["config"].contains("normal_neighbours"))
        features += " (" + std::to_string(d["config"]["normal_neighbours"].get<int64_t>()) +
                    " neighbours)";
    }
    std::printf("%s: %.1f MB, preset %s, rotation output %s%s%s, %lld points, %lld parameters, "
                "step %lld, %s\n"
                "classes (%zu): %s\n",
                path->c_str(), d["bytes"].get<double>() / 1e6,
                d["config"].value("preset", std::string("?")).c_str(),
                d["config"].value("rotation_output", std::string("euler")).c_str(),
                confidence ? ", confidence head" : "", features.c_str(),
                static_cast<long long>(d["config"].value("npoints", 0)),
                static_cast<long long>(d["parameters"].get<int64_t>()),
                static_cast<long long>(d["step"].get<int64_t>()),
                d["optimizer"].get<bool>() ? "with optimiser state (resumable)"
                                           : "weights only (not resumable)",
                d["classes"].size(), names.c_str());
  });

  auto* exp = pprnet::cli::subcommand(
      *model, "export",
      "Writes a checkpoint's network without its optimiser state (about a third of the size): "
      "the file to ship or deploy; it predicts and starts trainings (--init-from) but cannot "
      "--resume one");
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto force = std::make_shared<bool>(false);
  exp->add_option("MODEL", *in, "Checkpoint to export")->required();
  exp->add_option("--out", *out, "Output file")->required();
  exp->add_flag("--force", *force, "Overwrite an existing output file");
  exp->callback([in, out, force] {
    PPRNET_CHECK(*force || !fs::exists(*out) || fs::equivalent(*in, *out),
                 "{} exists (--force overwrites it)", *out);
    const auto before = fs::exists(*in) ? fs::file_size(*in) : 0;
    pprnet::model::export_weights(*in, *out);
    std::printf("%s → %s: %.1f MB → %.1f MB (weights only)\n", in->c_str(), out->c_str(),
                static_cast<double>(before) / 1e6, static_cast<double>(fs::file_size(*out)) / 1e6);
  });
}

}  // namespace

PPRNET_REGISTER_COMMAND(setup);
