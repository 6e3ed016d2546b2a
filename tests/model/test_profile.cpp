// Profiles: the aggregation of recorded ranges (self and inclusive times,
// nesting across threads, unmatched events) and a real recorded forward.
#include "model_test_util.h"
#include "pprnet/model/pprnet_net.h"
#include "pprnet/model/profile.h"

#include <gtest/gtest.h>

#include <random>

namespace pprnet::model {
namespace {

const ProfileRow* row(const std::vector<ProfileRow>& rows, const std::string& name) {
  for (const auto& r : rows)
    if (r.name == name) return &r;
  return nullptr;
}

struct Recorder {
  std::vector<ProfileEvent> ev;
  uint64_t next = 1;
  std::vector<uint64_t> open;
  void push(const std::string& n, double us, uint64_t thread = 0) {
    ev.push_back({thread, next, true, n, us});
    open.push_back(next++);
  }
  void pop(double us, uint64_t thread = 0) {
    ev.push_back({thread, open.back(), false, "", us});
    open.pop_back();
  }
};

TEST(Profile, SelfTimeIsTheRangeLessItsChildrenAndLayersAreInclusive) {
  Recorder r;
  r.push("layer:sa1", 0);
  r.push("aten::conv", 10);
  r.push("aten::mm", 20);  // 30 us inside conv
  r.pop(50);
  r.pop(100);  // conv: 90 us, self 60
  r.push("aten::relu", 100);
  r.pop(140);
  r.pop(150);  // the layer: 150 us inclusive
  r.push("aten::conv", 200, 1);  // another thread (the autograd engine)
  r.pop(240, 1);
  const Profile p = aggregate_profile(r.ev, 0.5);
  ASSERT_NE(row(p.ops, "aten::conv"), nullptr);
  EXPECT_NEAR(row(p.ops, "aten::conv")->ms, (60 + 40) / 1000.0, 1e-12);
  EXPECT_EQ(row(p.ops, "aten::conv")->calls, 2);
  EXPECT_NEAR(row(p.ops, "aten::mm")->ms, 0.030, 1e-12);
  EXPECT_NEAR(row(p.ops, "aten::relu")->ms, 0.040, 1e-12);
  EXPECT_NEAR(p.operator_ms, 0.170, 1e-12);
  EXPECT_EQ(p.ops.front().name, "aten::conv");  // largest first
  ASSERT_EQ(p.layers.size(), 1u);
  EXPECT_EQ(p.layers[0].name, "sa1");
  EXPECT_NEAR(p.layers[0].ms, 0.150, 1e-12);
  EXPECT_NEAR(p.layers[0].share, 0.3, 1e-12);
  EXPECT_EQ(row(p.ops, "layer:sa1"), nullptr);  // a layer is not an operator
}

TEST(Profile, AnOperatorDispatchedAgainToItsKernelIsOneCall) {
  Recorder r;
  r.push("pprnet::ball_query", 0);
  r.push("pprnet::ball_query", 1);
  r.push("aten::empty", 2);
  r.pop(5);
  r.pop(9);
  r.pop(10);
  const Profile p = aggregate_profile(r.ev, 0);
  ASSERT_EQ(p.ops.size(), 2u);
  EXPECT_EQ(p.ops[0].name, "pprnet::ball_query");
  EXPECT_EQ(p.ops[0].calls, 1);
  EXPECT_NEAR(p.ops[0].ms, 0.007, 1e-12);  // 10 us less its child's 3
  EXPECT_NEAR(p.operator_ms, 0.010, 1e-12);
  EXPECT_EQ(p.ops[0].share, 0.0);  // no wall time given
}

TEST(Profile, UnmatchedEventsAndTheOtherRow) {
  Recorder r;
  r.ev.push_back({0, 999, false, "", 5});  // a pop whose push was not recorded: ignored
  r.push("a", 0);
  r.push("b", 10);
  r.push("c", 20);
  r.pop(30);           // c: 10
  r.pop(40);           // b: 30 − 10 = 20 self
  r.push("d", 50);     // never popped: closed at the thread's last time stamp
  r.ev.push_back({0, 12345, true, "e", 60});  // never popped either
  // "a" is popped with a handle below d and e on the stack: both close there.
  r.ev.push_back({0, 1, false, "", 100});
  const Profile p = aggregate_profile(r.ev, 1.0, 2);
  // a: 100 − (b 30) − (d 50) = 20; d: 50 − e 40 = 10; e: 40.
  ASSERT_EQ(p.ops.size(), 3u);  // 2 kept + "(other)"
  EXPECT_EQ(p.ops[0].name, "e");
  EXPECT_NEAR(p.ops[0].ms, 0.040, 1e-12);
  EXPECT_EQ(p.ops.back().name, "(other)");
  EXPECT_EQ(p.ops.back().calls, 3);
  EXPECT_NEAR(p.operator_ms, 0.100, 1e-12);  // a + b + c + d + e self = the 100 us
  double sum = 0;
  for (const auto& o : p.ops) sum += o.ms;
  EXPECT_NEAR(sum, p.operator_ms, 1e-12);
}

TEST(Profile, RandomNestingSelfTimesAddUpToTheTopLevelRanges) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    Recorder r;
    double t = 0, top_level = 0, start = 0;
    for (int i = 0; i < 200; ++i) {
      t += std::uniform_real_distribution<double>(0, 5)(rng);
      const bool can_pop = !r.open.empty();
      if (can_pop && (r.open.size() > 5 || rng() % 2)) {
        r.pop(t);
        if (r.open.empty()) top_level += t - start;
      } else {
        if (r.open.empty()) start = t;
        r.push("op" + std::to_string(rng() % 4), t);
      }
    }
    while (!r.open.empty()) {
      t += 1;
      r.pop(t);
      if (r.open.empty()) top_level += t - start;
    }
    const Profile p = aggregate_profile(r.ev, 0);
    EXPECT_NEAR(p.operator_ms, top_level / 1000.0, 1e-9);
  }
}

TEST(Profile, ARecordedForwardHasEveryLayerAndItsOperators) {
  torch::manual_seed(0);
  PPRNet net(testing::tiny_config());
  net->eval();
  torch::NoGradGuard ng;
  const auto x = testing::random_cloud(1, 64, 3);
  const Profile p = record_profile([&] { net->forward(x); }, 0);
  std::vector<std::string> names;
  for (const auto& l : p.layers) names.push_back(l.name);
  EXPECT_EQ(names, (std::vector<std::string>{"sa1", "sa2", "fp1", "fp0", "heads"}));
  EXPECT_NE(row(p.ops, "pprnet::ball_query"), nullptr);
  EXPECT_NE(row(p.ops, "pprnet::furthest_point_sample"), nullptr);
  EXPECT_EQ(row(p.ops, "pprnet::furthest_point_sample")->calls, 2);  // one per level
  EXPECT_GT(p.operator_ms, 0);
  EXPECT_LE(p.operator_ms, p.wall_ms * 1.01);
  double layers = 0;
  for (const auto& l : p.layers) layers += l.ms;
  EXPECT_LE(layers, p.wall_ms * 1.01);
  // An exception stops the profiler: a later recording still works.
  EXPECT_THROW(record_profile([] { throw std::runtime_error("x"); }), std::runtime_error);
  EXPECT_FALSE(record_profile([&] { net->forward(x); }).layers.empty());
}

}  // namespace
}  // namespace pprnet::model
