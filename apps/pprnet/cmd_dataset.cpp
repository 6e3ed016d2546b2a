// pprnet dataset stats — instances per scene and occlusion statistics of a
// dataset, optionally beside another one (pprnet/data/dataset_stats.h).
#include "command.h"
#include "pprnet/data/dataset_stats.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>
#include <string>

namespace {

struct Args {
  std::string dir, compare;
  pprnet::data::DatasetStatsOptions opt;
  bool json = false;
};

void run(const Args& a) {
  namespace data = pprnet::data;
  std::vector<data::DatasetStats> cols{data::dataset_stats(a.dir, a.opt)};
  if (!a.compare.empty()) cols.push_back(data::dataset_stats(a.compare, a.opt));
  if (a.json) {
    nlohmann::json j = {{"min_instances", a.opt.min_instances},
                        {"max_instances", a.opt.max_instances},
                        {"half_visible", a.opt.half_visible},
                        {"hidden_threshold", a.opt.hidden_threshold},
                        {"dataset", data::to_json(cols[0])}};
    if (cols.size() > 1) j["compare"] = data::to_json(cols[1]);
    std::printf("%s\n", j.dump().c_str());
    return;
  }
  std::printf("%s", data::stats_table(cols, a.opt).c_str());
}

void setup(CLI::App& root) {
  auto* ds = pprnet::cli::subcommand(root, "dataset", "Inspect datasets");
  auto* cmd = pprnet::cli::subcommand(
      *ds, "stats",
      "Scenes, instances per scene, shares at least half visible / fully hidden, histogram of "
      "occlusion rates (a dataset folder or a bare folder of gt JSON files)");
  auto a = std::make_shared<Args>();
  cmd->add_option("DIR", a->dir, "Dataset folder (or a folder of gt JSON files)")->required();
  cmd->add_option("--compare", a->compare, "Another dataset or gt folder, shown beside");
  cmd->add_option("--min-instances", a->opt.min_instances, "Only scenes with ≥ K instances");
  cmd->add_option("--max-instances", a->opt.max_instances, "Only scenes with ≤ K instances");
  cmd->add_option("--bins", a->opt.bins, "Histogram bins over [0, 1]")->capture_default_str();
  cmd->add_option("--hidden-threshold", a->opt.hidden_threshold,
                  "Fully hidden: occlusion rate ≥ this")
      ->capture_default_str();
  cmd->add_flag("--json", a->json, "One JSON object");
  cmd->callback([a] { run(*a); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
