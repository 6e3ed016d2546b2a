#include "pprnet/io/scene_io.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <cmath>
#include <limits>

namespace pprnet::io {

using nlohmann::json;

namespace {

/// Tolerance on R Rᵀ − I and det R − 1 for poses read from files.
constexpr double kRotationTol = 1e-3;

std::string entry_where(const std::string& where, size_t k) {
  return fmt::format("{}: entry {}", where, k);
}

Pose read_pose(const json& e, const std::string& w) {
  Pose p;
  p.R = get_mat3(field(e, "R", w), w + ": field \"R\"");
  p.t = get_vec3(field(e, "t", w), w + ": field \"t\"");
  if (!is_rotation(p.R, kRotationTol)) {
    const double orth = (p.R * p.R.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
    fail("{}: field \"R\" is not a rotation (max |R Rᵀ − I| = {:.3g}, det = {:.6g}, tolerance {})",
         w, orth, p.R.determinant(), kRotationTol);
  }
  return p;
}

int read_int(const json& j, const std::string& w) {
  PPRNET_CHECK(j.is_number(), "{}: expected an integer, got {}", w, describe(j));
  const double v = j.get<double>();
  PPRNET_CHECK(
      std::isfinite(v) && v == std::floor(v) && std::abs(v) <= std::numeric_limits<int>::max(),
      "{}: expected an integer, got {}", w, describe(j));
  return static_cast<int>(v);
}

void check_list(const json& j, const std::string& where) {
  PPRNET_CHECK(j.is_array(), "{}: expected a JSON list of instances, got a {}", where,
               j.type_name());
}

json pose_json(const Pose& p) {
  json j = json::object();
  j["R"] = to_json(p.R);
  j["t"] = to_json(p.t);
  return j;
}

void merge_extra(json& out, const json& extra) {
  if (!extra.is_object()) return;
  for (auto it = extra.begin(); it != extra.end(); ++it)
    if (!out.contains(it.key())) out[it.key()] = it.value();
}

}  // namespace

std::vector<GtInstance> ground_truth_from_json(const json& j, const std::string& where) {
  check_list(j, where);
  std::vector<GtInstance> out;
  out.reserve(j.size());
  for (size_t k = 0; k < j.size(); ++k) {
    const json& e = j[k];
    const std::string w = entry_where(where, k);
    PPRNET_CHECK(e.is_object(), "{}: expected a JSON object, got a {}", w, e.type_name());
    GtInstance g;
    g.T_world_obj = read_pose(e, w);
    g.segmentation_id = read_int(field(e, "segmentation_id", w), w + ": field \"segmentation_id\"");
    g.occlusion_rate = get_number(field(e, "occlusion_rate", w), w + ": field \"occlusion_rate\"");
    PPRNET_CHECK(g.occlusion_rate >= 0 && g.occlusion_rate <= 1,
                 "{}: field \"occlusion_rate\" = {} is outside [0, 1]", w, g.occlusion_rate);
    if (e.contains("class")) g.class_id = read_int(e["class"], w + ": field \"class\"");
    for (auto it = e.begin(); it != e.end(); ++it) {
      const std::string& key = it.key();
      if (key != "R" && key != "t" && key != "segmentation_id" && key != "occlusion_rate" &&
          key != "class")
        g.extra[key] = it.value();
    }
    out.push_back(std::move(g));
  }
  return out;
}

std::vector<ScoredPose> results_from_json(const json& j, const std::string& where) {
  check_list(j, where);
  std::vector<ScoredPose> out;
  out.reserve(j.size());
  for (size_t k = 0; k < j.size(); ++k) {
    const json& e = j[k];
    const std::string w = entry_where(where, k);
    PPRNET_CHECK(e.is_object(), "{}: expected a JSON object, got a {}", w, e.type_name());
    ScoredPose d;
    d.T_world_obj = read_pose(e, w);
    d.score = get_number(field(e, "score", w), w + ": field \"score\"");
    if (e.contains("class")) d.class_id = read_int(e["class"], w + ": field \"class\"");
    for (auto it = e.begin(); it != e.end(); ++it) {
      const std::string& key = it.key();
      if (key != "R" && key != "t" && key != "score" && key != "class") d.extra[key] = it.value();
    }
    out.push_back(std::move(d));
  }
  return out;
}

std::vector<GtInstance> read_ground_truth(const std::string& path) {
  return ground_truth_from_json(read_json_file(path), path);
}

std::vector<ScoredPose> read_results(const std::string& path) {
  return results_from_json(read_json_file(path), path);
}

json ground_truth_to_json(const std::vector<GtInstance>& gt) {
  json j = json::array();
  for (const auto& g : gt) {
    json e = pose_json(g.T_world_obj);
    e["segmentation_id"] = g.segmentation_id;
    e["occlusion_rate"] = g.occlusion_rate;
    if (g.class_id >= 0) e["class"] = g.class_id;
    merge_extra(e, g.extra);
    j.push_back(std::move(e));
  }
  return j;
}

json results_to_json(const std::vector<ScoredPose>& dets) {
  json j = json::array();
  for (const auto& d : dets) {
    json e = pose_json(d.T_world_obj);
    e["score"] = d.score;
    if (d.class_id >= 0) e["class"] = d.class_id;
    merge_extra(e, d.extra);
    j.push_back(std::move(e));
  }
  return j;
}

void write_ground_truth(const std::string& path, const std::vector<GtInstance>& gt) {
  write_json_file(path, ground_truth_to_json(gt), -1);
}

void write_results(const std::string& path, const std::vector<ScoredPose>& dets) {
  write_json_file(path, results_to_json(dets), -1);
}

}  // namespace pprnet::io
