// pprnet eval — Siléane / Brégier evaluation of pose-estimation results
// (see docs/evaluation.md). Thin: parses options, calls pprnet_eval, prints.
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/eval/breakdown.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/interval.h"
#include "pprnet/eval/pr_plot.h"
#include "pprnet/eval/report.h"
#include "pprnet/io/poseutils_io.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>

namespace {

struct EvalCliOptions {
  std::string gt_dir;
  std::string results_dir;
  std::vector<std::string> poseutils;  ///< FILE, or CLASS=FILE (repeated)
  pprnet::eval::EvalOptions eval;
  bool json = false;
  bool curve_in_json = false;
  bool all_scenes = false;
  bool skip_missing = false;
  bool breakdown = false;
  std::string plot;
  std::string against;  ///< another results folder on the same scenes (paired comparison)
};

/// --breakdown: where the AP is lost, at the best-F1 threshold and with
/// every result positive (eval/breakdown.h).
nlohmann::json add_breakdown(const std::vector<pprnet::eval::SceneInput>& scenes,
                             const pprnet::PoseUtils& pu, const pprnet::eval::EvalOptions& o,
                             double f1_threshold, const std::string& label, std::string& text) {
  using namespace pprnet::eval;
  const ErrorBreakdown at_f1 = error_breakdown(scenes, pu, o, f1_threshold);
  const ErrorBreakdown all = error_breakdown(scenes, pu, o);
  text += format_breakdown(at_f1, fmt::format("Where the AP is lost{}, at the best-F1 threshold:", label));
  text += format_breakdown(all, fmt::format("Where the AP is lost{}, every result:", label));
  return {{"at_best_f1", to_json(at_f1)}, {"every_result", to_json(all)}};
}

/// The AP by scene size (eval/interval.h, ap_by_scene_size): one line when
/// the scenes span two bins or more; the JSON always.
nlohmann::json add_by_size(const std::vector<pprnet::eval::SizeBin>& bins, const std::string& what,
                           std::string& text) {
  nlohmann::json out = nlohmann::json::array();
  std::string line = fmt::format("  {} by scene size (instances):", what);
  for (const auto& b : bins) {
    out.push_back({{"min_instances", b.lo}, {"max_instances", b.hi}, {"scenes", b.scenes},
                   {"ap", b.ap}});
    line += fmt::format(" {}–{} {:.3f} ({})", b.lo, b.hi, b.ap, b.scenes);
  }
  if (bins.size() >= 2) text += line + "\n";
  return out;
}

/// The AP's spread over the data set's piles (eval/interval.h): JSON and text.
nlohmann::json add_interval(const pprnet::eval::ApInterval& iv, const std::string& what,
                            std::string& text) {
  nlohmann::json units = nlohmann::json::array();
  for (size_t u = 0; u < iv.unit_names.size(); ++u)
    units.push_back({{"name", iv.unit_names[u]}, {"scenes", iv.unit_scenes[u]},
                     {"ap", iv.unit_ap[u]}});
  if (iv.units < 2) {
    text += fmt::format(
        "{} {:.4f} from one pile ({}): no interval — one pile cannot say how piles vary; "
        "evaluate on several drop cycles (generate --scenes > --max-instances)\n",
        what, iv.ap, iv.unit_names.empty() ? "" : iv.unit_names[0]);
  } else {
    text += fmt::format("{} {:.4f}, {:.0f} % interval {:.4f} to {:.4f} (standard error {:.4f}) "
                        "over {} piles (bootstrap of drop cycles, {} draws)\n",
                        what, iv.ap, 100 * iv.level, iv.low, iv.high, iv.std_error, iv.units,
                        iv.replicates);
    const size_t shown = std::min<size_t>(iv.unit_names.size(), 20);
    std::string line = "  AP of each pile alone:";
    for (size_t u = 0; u < shown; ++u)
      line += fmt::format(" {} {:.3f}", iv.unit_names[u], iv.unit_ap[u]);
    if (shown < iv.unit_names.size())
      line += fmt::format(" … ({} more)", iv.unit_names.size() - shown);
    text += line + "\n";
  }
  return {{"statistic", what},
          {"ap", iv.ap},
          {"low", iv.low},
          {"high", iv.high},
          {"std_error", iv.std_error},
          {"level", iv.level},
          {"replicates", iv.replicates},
          {"units", units}};
}

/// --against: this results folder (A) against another (B) on the same
/// scenes, by the paired bootstrap of piles (eval/interval.h, ap_difference).
nlohmann::json add_difference(const std::vector<pprnet::eval::ApDifference>& ds,
                              const std::string& what, const std::string& against,
                              std::string& text) {
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& d : ds)
    rows.push_back({{"min_instances", d.lo}, {"max_instances", d.hi}, {"scenes", d.scenes},
                    {"units", d.units}, {"a", d.a}, {"b", d.b}, {"diff", d.diff},
                    {"low", d.low}, {"high", d.high}, {"std_error", d.std_error},
                    {"share_a_better", d.share_a_better}, {"replicates", d.replicates},
                    {"level", d.level}});
  const auto& all = ds.front();
  text += fmt::format("Against {}: {} {:.4f} vs {:.4f}, difference {:+.4f}", against, what, all.a,
                      all.b, all.diff);
  if (all.replicates > 0)
    text += fmt::format(", {:.0f} % interval {:+.4f} to {:+.4f} (standard error {:.4f}) over {} "
                        "piles (paired bootstrap, {} draws of piles, both scored on each; these "
                        "results higher in {:.0f} % of them)\n",
                        100 * all.level, all.low, all.high, all.std_error, all.units,
                        all.replicates, 100 * all.share_a_better);
  else
    text += " (one pile: no interval)\n";
  if (ds.size() > 1) {
    std::string line = "  difference by scene size (instances):";
    for (size_t k = 1; k < ds.size(); ++k) {
      const auto& d = ds[k];
      // A difference that rounds to 0 prints as +0.000, not −0.000.
      auto f = [](double x) { return fmt::format("{:+.3f}", std::abs(x) < 5e-4 ? 0.0 : x); };
      line += fmt::format(" {}–{} {}", d.lo, d.hi, f(d.diff));
      if (d.replicates > 0) line += fmt::format(" ({} to {})", f(d.low), f(d.high));
    }
    text += line + "\n";
  }
  return {{"results", against}, {"statistic", what}, {"by_size", rows}};
}

void run_eval(const EvalCliOptions& o) {
  using namespace pprnet;
  // --poseutils: one FILE (single class, class fields ignored) or CLASS=FILE pairs.
  std::map<int, PoseUtils> per_class;
  PoseUtils single;
  bool multi = false;
  for (const auto& spec : o.poseutils) {
    // CLASS=FILE when the part before '=' is an integer; otherwise a path.
    const auto eq = spec.find('=');
    int id = 0;
    bool is_pair = false;
    if (eq != std::string::npos && eq > 0) {
      const std::string cls = spec.substr(0, eq);
      try {
        size_t used = 0;
        id = std::stoi(cls, &used);
        is_pair = used == cls.size();
      } catch (const std::exception&) {
        is_pair = false;
      }
    }
    if (!is_pair) {
      PPRNET_CHECK(o.poseutils.size() == 1,
                   "--poseutils {}: with several --poseutils, each must be CLASS=FILE (CLASS an "
                   "integer)",
                   spec);
      single = io::read_poseutils(spec);
      continue;
    }
    multi = true;
    PPRNET_CHECK(!per_class.count(id), "--poseutils: class {} given twice", id);
    per_class[id] = io::read_poseutils(spec.substr(eq + 1));
  }

  const Stopwatch t_load;
  const auto scenes = eval::load_scenes(
      o.gt_dir, o.results_dir,
      o.skip_missing ? eval::MissingResults::Skip : eval::MissingResults::EmptyScene);
  std::vector<pprnet::eval::SceneInput> other;
  if (!o.against.empty())
    other = eval::load_scenes(
        o.gt_dir, o.against,
        o.skip_missing ? eval::MissingResults::Skip : eval::MissingResults::EmptyScene);
  const double load_s = t_load.s();

  const Stopwatch t_eval;
  nlohmann::json j;
  std::string text;
  std::vector<eval::PrSeries> series;
  std::string title;
  const int rows = o.all_scenes ? -1 : 40;
  if (multi) {
    const auto r = eval::evaluate_multiclass(scenes, per_class, o.eval);
    j = eval::to_json(r, o.curve_in_json);
    text = eval::format_report(r, rows);
    for (const auto& [c, e] : r.per_class) {
      series.push_back({fmt::format("class {} (AP {:.3f})", c, e.ap), e.mean_curve});
      if (o.breakdown)
        j["classes"][std::to_string(c)]["breakdown"] =
            add_breakdown(eval::scenes_of_class(scenes, c), per_class.at(c), o.eval,
                          e.f1_score_threshold, fmt::format(" (class {})", c), text);
    }
    j["ap_interval"] = add_interval(eval::ap_interval(r), "Mean per-class AP", text);
    j["ap_by_size"] = add_by_size(eval::ap_by_scene_size(r), "Mean per-class AP", text);
    if (!o.against.empty())
      j["against"] = add_difference(
          eval::ap_difference(r, eval::evaluate_multiclass(other, per_class, o.eval)),
          "mean per-class AP", o.against, text);
    title = fmt::format("Mean precision-recall curves, mean AP = {:.4f}", r.ap);
  } else {
    const auto r = eval::evaluate(scenes, single, o.eval);
    j = eval::to_json(r, o.curve_in_json);
    text = eval::format_report(r, rows);
    if (o.breakdown)
      j["breakdown"] = add_breakdown(scenes, single, o.eval, r.f1_score_threshold, "", text);
    j["ap_interval"] = add_interval(eval::ap_interval(r), "AP", text);
    j["ap_by_size"] = add_by_size(eval::ap_by_scene_size(r), "AP", text);
    if (!o.against.empty())
      j["against"] = add_difference(eval::ap_difference(r, eval::evaluate(other, single, o.eval)),
                                    "AP", o.against, text);
    series.push_back({"mean", r.mean_curve});
    title = fmt::format("Mean precision-recall curve, AP = {:.4f}", r.ap);
  }
  const double eval_s = t_eval.s();

  if (!o.plot.empty()) {
    eval::PrPlotOptions po;
    po.title = title;
    eval::write_pr_curve_svg(o.plot, series, po);
  }
  if (o.json) {
    j["timing_s"] = {{"load", load_s}, {"evaluate", eval_s}};
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("%s", text.c_str());
    std::printf("Evaluated %zu scenes in %.3f s (loading files %.3f s)\n", scenes.size(), eval_s,
                load_s);
    if (!o.plot.empty()) std::printf("PR curve written to %s\n", o.plot.c_str());
  }
  spdlog::debug("eval: load {:.3f} s, evaluate {:.3f} s", load_s, eval_s);
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(
      root, "eval",
      "Evaluate pose-estimation results against ground truth (Siléane protocol: AP, MAP, F1, "
      "R99, R50)");
  auto o = std::make_shared<EvalCliOptions>();
  cmd->add_option("--gt", o->gt_dir, "Ground-truth folder (one SCENE.json per scene)")->required();
  cmd->add_option("--results", o->results_dir,
                  "Results folder (SCENE.json, same names as the ground truth)")
      ->required();
  cmd->add_option("--poseutils", o->poseutils,
                  "poseutils.json of the object; for several classes repeat as CLASS=FILE "
                  "(instances and results then need a \"class\" field)")
      ->required();
  cmd->add_option("--max-occlusion", o->eval.max_occlusion,
                  "Instances with a larger occlusion rate are not to be found")
      ->capture_default_str();
  cmd->add_option("--max-results", o->eval.max_results,
                  "Keep only the N best-scored results per scene (-1: no limit)")
      ->capture_default_str();
  cmd->add_option("--distance-threshold", o->eval.distance_threshold,
                  "Metres; overrides the poseutils' distance_threshold (<= 0: keep it)")
      ->capture_default_str();
  cmd->add_option("--threads", o->eval.num_threads, "Threads (0: all cores)")
      ->check(pprnet::cli::thread_count())
      ->capture_default_str();
  cmd->add_flag("--skip-missing-results", o->skip_missing,
                "Leave out ground-truth files without a results file (the official tool's "
                "behaviour) instead of counting them as scenes with no results");
  cmd->add_flag("--breakdown", o->breakdown,
                "Also say where the AP is lost: false positives (orientation, duplicate, "
                "position, background) and missed parts by cause, at the best-F1 threshold "
                "and with every result (a diagnostic, docs/evaluation.md)");
  cmd->add_option("--against", o->against,
                  "Another results folder on the same ground truth (another model or setting): "
                  "also print --results minus it, overall and by scene size, with a paired "
                  "bootstrap interval over the piles")
      ->check(CLI::ExistingDirectory);
  cmd->add_flag("--json", o->json, "Print one JSON object instead of the table");
  cmd->add_flag("--curve", o->curve_in_json, "With --json: include the mean PR curve");
  cmd->add_flag("--all-scenes", o->all_scenes, "List every scene in the table (default: 40)");
  cmd->add_option("--plot", o->plot, "Write the mean precision-recall curve as an SVG image");
  cmd->callback([o] { run_eval(*o); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
