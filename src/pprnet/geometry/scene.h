// pprnet/geometry/scene.h — what a scene's files say about its objects:
// ground-truth instances and scored pose estimates (poses object-to-world,
// metres). Their JSON files are io's (io/scene_io.h).
#pragma once

#include "pprnet/geometry/types.h"

#include <nlohmann/json.hpp>

namespace pprnet {

struct GtInstance {
  Pose T_world_obj;
  int segmentation_id = 0;    ///< value of its pixels in segmentation/*.PNG
  double occlusion_rate = 0;  ///< 1 − visible / unoccluded silhouette pixels, in [0,1]
  int class_id = -1;          ///< -1: not given (single-class dataset)
  nlohmann::json extra = nlohmann::json::object();  ///< other fields, kept verbatim
};

/// One entry of a results file: an object's pose with its score (what
/// infer::Detection, the pipeline's richer record, is written as).
struct ScoredPose {
  Pose T_world_obj;
  double score = 0;
  int class_id = -1;                                ///< -1: not given
  nlohmann::json extra = nlohmann::json::object();  ///< other fields, kept verbatim
};

}  // namespace pprnet
