// Helpers shared by the model tests: tiny networks, random clouds/rotations.
#pragma once

#include "pprnet/geometry/types.h"
#include "model/tiny_config.h"
#include "pprnet/model/net_config.h"

#include <torch/torch.h>

#include <random>

namespace pprnet::model::testing {

/// B clouds of N points uniform in a 0.2 m cube (metres), float32.
inline torch::Tensor random_cloud(int64_t B, int64_t N, uint64_t seed = 1) {
  torch::manual_seed(seed);
  return torch::rand({B, N, 3}) * 0.2;
}

/// Uniform random rotation (unit quaternion from 4 Gaussians).
inline Mat3 random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

inline torch::Tensor to_tensor(const Mat3& m) {
  auto t = torch::empty({3, 3}, torch::kDouble);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t[r][c] = m(r, c);
  return t;
}

inline Mat3 to_mat3(const torch::Tensor& t) {
  auto d = t.to(torch::kDouble).contiguous();
  auto a = d.accessor<double, 2>();
  Mat3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a[r][c];
  return m;
}

}  // namespace pprnet::model::testing
