// pprnet runs — training runs side by side: `plot` draws one metric of
// several run folders (their metrics.jsonl, written by `pprnet train`) into
// one PNG, one line per run: how an ablation's variants learned.
//
//   pprnet runs plot work/rot/euler work/rot/6d work/rot/quat --out cmp.png
//   pprnet runs plot A B --metric rotation --label "Euler" --label "6D" --out r.png
//
// Metrics: val_loss and train_loss (the epoch lines), or a term of the step
// lines (loss, translation, rotation, visibility, semantic), averaged over
// each epoch's steps. x is the training step.
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/draw/curve_plot.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct PlotOptions {
  std::vector<std::string> runs, labels;
  std::string metric = "val_loss", out, title;
  bool linear = false;
};

/// One run's series of `metric` against step (see the file comment).
pprnet::draw::CurveSeries read_series(const std::string& run, const std::string& metric) {
  const fs::path file = fs::path(run) / "metrics.jsonl";
  std::ifstream in(file);
  PPRNET_CHECK(in.good(), "{}: no metrics.jsonl (is {} a `pprnet train` run folder?)",
               file.string(), run);
  const bool per_epoch = metric == "val_loss" || metric == "train_loss";
  pprnet::draw::CurveSeries s;
  struct Epoch {
    double sum = 0, last_step = 0;
    int count = 0;
  };
  std::map<int64_t, Epoch> epochs;  // the step lines' values, by epoch
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    json j;
    try {
      j = json::parse(line);
    } catch (const json::exception& e) {
      pprnet::fail("{}:{}: not a JSON line ({})", file.string(), n, e.what());
    }
    PPRNET_CHECK(j.is_object(), "{}:{}: not a JSON object", file.string(), n);
    const std::string kind = j.value("kind", "");
    if (!j.contains(metric) || !j[metric].is_number()) continue;
    const double v = j[metric].get<double>(), step = j.value("step", 0.0);
    if (per_epoch && kind == "epoch") {
      s.x.push_back(step);
      s.y.push_back(v);
    } else if (!per_epoch && kind == "step") {
      Epoch& e = epochs[j.value("epoch", int64_t{0})];
      e.sum += v;
      e.count += 1;
      e.last_step = std::max(e.last_step, step);
    }
  }
  for (const auto& [_, e] : epochs) {
    s.x.push_back(e.last_step);
    s.y.push_back(e.sum / e.count);
  }
  PPRNET_CHECK(!s.x.empty(),
               "{}: no \"{}\" values (val_loss and train_loss are in the epoch lines — "
               "val_loss only with --val —, loss, translation, rotation, visibility and "
               "semantic in the step lines)",
               file.string(), metric);
  return s;
}

void plot(const PlotOptions& o) {
  PPRNET_CHECK(o.labels.empty() || o.labels.size() == o.runs.size(),
               "runs plot: {} --label for {} runs (give none or one per run)", o.labels.size(),
               o.runs.size());
  static const std::array<std::array<uint8_t, 3>, 6> colours{
      {{30, 90, 200}, {220, 60, 30}, {40, 160, 60}, {150, 60, 180}, {230, 150, 20}, {0, 0, 0}}};
  std::vector<pprnet::draw::CurveSeries> series;
  for (size_t i = 0; i < o.runs.size(); ++i) {
    auto s = read_series(o.runs[i], o.metric);
    s.label = o.labels.empty() ? fs::path(o.runs[i]).filename().string() : o.labels[i];
    if (s.label.empty()) s.label = o.runs[i];  // a path ending in '/'
    s.colour = colours[i % colours.size()];
    series.push_back(std::move(s));
  }
  pprnet::draw::CurveAxes axes;
  axes.log_y = !o.linear;
  pprnet::draw::write_curve_png(o.out, series, o.title.empty() ? o.metric : o.title, axes);
  std::printf("%s: %s of %zu runs\n", o.out.c_str(), o.metric.c_str(), o.runs.size());
  for (const auto& s : series)
    std::printf("  %s: %zu points, last %.4g at step %.0f\n", s.label.c_str(), s.y.size(),
                s.y.back(), s.x.back());
}

void setup(CLI::App& root) {
  auto* runs = pprnet::cli::subcommand(root, "runs", "Training runs side by side");
  auto* p = pprnet::cli::subcommand(*runs, "plot", "One metric of several runs in one PNG");
  auto o = std::make_shared<PlotOptions>();
  p->add_option("RUN", o->runs, "Run folders (pprnet train --out)")->required();
  p->add_option("--out", o->out, "PNG to write")->required();
  p->add_option("--metric", o->metric,
                "val_loss | train_loss | loss | translation | rotation | visibility | semantic")
      ->capture_default_str();
  p->add_option("--label", o->labels, "Legend label, one per run (default: the folder name)");
  p->add_option("--title", o->title, "Title (default: the metric)");
  p->add_flag("--linear", o->linear, "Linear y axis (default logarithmic)");
  p->callback([o] { plot(*o); });
  runs->require_subcommand(1);
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
