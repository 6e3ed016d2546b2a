#include "pprnet/data/dataset_stats.h"

#include "pprnet/core/error.h"
#include "pprnet/io/scene_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

namespace pprnet::data {

namespace fs = std::filesystem;

namespace {
// The gt files of `dir`: DIR/gt/*.json when DIR/gt is a folder, else DIR/*.json.
// Temporary files (".NAME.json.tmp", leading '.') are not gt files.
std::vector<fs::path> gt_files(const std::string& dir) {
  std::error_code ec;
  PPRNET_CHECK(fs::is_directory(dir, ec), "dataset stats: {} is not a folder", dir);
  fs::path folder = fs::path(dir) / "gt";
  if (!fs::is_directory(folder, ec)) folder = dir;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && e.path().extension() == ".json" && name[0] != '.' &&
        name != "dataset.json")
      files.push_back(e.path());
  }
  PPRNET_CHECK(!ec, "dataset stats: cannot list {} ({})", folder.string(), ec.message());
  PPRNET_CHECK(!files.empty(), "dataset stats: {} holds no gt file (*.json)", folder.string());
  std::sort(files.begin(), files.end());
  return files;
}
}  // namespace

DatasetStats dataset_stats(const std::string& dir, const DatasetStatsOptions& opt) {
  PPRNET_CHECK(opt.bins >= 1, "dataset stats: bins = {} must be ≥ 1", opt.bins);
  PPRNET_CHECK(opt.min_instances <= opt.max_instances,
               "dataset stats: --min-instances {} > --max-instances {}", opt.min_instances,
               opt.max_instances);
  DatasetStats s;
  s.source = dir;
  s.histogram.assign(opt.bins, 0);
  s.min_per_scene = std::numeric_limits<int>::max();
  int64_t half = 0, hidden = 0;
  double sum = 0;
  for (const auto& f : gt_files(dir)) {
    ++s.files;
    // read_ground_truth throws naming the file on a malformed one.
    const std::vector<GtInstance> gt = io::read_ground_truth(f.string());
    const int n = static_cast<int>(gt.size());
    if (n < opt.min_instances || n > opt.max_instances) continue;
    ++s.scenes;
    s.instances += n;
    s.min_per_scene = std::min(s.min_per_scene, n);
    s.max_per_scene = std::max(s.max_per_scene, n);
    for (const auto& g : gt) {
      const double r = g.occlusion_rate;
      PPRNET_CHECK(std::isfinite(r) && r >= -1e-9 && r <= 1 + 1e-9,
                   "{}: occlusion_rate {} is not in [0, 1]", f.string(), r);
      half += r <= opt.half_visible;
      hidden += r >= opt.hidden_threshold;
      sum += r;
      const int b = std::clamp(static_cast<int>(std::floor(r * opt.bins)), 0, opt.bins - 1);
      ++s.histogram[b];
    }
  }
  if (s.scenes == 0) s.min_per_scene = 0;
  if (s.scenes > 0) s.mean_per_scene = static_cast<double>(s.instances) / s.scenes;
  if (s.instances > 0) {
    s.share_half_visible = static_cast<double>(half) / s.instances;
    s.share_hidden = static_cast<double>(hidden) / s.instances;
    s.mean_occlusion = sum / s.instances;
  }
  return s;
}

nlohmann::json to_json(const DatasetStats& s) {
  return {{"source", s.source},
          {"files", s.files},
          {"scenes", s.scenes},
          {"instances", s.instances},
          {"instances_per_scene",
           {{"min", s.min_per_scene}, {"mean", s.mean_per_scene}, {"max", s.max_per_scene}}},
          {"share_half_visible", s.share_half_visible},
          {"share_hidden", s.share_hidden},
          {"mean_occlusion", s.mean_occlusion},
          {"histogram", s.histogram}};
}

std::string stats_table(const std::vector<DatasetStats>& cols, const DatasetStatsOptions& opt) {
  std::string out;
  const auto row = [&](const std::string& label, const auto& cell) {
    out += fmt::format("{:<28}", label);
    for (const auto& c : cols) out += fmt::format(" {:>22}", cell(c));
    out += "\n";
  };
  row("", [](const DatasetStats& c) {
    const std::string p = fs::path(c.source).lexically_normal().string();
    return p.size() > 22 ? "…" + p.substr(p.size() - 21) : p;
  });
  row("gt files", [](const DatasetStats& c) { return std::to_string(c.files); });
  row(fmt::format(
          "scenes ({}…{} instances)", opt.min_instances,
          opt.max_instances == (1 << 30) ? std::string("") : std::to_string(opt.max_instances)),
      [](const DatasetStats& c) { return std::to_string(c.scenes); });
  row("instances", [](const DatasetStats& c) { return std::to_string(c.instances); });
  row("per scene min/mean/max", [](const DatasetStats& c) {
    return fmt::format("{}/{:.1f}/{}", c.min_per_scene, c.mean_per_scene, c.max_per_scene);
  });
  row(fmt::format("occlusion ≤ {}", opt.half_visible),
      [](const DatasetStats& c) { return fmt::format("{:.1f} %", 100 * c.share_half_visible); });
  row(fmt::format("hidden (≥ {})", opt.hidden_threshold),
      [](const DatasetStats& c) { return fmt::format("{:.1f} %", 100 * c.share_hidden); });
  row("mean occlusion",
      [](const DatasetStats& c) { return fmt::format("{:.3f}", c.mean_occlusion); });
  for (int b = 0; b < opt.bins; ++b)
    row(fmt::format("  [{:.2f}, {:.2f}{}", double(b) / opt.bins, double(b + 1) / opt.bins,
                    b + 1 == opt.bins ? "]" : ")"),
        [&](const DatasetStats& c) {
          const double share = c.instances ? double(c.histogram[b]) / c.instances : 0;
          return fmt::format("{} ({:.1f} %)", c.histogram[b], 100 * share);
        });
  return out;
}

}  // namespace pprnet::data
