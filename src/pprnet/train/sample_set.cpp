#include "pprnet/train/sample_set.h"

#include "pprnet/cloud/tiles.h"
#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/core/progress.h"
#include "pprnet/data/dataset.h"
#include "pprnet/io/poseutils_io.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <thread>

namespace pprnet::train {

namespace fs = std::filesystem;

std::string SampleSet::cache_key(const SampleSetOptions& o) {
  std::string crop = cloud::to_string(o.crop);
  if (o.crop == cloud::CropKind::EmptyBin)
    crop += fmt::format("-m{:g}-k{:g}-r{}-u{:g}", o.reference_margin * 1000, o.reference_sigmas,
                        o.reference_median_radius, o.uncropped_fraction);
  return fmt::format(
      "pprs-v2-p{}-{}-{}-{}-s{}{}", o.cache_points, o.use_ideal_depth ? "ideal" : "noisy",
      o.visibility == cloud::VisibilityLabel::PointRatio ? "ratio" : "occl", crop, o.seed,
      o.normal_neighbours > 0 ? fmt::format("-normals{}", o.normal_neighbours) : "");
}

bool scene_is_uncropped(const std::string& scene, uint64_t seed, double fraction) {
  if (fraction <= 0) return false;
  uint64_t h = 1469598103934665603ull ^ seed;  // FNV-1a over the name, mixed with the seed
  for (unsigned char c : scene) h = (h ^ c) * 1099511628211ull;
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0) < fraction;
}

SampleSet::SampleSet(const std::string& dataset_dir, const std::string& cache_root,
                     const SampleSetOptions& opts)
    : SampleSet(std::vector<std::string>{dataset_dir}, cache_root, opts) {}

namespace {

// <folder name>-<FNV-1a of its absolute path, 8 hex digits>: a cache
// subfolder per dataset folder that does not depend on the order given.
std::string folder_tag(const std::string& dir) {
  std::error_code ec;
  fs::path abs = fs::weakly_canonical(fs::absolute(dir), ec);
  if (ec) abs = fs::absolute(dir);
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : abs.string()) h = (h ^ c) * 1099511628211ull;
  std::string stem = abs.filename().string();
  if (stem.empty()) stem = "data";
  return fmt::format("{}-{:08x}", stem, static_cast<uint32_t>(h ^ (h >> 32)));
}

}  // namespace

SampleSet::SampleSet(const std::vector<std::string>& dataset_dirs, const std::string& cache_root,
                     const SampleSetOptions& opts)
    : opts_(opts) {
  PPRNET_CHECK(!dataset_dirs.empty(), "no training dataset folder given");
  PPRNET_CHECK(opts.num_points > 0, "num_points must be positive");
  PPRNET_CHECK(opts.cache_points >= opts.num_points,
               "cache_points ({}) must be at least num_points ({})", opts.cache_points,
               opts.num_points);
  PPRNET_CHECK(opts.crop != cloud::CropKind::BinBox,
               "training crop bin-box is not offered: use empty-bin, none or oracle-segmentation");
  PPRNET_CHECK(opts.uncropped_fraction >= 0 && opts.uncropped_fraction <= 1,
               "uncropped_fraction {} outside [0, 1]", opts.uncropped_fraction);
  PPRNET_CHECK(opts.reference_margin >= 0 && opts.reference_margin < 0.1,
               "reference_margin {} m outside [0, 0.1)", opts.reference_margin);
  PPRNET_CHECK(opts.tiles >= 1 && opts.tiles <= 8, "tiles must be in [1, 8], got {}", opts.tiles);
  PPRNET_CHECK(opts.min_instances >= 0, "min_instances must be >= 0, got {}", opts.min_instances);
  PPRNET_CHECK(std::isfinite(opts.tile_margin) && opts.tile_margin >= 0,
               "tile_margin must be >= 0 metres (0 = half the diameter), got {}", opts.tile_margin);
  cache_dir_ = (fs::path(cache_root) / cache_key(opts)).string();
  std::vector<std::string> tags;
  for (size_t k = 0; k < dataset_dirs.size(); ++k) {
    const std::string& dir = dataset_dirs[k];
    const data::SileaneDataset ds(dir);
    PPRNET_CHECK(ds.num_scenes() > 0, "{}: the dataset has no complete scene", dir);
    std::vector<PoseUtils> pu;
    for (int c = 0; c < ds.num_classes(); ++c) pu.push_back(ds.poseutils(c));
    if (k == 0) {
      class_names_ = ds.class_names();
      num_classes_ = ds.num_classes();
      poseutils_ = pu;
    } else {
      PPRNET_CHECK(ds.class_names() == class_names_,
                   "--data {}: its classes [{}] are not those of {} [{}]; every training "
                   "folder must hold the same classes in the same order",
                   dir, fmt::join(ds.class_names(), ", "), dataset_dirs[0],
                   fmt::join(class_names_, ", "));
      for (int c = 0; c < num_classes_; ++c)
        PPRNET_CHECK(io::poseutils_to_json(pu[c]) == io::poseutils_to_json(poseutils_[c]),
                     "--data {}: class '{}' has other poseutils (symmetry, diameter) than in {}",
                     dir, class_names_[c], dataset_dirs[0]);
    }
    std::string sub = cache_dir_;
    if (dataset_dirs.size() > 1) {
      tags.push_back(folder_tag(dir));
      for (size_t j = 0; j + 1 < tags.size(); ++j)
        PPRNET_CHECK(tags[j] != tags.back(), "--data {}: the folder is given twice", dir);
      sub = (fs::path(cache_dir_) / tags.back()).string();
    }
    add_folder(ds, dir, sub, k);
  }
  tile_margin_ = opts.tile_margin;
  if (tile_margin_ <= 0)
    for (const auto& pu : poseutils_) tile_margin_ = std::max(tile_margin_, 5.0 * pu.distance_threshold);
  PPRNET_CHECK(!files_.empty(), "{}: no scene has enough points to train on",
               fmt::join(dataset_dirs, ", "));
}

void SampleSet::add_folder(const data::SileaneDataset& ds, const std::string& dataset_dir,
                           const std::string& dir, size_t folder) {
  const SampleSetOptions& opts = opts_;
  std::error_code ec;
  fs::create_directories(dir, ec);
  PPRNET_CHECK(!ec, "{}: cannot create the cache folder ({})", dir, ec.message());

  std::vector<std::string> names;
  for (const auto& n : ds.scene_names())
    if (opts.min_instances <= 0 ||
        static_cast<int>(ds.read_ground_truth(n).size()) >= opts.min_instances)
      names.push_back(n);
  PPRNET_CHECK(!names.empty(), "{}: none of its {} scenes holds {} or more instances (--min-instances)",
               dataset_dir, ds.num_scenes(), opts.min_instances);
  std::vector<std::string> todo;
  for (const auto& n : names)
    if (!fs::exists(fs::path(dir) / (n + ".pprs"))) todo.push_back(n);

  std::vector<std::string> skipped;
  if (!todo.empty()) {
    const int threads = opts.threads > 0
                            ? opts.threads
                            : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    Progress progress("preprocess", static_cast<int64_t>(todo.size()), "scenes");
    progress.set_enabled(opts.progress);
    std::atomic<size_t> next{0};
    std::mutex mu;
    std::string first_error;
    auto work = [&] {
      // Scenes of one drop cycle share its empty-bin capture: each worker
      // keeps the reference of the capture it read last.
      std::string reference_path;
      cloud::EmptyBin reference;
      for (;;) {
        const size_t i = next.fetch_add(1);
        if (i >= todo.size()) return;
        const std::string& name = todo[i];
        try {
          const DepthImage depth = opts.use_ideal_depth ? ds.read_depth_gt(name) : ds.read_depth(name);
          const Image16 seg = ds.read_segmentation(name);
          const auto gt = ds.read_ground_truth(name);
          cloud::CropOptions crop;
          if (opts.crop == cloud::CropKind::OracleSegmentation) {
            crop.mode = cloud::CropOptions::Mode::Segmentation;
          } else if (opts.crop == cloud::CropKind::EmptyBin &&
                     !scene_is_uncropped(name, opts.seed, opts.uncropped_fraction)) {
            const std::string path = ds.empty_depth_path(name, opts.use_ideal_depth);
            PPRNET_CHECK(!path.empty(),
                         "no empty-bin image for this scene (DIR/empty/); generate the data "
                         "with this version, or train with --crop none or oracle-segmentation");
            if (path != reference_path) {
              const auto empty = ds.read_empty_depth(name, opts.use_ideal_depth);
              reference = cloud::make_empty_bin({&*empty}, opts.reference_median_radius);
              reference_path = path;
            }
            crop = cloud::empty_bin_crop(reference, opts.reference_margin, opts.reference_sigmas);
          }
          cloud::PointCloud pc = cloud::depth_to_cloud(depth, ds.camera(), crop, &seg);
          if (pc.size() < opts.min_points) {
            std::lock_guard<std::mutex> lk(mu);
            skipped.push_back(name);
          } else {
            cloud::SampleOptions so;
            so.num_points = opts.cache_points;
            so.visibility = opts.visibility;
            so.seed = opts.seed ^ (0x9E3779B97F4A7C15ull * (i + 1));
            so.normal_neighbours = opts.normal_neighbours;
            const cloud::Sample s = cloud::make_sample(pc, seg, gt, ds.camera(), so);
            cloud::write_sample((fs::path(dir) / (name + ".pprs")).string(), s);
          }
        } catch (const std::exception& e) {
          std::lock_guard<std::mutex> lk(mu);
          if (first_error.empty()) first_error = fmt::format("scene {}: {}", name, e.what());
          next = todo.size();
          return;
        }
        std::lock_guard<std::mutex> lk(mu);
        progress.tick();
      }
    };
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(work);
    for (auto& t : pool) t.join();
    if (!first_error.empty()) fail("{}: preprocessing failed: {}", dataset_dir, first_error);
    progress.finish();
  }
  for (const auto& n : skipped)
    log::warn("{}: scene {} has fewer than {} foreground points; skipped", dataset_dir, n,
              opts.min_points);
  for (const auto& n : names) {
    const fs::path f = fs::path(dir) / (n + ".pprs");
    if (!fs::exists(f)) continue;
    scenes_.push_back(n);
    files_.push_back(f.string());
    folder_.push_back(folder);
  }
}

cloud::Sample subsample(const cloud::Sample& s, size_t n, uint64_t seed) {
  const size_t N = s.num_points();
  PPRNET_CHECK(N > 0, "cannot subsample an empty sample");
  std::vector<Vec3f> dummy(N);  // resample_indices only needs the count for Random
  return subsample_indices(s, cloud::resample_indices(dummy, n, cloud::Resample::Random, seed));
}

cloud::Sample subsample_indices(const cloud::Sample& s, const std::vector<int32_t>& idx) {
  const size_t n = idx.size();
  for (int32_t i : idx)
    PPRNET_CHECK(i >= 0 && static_cast<size_t>(i) < s.num_points(),
                 "subsample: index {} outside the sample's {} points", i, s.num_points());
  cloud::Sample o;
  o.instances = s.instances;
  o.xyz.resize(n);
  o.centre.resize(3 * n);
  o.rotation.resize(9 * n);
  o.instance.resize(n);
  o.class_id.resize(n);
  o.visibility.resize(n);
  const bool normals = !s.normal.empty();
  if (normals) o.normal.resize(3 * n);
  for (size_t k = 0; k < n; ++k) {
    const size_t i = static_cast<size_t>(idx[k]);
    o.xyz[k] = s.xyz[i];
    std::copy_n(&s.centre[3 * i], 3, &o.centre[3 * k]);
    std::copy_n(&s.rotation[9 * i], 9, &o.rotation[9 * k]);
    o.instance[k] = s.instance[i];
    o.class_id[k] = s.class_id[i];
    o.visibility[k] = s.visibility[i];
    if (normals) std::copy_n(&s.normal[3 * i], 3, &o.normal[3 * k]);
  }
  return o;
}

cloud::Sample SampleSet::get(size_t i, uint64_t seed, const cloud::AugmentOptions* augment) const {
  PPRNET_CHECK(i < files_.size(), "sample index {} out of range ({} samples)", i, files_.size());
  cloud::Sample s = cloud::read_sample(files_[i]);
  PPRNET_CHECK(opts_.normal_neighbours == 0 || !s.normal.empty(),
               "{}: the cached sample has no normals (a cache made without them)", files_[i]);
  if (opts_.tiles > 1) {
    // Points outside the window's core are context only, as at inference
    // (their votes are dropped there): no loss on them.
    const auto w = cloud::random_window(s.xyz, opts_.tiles, tile_margin_, seed ^ 0x5DEECE66Dull);
    if (!w.indices.empty()) {
      s = subsample_indices(s, w.indices);
      for (size_t k = 0; k < w.in_core.size(); ++k)
        if (!w.in_core[k]) s.instance[k] = cloud::kIgnoredInstance;
    }
  }
  s = subsample(s, opts_.num_points, seed);
  if (augment) cloud::augment(s, *augment, seed ^ 0xA5A5A5A5ull);
  return s;
}

}  // namespace pprnet::train
