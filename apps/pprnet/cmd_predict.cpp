// pprnet predict — PPR-Net inference on one scene (depth PNG + camera, or a
// point cloud file) or on every scene of a dataset (docs/predict.md).
// Thin: options → infer::PredictOptions, library calls, files out.
#include "command.h"
#include "crop_cli.h"
#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/infer/dataset_predict.h"
#include "pprnet/infer/overlay.h"
#include "pprnet/infer/point_file.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/infer/settings_json.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/png_io.h"
#include "pprnet/io/scene_io.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace {

struct PredictCli {
  std::string model, depth, camera, cloud, out, overlay, seg, dataset, objects;
  pprnet::cli::CropCli crop;
  pprnet::infer::PredictOptions opt;
  bool icp = false, no_pick = false, ideal_depth = false, overlays = false, point_labels = false,
       point_votes = false, quiet = false, force = false;
  int64_t scenes = -1;
  int threads = 0;
};

void print_timings(const pprnet::infer::PredictTimings& t) {
  std::printf(
      "timings (ms): preprocess %.1f, network %.1f, cluster %.1f, averaging %.1f, refine %.1f, "
      "pick %.1f, end to end %.1f\n",
      t.preprocess_ms, t.network_ms, t.cluster_ms, t.averaging_ms, t.refine_ms, t.pick_ms,
      t.end_to_end_ms);
}

void run_predict(PredictCli& c) {
  using namespace pprnet;
  c.opt.icp = c.icp;
  c.opt.pick_order = !c.no_pick;
  // Before the model loads: never into a dataset's own folders, never over
  // earlier results without --force.
  infer::check_results_destination(c.out, c.dataset, !c.dataset.empty(), c.force);
  infer::PredictorSetup setup;
  setup.objects_dir = !c.objects.empty() ? c.objects : c.dataset;
  setup.threads = c.threads;
  const infer::Predictor predictor(c.model, setup);

  if (!c.dataset.empty()) {
    PPRNET_CHECK(c.depth.empty() && c.cloud.empty(), "--dataset excludes --depth and --cloud");
    infer::DatasetPredictOptions o;
    o.dataset_dir = c.dataset;
    o.out_dir = c.out;
    o.predict = c.opt;
    PPRNET_CHECK(c.seg.empty(), "--seg is for --depth; with --dataset say --crop oracle-segmentation");
    o.crop = cli::crop_spec(c.crop, cloud::CropKind::EmptyBin);
    o.use_ideal_depth = c.ideal_depth;
    o.max_scenes = c.scenes;
    o.overlays = c.overlays;
    o.point_labels = c.point_labels || c.point_votes;
    o.point_votes = c.point_votes;
    o.progress = !c.quiet;
    const auto rep = infer::predict_dataset(predictor, o);
    std::printf("%lld scenes, %lld detections, results in %s (%.1f s)\n",
                static_cast<long long>(rep.scenes), static_cast<long long>(rep.detections),
                c.out.c_str(), rep.wall_s);
    std::printf("mean per scene: ");
    print_timings(rep.mean);
    return;
  }

  PPRNET_CHECK(!c.point_labels && !c.point_votes && !c.overlays,
               "--point-labels, --point-votes and --overlays are for --dataset runs (one scene: "
               "--overlay FILE)");
  PPRNET_CHECK(c.depth.empty() != c.cloud.empty(),
               "give one input: --depth PNG (with --camera), --cloud FILE, or --dataset DIR");
  infer::PredictResult r;
  DepthImage depth;
  if (!c.depth.empty()) {
    PPRNET_CHECK(!c.camera.empty(), "--depth needs --camera camera_params.txt");
    // One scene: no crop unless the user gives what it needs (an empty-bin
    // capture, a box, or — as an oracle — a segmentation image).
    const data::CropSpec spec = cli::crop_spec(
        c.crop, c.seg.empty() ? cloud::CropKind::None : cloud::CropKind::OracleSegmentation);
    data::SceneInput in = data::load_scene_input(c.depth, c.camera, spec, c.seg);
    r = predictor.predict_depth(in.depth, in.camera, c.opt, in.crop.options, in.crop.segmentation());
    depth = std::move(in.depth);
    if (r.cloud_points == 0)
      log::warn("{}: the crop ({}) left no point: no detection", c.depth, cloud::to_string(spec.kind));
  } else {
    cloud::PointCloud pc;
    pc.points = infer::read_point_file(c.cloud);
    pc.pixel.assign(pc.points.size(), -1);
    Camera cam;  // world = camera frame unless a camera file gives the pose
    if (!c.camera.empty())
      cam = io::read_camera_params(c.camera);
    else
      cam = infer::camera_fitting_points(pc.points, Pose{});
    r = predictor.predict_cloud(std::move(pc), cam, c.opt);
  }
  io::write_results(c.out, infer::to_result_entries(r));
  if (!c.overlay.empty())
    io::write_png_rgb(
        c.overlay, infer::draw_overlay(r, predictor.classes(), depth.empty() ? nullptr : &depth));
  std::printf("%zu detections (%lld points in the cloud, %zu to the network) -> %s\n",
              r.detections.size(), static_cast<long long>(r.cloud_points), r.points.size(),
              c.out.c_str());
  if (r.dropped_non_finite > 0)
    std::printf("dropped %lld non-finite points\n", static_cast<long long>(r.dropped_non_finite));
  print_timings(r.timings);
}

/// An option naming one value of an enum field of PredictOptions (`find`
/// maps a name of `names` to it), the field's default shown.
template <class E>
void add_named_option(CLI::App* cmd, const std::shared_ptr<PredictCli>& c, const std::string& flag,
                      E pprnet::infer::PredictOptions::*field,
                      std::optional<E> (*find)(const std::string&),
                      const std::vector<std::string>& names, const std::string& help) {
  cmd->add_option_function<std::string>(
         flag, [c, field, find](const std::string& v) { c->opt.*field = *find(v); }, help)
      ->check(CLI::IsMember(names))
      ->default_str(pprnet::infer::to_string(pprnet::infer::PredictOptions().*field));
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(
      root, "predict",
      "Detect parts and their poses with a trained model (one scene, or a whole dataset)");
  auto c = std::make_shared<PredictCli>();
  cmd->add_option("--model", c->model, "Model checkpoint (pprnet train's best.ckpt)")->required();
  cmd->add_option("--depth", c->depth, "Depth PNG, 16-bit, Siléane encoding (camera's clip range)");
  cmd->add_option("--camera", c->camera, "camera_params.txt (with --depth; optional with --cloud)");
  cmd->add_option("--cloud", c->cloud, "Point cloud .ply or .pcd: camera frame, metres");
  cmd->add_option("--dataset", c->dataset,
                  "Dataset folder: one results file per scene into --out (a folder)");
  cmd->add_option("--out", c->out, "Results file (one scene) or folder (--dataset)")->required();
  cmd->add_option("--overlay", c->overlay, "Write a picture of the detections (PNG)");
  cmd->add_flag("--overlays", c->overlays, "With --dataset: also write OUT/NAME.png pictures");
  cmd->add_flag("--point-labels", c->point_labels,
                "With --dataset: also write OUT/NAME.points.ply, the network's points with the "
                "detection each joined (-1: none)");
  cmd->add_flag("--point-votes", c->point_votes,
                "With --dataset: --point-labels and each point's vote too (predicted centre cx cy "
                "cz, rotation r00..r22, visibility, class, confidence)");
  cmd->add_flag("--force", c->force, "With --dataset: overwrite a results folder that holds files");
  cmd->add_option("--objects", c->objects,
                  "Folder with the class meshes (objects/<name>/mesh.ply); default: --dataset");
  cmd->add_flag("--icp", c->icp, "Refine poses with ICP (needs the class meshes)");
  cmd->add_option("--icp-free-space", c->opt.icp_free_space_check,
                  "Reject ICP poses that float in front of the observed surface (true|false)")
      ->capture_default_str();
  cmd->add_option("--icp-free-space-tolerance", c->opt.icp_free_space_tolerance,
                  "Metres in front of the observed surface that count as a violation")
      ->capture_default_str();
  cmd->add_option("--icp-max-free-space-increase", c->opt.icp_max_free_space_increase,
                  "Largest allowed rise of the violating fraction over the clustered pose")
      ->capture_default_str();
  cmd->add_option("--icp-inlier-distance", c->opt.icp_options.inlier_distance,
                  "Metres: scene points this close to the surface are ICP inliers")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--icp-max-gate", c->opt.icp_options.max_correspondence_distance,
                  "Metres: the ICP correspondence gate starts here (pairs farther apart are ignored)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--icp-min-gate", c->opt.icp_options.min_correspondence_distance,
                  "Metres: the ICP correspondence gate never shrinks below this")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--icp-starts", c->opt.icp_starts,
                  "ICP starts per detection (1-7: also the pose turned about its own axes)")
      ->check(CLI::Range(1, pprnet::infer::kMaxIcpStarts))
      ->capture_default_str();
  cmd->add_option("--icp-start-margin", c->opt.icp_start_margin,
                  "A turned ICP start must lower the cost by more than this (0-1)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  add_named_option(cmd, c, "--icp-accept", &pprnet::infer::PredictOptions::icp_accept,
                   pprnet::infer::find_icp_accept, pprnet::infer::icp_accept_names(),
                   "A refined pose must have as many inliers as the clustered one (inliers) or "
                   "no higher truncated cost (cost)");
  add_named_option(cmd, c, "--icp-crop", &pprnet::infer::PredictOptions::icp_crop,
                   pprnet::infer::find_icp_crop, pprnet::infer::icp_crop_names(),
                   "ICP fits each detection to its own points, those that voted for it (members), "
                   "or to every observed point around it (sphere)");
  cmd->add_flag("--no-pick-order", c->no_pick, "Skip the pick-order planning");
  cmd->add_option("--seg", c->seg,
                  "Ground-truth segmentation PNG (ORACLE, ablations): keep pixels with id > 0");
  pprnet::cli::add_crop_options(cmd, c->crop,
                                "--dataset: empty-bin (the dataset's empty/ captures); --depth: "
                                "none unless --empty-bin/--bin-box/--seg is given");
  cmd->add_flag("--ideal-depth", c->ideal_depth, "With --dataset: use depth_gt");
  cmd->add_option("--scenes", c->scenes, "With --dataset: first N scenes (-1: all)")
      ->check(pprnet::cli::scenes_or_all())
      ->capture_default_str();
  cmd->add_option("--visibility-threshold", c->opt.visibility_threshold,
                  "Ignore points with a lower predicted visibility")
      ->capture_default_str();
  cmd->add_option("--bandwidth", c->opt.bandwidth,
                  "Mean-shift bandwidth, metres (0: 0.17 x the object's diameter)")
      ->capture_default_str();
  cmd->add_option("--rotation-trim", c->opt.rotation_trim,
                  "Fraction of an instance's rotation votes (the closest) in its final average")
      ->capture_default_str();
  cmd->add_option("--confidence-select", c->opt.confidence_fraction,
                  "With a confidence head (train --confidence-head): each instance's pose from "
                  "its most confident members, this fraction of them (1: all)")
      ->check(CLI::Range(1e-6, 1.0))
      ->capture_default_str();
  cmd->add_option("--min-confidence", c->opt.min_confidence,
                  "With a confidence head: points of a lower confidence do not vote")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--rotation-visibility-weights", c->opt.rotation_visibility_weights,
                  "Weight rotation votes by predicted visibility (true|false)")
      ->capture_default_str();
  cmd->add_option("--min-members", c->opt.min_members, "Smallest instance, points")
      ->check(CLI::Range(int64_t{1}, pprnet::cli::kMaxPoints))
      ->capture_default_str();
  cmd->add_option_function<std::string>(
         "--score",
         [c](const std::string& v) { c->opt.score = pprnet::cluster::parse_instance_score(v); },
         "How detections are scored and ranked: agreement (visibility x points x vote "
         "agreement, the default) | visibility (the reference's mean predicted visibility)")
      ->check(CLI::IsMember(pprnet::cluster::instance_score_names()))
      ->default_str(pprnet::cluster::to_string(pprnet::cluster::ClusterOptions().score));
  cmd->add_option("--min-bin-freq", c->opt.min_bin_freq, "Mean-shift seeding bin count")
      ->capture_default_str();
  cmd->add_option("--num-points", c->opt.num_points, "Network points (0: the model's)")
      ->check(CLI::Range(int64_t{0}, pprnet::cli::kMaxPoints))
      ->capture_default_str();
  cmd->add_option("--passes", c->opt.network_passes,
                  "Test-time sampling: run the network on this many independent samples of "
                  "--num-points points and let all of them vote")
      ->check(CLI::Range(int64_t{1}, int64_t{64}))
      ->capture_default_str();
  pprnet::cli::add_tile_options(cmd, c->opt.tiles, c->opt.tile_margin,
                                "Tiled sampling: cut the bin into NxN overlapping windows and run every pass "
                                "on each (a denser view at N^2 x the network time; 1: the whole cloud)");
  cmd->add_option("--seed", c->opt.seed, "Resampling seed")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_option("--threads", c->threads, "Torch threads (0: default)")
      ->check(pprnet::cli::thread_count())
      ->capture_default_str();
  cmd->add_flag("--quiet", c->quiet, "No progress line");
  cmd->callback([c, cmd] {
    // The inference settings `pprnet fit` chose on validation
    // (MODEL_DIR/inference.json) are this model's defaults; options given
    // on the command line win.
    std::set<std::string> given;
    for (const std::string& k : pprnet::infer::settings_keys())
      if (cmd->count(pprnet::infer::settings_flag(k)) > 0) given.insert(k);
    c->opt = pprnet::infer::apply_model_settings_logged(c->model, c->opt, given, "predict", c->quiet);
    run_predict(*c);
  });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
