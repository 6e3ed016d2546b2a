// The tiny network of the tests (torch-free: the serve and infer tests use it
// without including LibTorch).
#pragma once

#include "pprnet/model/net_config.h"

#include <cstdint>

namespace pprnet::model::testing {

/// A tiny two-level MSG/SSG network on 64 points (fast to run).
inline NetConfig tiny_config(int64_t num_classes = 1, int64_t npoints = 64) {
  NetConfig c;
  c.preset = "tiny";
  c.npoints = npoints;
  c.num_classes = num_classes;
  SALevel a;
  a.npoint = 32;
  a.radius = {60, 120};
  a.nsample = {8, 8};
  a.mlps = {{8, 8}, {8, 16}};
  SALevel b;
  b.npoint = 8;
  b.radius = {250};
  b.nsample = {8};
  b.mlps = {{16, 16}};
  c.sa = {a, b};
  c.fp = {{16, 16}, {16}};
  c.semantic_head = {8, 8};
  c.translation_head = {8, 8};
  c.rotation_head = {8, 8};
  c.visibility_head = {8};
  c.validate();
  return c;
}

}  // namespace pprnet::model::testing
