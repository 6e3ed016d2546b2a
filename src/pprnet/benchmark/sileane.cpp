#include "pprnet/benchmark/sileane.h"

#include "pprnet/baseline/run_dataset.h"
#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/core/log.h"
#include "pprnet/data/render_gt.h"
#include "pprnet/infer/dataset_predict.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/io/scene_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>

namespace pprnet::benchmark {

namespace fs = std::filesystem;

const std::vector<PublishedFigure>& published_sileane_bunny() {
  static const std::vector<PublishedFigure> figures = {
      {"PPF (Drost et al.)", 0.29, 0.1, "PPR-Net++ (Dong et al.), Table II"},
      {"PPR-Net", 0.82, 0.1, "PPR-Net++ (Dong et al.), Table II"},
      {"PPR-Net + ICP", 0.89, 0.1, "PPR-Net++ (Dong et al.), Table II"},
      {"PPR-Net++", 0.99, 0.1, "PPR-Net++ (Dong et al.), Table II"},
      {"PPR-Net (synthetic IPA bunnies)", 0.931, 0.02, "PPR-Net++ (Dong et al.)"},
  };
  return figures;
}

SileaneInputs sileane_inputs(const std::string& data_dir) {
  SileaneInputs in;
  const fs::path d(data_dir);
  in.gt_dir = (d / "sileane-bunny-sample" / "gt").string();
  in.poseutils = (d / "sileane-bunny-sample" / "poseutils.json").string();
  in.mesh = (d / "meshes" / "SileaneBunny.obj").string();
  in.camera = (d / "sileane-camera_params.txt").string();
  PPRNET_CHECK(fs::is_directory(in.gt_dir),
               "benchmark sileane: {}: no Siléane ground-truth folder (expected {}/"
               "sileane-bunny-sample/gt with the piles' JSON files)",
               in.gt_dir, data_dir);
  for (const auto* f : {&in.poseutils, &in.mesh, &in.camera})
    PPRNET_CHECK(fs::is_regular_file(*f), "benchmark sileane: {} is missing", *f);
  return in;
}

namespace {

std::vector<std::string> gt_files(const std::string& dir) {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  PPRNET_CHECK(!files.empty(), "benchmark sileane: {} holds no .json ground-truth file", dir);
  return files;
}

/// Noise seed of pile `index` under benchmark seed `seed` (distinct per pair).
uint64_t render_seed(uint64_t seed, size_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ULL + index + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::string seed_prefix(uint64_t seed) { return fmt::format("s{}_", seed); }

/// Renders every pile once per seed into `dir` unless a marker says it is
/// already there. Returns the seeds' scene-name prefixes.
std::vector<std::string> render_piles(const SileaneBenchmarkOptions& o, const std::string& dir,
                                      int* piles) {
  const std::vector<std::string> files = gt_files(o.inputs.gt_dir);
  *piles = static_cast<int>(files.size());
  std::vector<std::string> prefixes;
  for (int s = 0; s < o.seeds; ++s) prefixes.push_back(seed_prefix(o.first_seed + s));
  const fs::path marker =
      fs::path(dir) / fmt::format(".complete-{}-{}-{}", files.size(), o.first_seed, o.seeds);
  if (fs::exists(marker)) {
    log::info("benchmark sileane: reusing the renders in {}", dir);
    return prefixes;
  }
  data::RenderGtOptions r;
  data::ObjectSpec bunny = data::ObjectSpec::mesh(o.inputs.mesh);
  bunny.poseutils_file = o.inputs.poseutils;
  r.objects = {bunny};
  r.camera = io::read_camera_params(o.inputs.camera);
  r.out_dir = dir;
  r.backdrop = data::Backdrop::kFloor;
  r.existing = data::ExistingOutput::kOverwrite;
  r.dataset_seed = o.first_seed;  // each scene has its own noise seed (render_seed)
  const Stopwatch t0;
  int done = 0;
  for (int s = 0; s < o.seeds; ++s)
    for (size_t i = 0; i < files.size(); ++i) {
      r.gt_file = files[i];
      r.scene_name = prefixes[s] + fs::path(files[i]).stem().string();
      r.sensor.seed = render_seed(o.first_seed + s, i);
      data::render_gt_scene(r);
      r.existing = data::ExistingOutput::kAppend;
      ++done;
      if (o.progress) {
        const double el =
            t0.s();
        const int total = o.seeds * static_cast<int>(files.size());
        std::fprintf(stderr, "\rrender %d/%d scenes, %.1f scenes/s, ETA %.0f s   ", done, total,
                     done / el, (total - done) * el / done);
      }
    }
  if (o.progress) std::fprintf(stderr, "\n");
  std::ofstream(marker) << "complete\n";
  return prefixes;
}

double mean(const std::vector<double>& v) {
  return v.empty() ? 0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}
double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0;
  const double m = mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / (v.size() - 1));
}

}  // namespace

MethodScore score_results(const std::vector<eval::SceneInput>& scenes, const PoseUtils& pu,
                          double strict_threshold, const std::vector<std::string>& seed_prefixes) {
  PPRNET_CHECK(!scenes.empty(), "benchmark: no scene to score");
  PPRNET_CHECK(strict_threshold > 0, "benchmark: strict threshold {} must be > 0",
               strict_threshold);
  MethodScore m;
  eval::EvalOptions eo;  // Siléane protocol: occlusion ≤ 0.5, no result limit
  m.ap = eval::evaluate(scenes, pu, eo).ap;
  eval::EvalOptions strict = eo;
  strict.distance_threshold = strict_threshold;
  m.ap_strict = eval::evaluate(scenes, pu, strict).ap;
  for (const auto& p : seed_prefixes) {
    std::vector<eval::SceneInput> sub;
    for (const auto& s : scenes)
      if (s.name.rfind(p, 0) == 0) sub.push_back(s);
    if (!sub.empty()) m.ap_per_seed.push_back(eval::evaluate(sub, pu, eo).ap);
  }
  for (const auto& s : scenes) m.detections += static_cast<int64_t>(s.results.size());
  return m;
}

SileaneBenchmarkReport run_sileane_benchmark(const SileaneBenchmarkOptions& opt) {
  PPRNET_CHECK(opt.seeds >= 1 && opt.seeds <= 1000, "benchmark sileane: --seeds {} (1…1000)",
               opt.seeds);
  PPRNET_CHECK(!opt.model.empty(), "benchmark sileane: no model given (--model)");
  PPRNET_CHECK(!opt.out_dir.empty(), "benchmark sileane: no output folder given (--out)");
  PPRNET_CHECK(opt.strict_factor > 0 && opt.strict_factor <= 1,
               "benchmark sileane: strict factor {} must be in (0, 1]", opt.strict_factor);
  std::vector<data::CropSpec> crops = opt.crops;
  if (crops.empty()) {
    crops.resize(2);
    crops[1].kind = cloud::CropKind::None;
  }
  for (const auto& c : crops)
    PPRNET_CHECK(c.kind != cloud::CropKind::OracleSegmentation,
                 "benchmark sileane: the oracle-segmentation crop is an ablation, not a "
                 "benchmark figure (no user has the ground-truth mask)");
  const Stopwatch t0;
  fs::create_directories(opt.out_dir);
  const std::string scenes_dir = (fs::path(opt.out_dir) / "scenes").string();

  SileaneBenchmarkReport rep;
  rep.model = opt.model;
  rep.score = cluster::to_string(opt.predict.score);
  rep.network_passes = opt.predict.network_passes;
  rep.seeds = opt.seeds;
  rep.input_occlusion = opt.input_occlusion;
  const std::vector<std::string> prefixes = render_piles(opt, scenes_dir, &rep.piles);
  const PoseUtils pu = io::read_poseutils(opt.inputs.poseutils);
  rep.threshold = pu.distance_threshold;
  // The poseutils' threshold is 0.1 × diameter.
  rep.strict_threshold = pu.distance_threshold * opt.strict_factor / 0.1;

  infer::PredictorSetup setup;
  setup.objects_dir = scenes_dir;  // the bunny mesh for ICP (objects/ of the renders)
  setup.threads = opt.threads;
  const infer::Predictor predictor(opt.model, setup);
  PPRNET_CHECK(predictor.classes().size() == 1,
               "benchmark sileane: {} has {} classes; the bunny benchmark needs a one-class model",
               opt.model, predictor.classes().size());

  const std::string gt_dir = (fs::path(scenes_dir) / "gt").string();
  auto add_row = [&](const std::string& method, const std::string& crop, const std::string& dir,
                     double ms) {
    auto scenes = eval::load_scenes(gt_dir, dir);
    if (opt.input_occlusion)
      for (auto& sc : scenes) {  // "s<SEED>_<pile>" → the pile's own gt file, same poses
        const std::string pile = sc.name.substr(sc.name.find('_') + 1);
        auto original =
            io::read_ground_truth((fs::path(opt.inputs.gt_dir) / (pile + ".json")).string());
        PPRNET_CHECK(original.size() == sc.gt.size(),
                     "benchmark sileane: {} has {} instances, its render {}", pile, original.size(),
                     sc.gt.size());
        sc.gt = std::move(original);
      }
    MethodScore m = score_results(scenes, pu, rep.strict_threshold, prefixes);
    m.method = method;
    m.crop = crop;
    m.ms_per_scene = ms;
    m.results_dir = dir;
    if (rep.scenes == 0) {
      rep.scenes = static_cast<int>(scenes.size());
      for (const auto& s : scenes)
        for (const auto& g : s.gt) rep.to_find += g.occlusion_rate <= 0.5;
    }
    log::info("benchmark sileane: {} ({} crop): AP {:.3f}, strict {:.3f}", method, crop, m.ap,
              m.ap_strict);
    rep.rows.push_back(std::move(m));
  };

  for (const auto& crop : crops) {
    const std::string cname = cloud::to_string(crop.kind);
    for (int with_icp = 0; with_icp <= (opt.icp ? 1 : 0); ++with_icp) {
      infer::DatasetPredictOptions d;
      d.dataset_dir = scenes_dir;
      d.out_dir =
          (fs::path(opt.out_dir) / fmt::format("pprnet-{}{}", cname, with_icp ? "-icp" : ""))
              .string();
      fs::remove_all(d.out_dir);
      d.predict = opt.predict;
      d.predict.icp = with_icp == 1;
      d.crop = crop;
      d.progress = opt.progress;
      const auto r = infer::predict_dataset(predictor, d);
      add_row(with_icp ? "pprnet + ICP" : "pprnet", cname, d.out_dir, r.mean.end_to_end_ms);
    }
  }
  if (opt.ppf) {
    for (int with_icp = 0; with_icp <= 1; ++with_icp) {
      baseline::PpfRunOptions p;
      p.dataset_dir = scenes_dir;
      p.out_dir = (fs::path(opt.out_dir) / (with_icp ? "ppf-icp" : "ppf")).string();
      fs::remove_all(p.out_dir);
      p.ppf.icp = with_icp == 1;
      p.crop = crops.front();
      p.progress = opt.progress;
      const auto r = baseline::run_ppf_on_dataset(p);
      add_row(with_icp ? "PPF + ICP" : "PPF", cloud::to_string(p.crop.kind), p.out_dir,
              r.scenes > 0 ? 1000.0 * r.detect_s / r.scenes : 0);
    }
  }
  rep.wall_s = t0.s();

  // report.json and table.md next to the results.
  const auto write = [&](const std::string& name, const std::string& text) {
    const fs::path p = fs::path(opt.out_dir) / name;
    const fs::path tmp = p.string() + ".tmp";
    {
      std::ofstream f(tmp);
      f << text;
      PPRNET_CHECK(f.good(), "benchmark sileane: cannot write {}", tmp.string());
    }
    fs::rename(tmp, p);
  };
  write("report.json", to_json(rep).dump(2) + "\n");
  write("table.md", format_table(rep));
  return rep;
}

std::string format_table(const SileaneBenchmarkReport& r) {
  std::string s = fmt::format(
      "Siléane bunny piles: {} piles x {} noise seeds = {} scenes, {} instances to find "
      "(occlusion <= 0.5, {}); threshold {:.1f} mm (0.1 x diameter), strict {:.1f} mm\n"
      "model: {}, {} network pass(es), detections scored by {}\n\n",
      r.piles, r.seeds, r.scenes, r.to_find,
      r.input_occlusion ? "the gt files' own occlusion rates" : "occlusion rates of our renders",
      r.threshold * 1000, r.strict_threshold * 1000, r.model, r.network_passes, r.score);
  s += fmt::format(
      "| method | crop | AP (0.1 d) | per seed (mean ± sd) | AP ({:.2g} d) | ms / scene |\n",
      r.threshold > 0 ? 0.1 * r.strict_threshold / r.threshold : 0.0);
  s += "|---|---|---|---|---|---|\n";
  for (const auto& m : r.rows)
    s += fmt::format("| {} (ours) | {} | **{:.3f}** | {:.3f} ± {:.3f} | {:.3f} | {:.0f} |\n",
                     m.method, m.crop, m.ap, mean(m.ap_per_seed), stddev(m.ap_per_seed),
                     m.ap_strict, m.ms_per_scene);
  for (const auto& p : published_sileane_bunny())
    s += fmt::format("| {} (published) | their renders | {} | | {} | |\n", p.method,
                     p.threshold_factor == 0.1 ? fmt::format("{:.2f}", p.ap) : std::string("—"),
                     p.threshold_factor == 0.1 ? std::string("") : fmt::format("{:.3f}", p.ap));
  s += "\nPublished figures: " + published_sileane_bunny().front().source +
       " (bunny AP on Siléane's own depth renders; the 0.02 d figure is on synthetic IPA "
       "bunnies). Ours: pprnet's structured-light re-render of Siléane's poses, the same "
       "protocol.\n";
  return s;
}

nlohmann::json to_json(const SileaneBenchmarkReport& r) {
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& m : r.rows)
    rows.push_back({{"method", m.method},
                    {"crop", m.crop},
                    {"ap", m.ap},
                    {"ap_strict", m.ap_strict},
                    {"ap_per_seed", m.ap_per_seed},
                    {"ap_seed_mean", mean(m.ap_per_seed)},
                    {"ap_seed_sd", stddev(m.ap_per_seed)},
                    {"ms_per_scene", m.ms_per_scene},
                    {"detections", m.detections},
                    {"results", m.results_dir}});
  nlohmann::json pub = nlohmann::json::array();
  for (const auto& p : published_sileane_bunny())
    pub.push_back({{"method", p.method},
                   {"ap", p.ap},
                   {"threshold_factor", p.threshold_factor},
                   {"source", p.source}});
  return {{"model", r.model},
          {"score", r.score},
          {"network_passes", r.network_passes},
          {"piles", r.piles},
          {"seeds", r.seeds},
          {"scenes", r.scenes},
          {"to_find", r.to_find},
          {"threshold_m", r.threshold},
          {"strict_threshold_m", r.strict_threshold},
          {"protocol", "Siléane: occlusion <= 0.5, no result limit"},
          {"occlusion_rates", r.input_occlusion ? "input gt files" : "recomputed by the render"},
          {"rows", rows},
          {"published", pub},
          {"wall_s", r.wall_s}};
}

}  // namespace pprnet::benchmark
