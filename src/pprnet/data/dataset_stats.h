// pprnet/data/dataset_stats.h — how crowded a dataset's scenes are: instances
// per scene and how hidden they are (the gt files' occlusion rates), so that
// generated piles can be compared with Siléane's (`pprnet dataset stats`).
//
// Usage:
//   data::DatasetStatsOptions o; o.min_instances = 70; o.max_instances = 80;
//   data::DatasetStats ours = data::dataset_stats("bins/bunny", o);
//   data::DatasetStats theirs = data::dataset_stats("../shared/data/sileane-bunny-sample/gt", o);
//
// Input: a dataset folder (its gt/*.json; complete scenes only) or a bare
// folder of gt JSON files (e.g. Siléane's sample's gt/). Each file is a list
// of {"occlusion_rate", ...} entries (io/scene_io.h); every entry counts,
// hidden ones included. Siléane's files store a fully hidden instance as
// 1.0 and nearly hidden ones as 0.98…0.999…, so "fully hidden" is a rate
// ≥ hidden_threshold (0.999 by default).
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::data {

struct DatasetStatsOptions {
  int min_instances = 0;            ///< only scenes with at least this many instances
  int max_instances = 1 << 30;      ///< ... and at most this many
  int bins = 10;                    ///< histogram bins over [0, 1] (≥ 1)
  double half_visible = 0.5;        ///< "at least half visible": rate ≤ this
  double hidden_threshold = 0.999;  ///< "fully hidden": rate ≥ this
};

struct DatasetStats {
  std::string source;     ///< the folder read
  int64_t files = 0;      ///< gt files found (before the instance filter)
  int64_t scenes = 0;     ///< scenes counted (within [min, max] instances)
  int64_t instances = 0;  ///< instances of those scenes
  int min_per_scene = 0, max_per_scene = 0;
  double mean_per_scene = 0;
  double share_half_visible = 0;  ///< fraction of instances with rate ≤ half_visible
  double share_hidden = 0;        ///< fraction with rate ≥ hidden_threshold
  double mean_occlusion = 0;
  /// Instances per bin of the occlusion rate: bin i holds [i/bins, (i+1)/bins),
  /// the last one also 1.
  std::vector<int64_t> histogram;
};

/// Counts `dir` (a dataset folder or a folder of gt JSON files). Throws
/// pprnet::Error when it is not a folder, holds no gt JSON file, or a file
/// is malformed (the message names the file).
DatasetStats dataset_stats(const std::string& dir, const DatasetStatsOptions& opt = {});

nlohmann::json to_json(const DatasetStats& s);

/// A plain-text table: one column per dataset (e.g. ours, then Siléane's).
std::string stats_table(const std::vector<DatasetStats>& columns, const DatasetStatsOptions& opt);

}  // namespace pprnet::data
