// pprnet/io/scene_io.h — per-scene ground-truth and result files (Siléane
// format, SPEC §4–5), poses object-to-world in metres; the types are
// geometry's (geometry/scene.h).
//
// Ground truth: JSON list of {"R": 3x3, "t": [x,y,z], "segmentation_id": int,
//   "occlusion_rate": float[, "class": int]}.
// Results: JSON list of {"R", "t", "score"[, "class", "num_points",
//   "visibility", ...]}; unknown fields are kept in `extra` and written back.
#pragma once

#include "pprnet/geometry/scene.h"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace pprnet::io {

/// Readers throw pprnet::Error naming the file, the entry index and the field
/// (missing field, non-finite value, non-orthonormal R beyond 1e-3, ...).
/// R is kept exactly as read (not re-orthonormalised), as the official
/// evaluation tool does; "t" may be [x,y,z] or a column [[x],[y],[z]].
/// `where` (the *_from_json forms) names the source in error messages.
/// Writers emit doubles with round-trip precision; `extra` fields are merged
/// back (a key of `extra` never overrides R/t/score/class/...).
std::vector<GtInstance> read_ground_truth(const std::string& path);
std::vector<ScoredPose> read_results(const std::string& path);
std::vector<GtInstance> ground_truth_from_json(const nlohmann::json& j, const std::string& where);
std::vector<ScoredPose> results_from_json(const nlohmann::json& j, const std::string& where);
nlohmann::json ground_truth_to_json(const std::vector<GtInstance>& gt);
nlohmann::json results_to_json(const std::vector<ScoredPose>& dets);
/// Atomic writes.
void write_ground_truth(const std::string& path, const std::vector<GtInstance>& gt);
void write_results(const std::string& path, const std::vector<ScoredPose>& dets);

}  // namespace pprnet::io
