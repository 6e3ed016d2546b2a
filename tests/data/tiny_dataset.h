// A tiny generated dataset for tests of the modules above `data` (train,
// infer, serve): bricks in a small tote, seen from above by a small camera.
#pragma once

#include "pprnet/data/generate.h"

#include <string>

namespace pprnet::data::testing {

/// Generates `scenes` scenes (cycles of up to `max_instances` bricks) into
/// `dir` with a `width` × 3/4·`width` camera looking down on a 0.3×0.2 m tote
/// (`part`: another library part instead).
inline void make_tiny_dataset(const std::string& dir, int scenes = 4, int max_instances = 4,
                              uint64_t seed = 5, int width = 128,
                              const std::string& part = "brick") {
  GenerateOptions g;
  g.objects = {ObjectSpec::part(part)};
  g.out_dir = dir;
  g.num_scenes = scenes;
  g.max_instances = max_instances;
  g.seed = seed;
  g.camera = default_camera();
  g.camera.width = width;
  g.camera.height = width * 3 / 4;
  g.camera.fu = g.camera.fv = 850.0 * width / 506;
  g.camera.cu = (g.camera.width - 1) / 2.0;
  g.camera.cv = (g.camera.height - 1) / 2.0;
  g.pile.tote.length = 0.3;
  g.pile.tote.width = 0.2;
  g.pile.tote.height = 0.12;
  g.threads = 1;
  g.progress = false;
  generate_dataset(g);
}

}  // namespace pprnet::data::testing
