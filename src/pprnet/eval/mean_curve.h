// pprnet/eval/mean_curve.h — internal: the dataset's mean PR curve as sums
// of each scene's steps (evaluation.cpp's evaluate(), and interval.cpp's
// bootstrap, which re-weights the scenes thousands of times).
#pragma once

#include "pprnet/eval/evaluation.h"

#include <vector>

namespace pprnet::eval::detail {

/// Each scene's own curve as steps at the dataset's threshold indices.
struct CurveSteps {
  size_t thresholds = 0;  ///< U: the dataset's distinct scores
  struct Step {
    size_t g;               ///< index in +inf, then the U scores (≥ 1)
    long double dp, dr;     ///< the scene's change of precision and recall there
  };
  std::vector<double> p0, r0;            ///< per scene, at +inf
  std::vector<std::vector<Step>> steps;  ///< per scene
};

/// `score`: +inf, then every distinct score of `scenes`, decreasing (each
/// scene's own scores must be among them; an error names the scene).
CurveSteps curve_steps(const std::vector<SceneEval>& scenes, const std::vector<double>& score);

/// The mean curve's precision P and recall R (size U + 1) with scene i
/// counted weights[i] times (nullptr: once each). Returns false, leaving P
/// and R alone, when the weights sum to 0.
bool mean_curve(const CurveSteps& c, const std::vector<double>* weights, std::vector<double>& P,
                std::vector<double>& R);

}  // namespace pprnet::eval::detail
