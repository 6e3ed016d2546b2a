// detect_parts — find the parts in one depth image with a trained PPR-Net
// model, through pprnet's public headers (pprnet/infer/detector.h).
//
//   detect_parts MODEL.ckpt DEPTH.PNG camera_params.txt [EMPTY_BIN.PNG]
//
// Prints one line per detection, best first: class, score and the pose
// (object → world: translation in metres, rotation as a unit quaternion
// w x y z), then the pick order's first part. Exit status 1 on an error.
#include "pprnet/core/error.h"
#include "pprnet/infer/detector.h"

#include <Eigen/Geometry>

#include <cstdio>
#include <string>

int main(int argc, char** argv) {
  if (argc < 4 || argc > 5) {
    std::fprintf(stderr, "usage: %s MODEL.ckpt DEPTH.PNG camera_params.txt [EMPTY_BIN.PNG]\n",
                 argv[0]);
    return 2;
  }
  try {
    pprnet::infer::DetectorOptions options;
    options.setup.threads = 1;  // LibTorch threads; 0 = its default
    const pprnet::infer::Detector detector(argv[1], options);
    const pprnet::infer::PredictResult result =
        detector.detect_files(argv[2], argv[3], argc == 5 ? argv[4] : "");

    std::printf("%zu detections (%lld points after the crop, %.0f ms)\n", result.detections.size(),
                static_cast<long long>(result.cloud_points), result.timings.end_to_end_ms);
    int first_pick = -1;
    for (size_t i = 0; i < result.detections.size(); ++i) {
      const pprnet::infer::Detection& d = result.detections[i];
      const Eigen::Quaterniond q(d.T_world_obj.R);
      const Eigen::Vector3d& t = d.T_world_obj.t;
      std::printf("detection %zu: class %s score %.3f t %.4f %.4f %.4f q %.4f %.4f %.4f %.4f\n", i,
                  d.class_name.c_str(), d.score, t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z());
      if (d.pick_rank == 0) first_pick = static_cast<int>(i);
    }
    if (first_pick >= 0) std::printf("pick first: detection %d\n", first_pick);
    return 0;
  } catch (const pprnet::Error& e) {
    std::fprintf(stderr, "detect_parts: error: %s\n", e.what());
    return 1;
  }
}
