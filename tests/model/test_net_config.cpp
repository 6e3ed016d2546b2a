// NetConfig: presets, JSON round trip, validation errors, MAC counts.
#include "pprnet/core/error.h"
#include "pprnet/model/net_config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace pprnet::model {
namespace {

using ::testing::HasSubstr;

TEST(NetConfig, PaperPresetIsTheSpecMsgNetwork) {
  const NetConfig c = paper_preset();
  EXPECT_EQ(c.npoints, 16384);
  ASSERT_EQ(c.sa.size(), 4u);
  EXPECT_EQ(c.sa[0].npoint, 4096);
  EXPECT_EQ(c.sa[3].npoint, 64);
  EXPECT_EQ(c.sa[1].radius, (std::vector<double>{30, 45, 60}));
  EXPECT_EQ(c.sa[3].radius, (std::vector<double>{120, 160, 240}));
  EXPECT_EQ(c.sa[2].mlps[2], (std::vector<int64_t>{128, 128, 256}));
  EXPECT_EQ(c.sa[3].out_channels(), 1536);
  EXPECT_EQ(c.fp[3], (std::vector<int64_t>{512, 512}));
  EXPECT_EQ(c.fp[0], (std::vector<int64_t>{128, 128, 128}));
  EXPECT_EQ(c.feature_dim(), 128);
  EXPECT_EQ(c.input_scale, 1000.0);
}

TEST(NetConfig, WidePresetIsTheFastNetworkTwiceAsWide) {
  const NetConfig f = fast_preset(3), w = wide_preset(3);
  EXPECT_EQ(w.preset, "wide");
  EXPECT_EQ(w.npoints, f.npoints);
  ASSERT_EQ(w.sa.size(), f.sa.size());
  for (size_t l = 0; l < w.sa.size(); ++l) {
    EXPECT_EQ(w.sa[l].npoint, f.sa[l].npoint);
    EXPECT_EQ(w.sa[l].radius, f.sa[l].radius);
    EXPECT_EQ(w.sa[l].nsample, f.sa[l].nsample);
    EXPECT_EQ(w.sa[l].out_channels(), 2 * f.sa[l].out_channels()) << "level " << l;
  }
  ASSERT_EQ(w.fp.size(), f.fp.size());
  for (size_t l = 0; l < w.fp.size(); ++l)
    for (size_t i = 0; i < w.fp[l].size(); ++i) EXPECT_EQ(w.fp[l][i], 2 * f.fp[l][i]);
  EXPECT_EQ(w.feature_dim(), 2 * f.feature_dim());
  EXPECT_EQ(w.translation_head, (std::vector<int64_t>{128, 128}));
  EXPECT_EQ(w.visibility_head, (std::vector<int64_t>{64, 64}));
  EXPECT_EQ(preset_by_name("wide", 3).sa[0].mlps, w.sa[0].mlps);
  // Doubling both sides of a layer multiplies its MACs by 4; a level's first
  // layer also reads 3 coordinates (sa0's reads only those): a little less.
  const double ratio = static_cast<double>(count_macs(w, w.npoints).total()) /
                       static_cast<double>(count_macs(f, f.npoints).total());
  EXPECT_GT(ratio, 3.0);
  EXPECT_LT(ratio, 4.0);
}

TEST(NetConfig, JsonRoundTripKeepsEveryField) {
  for (const auto& name : preset_names()) {
    NetConfig c = preset_by_name(name, 3);
    c.input_feature_dims = 2;
    c.bn_momentum = 0.25;
    const nlohmann::json j = to_json(c);
    const NetConfig d = net_config_from_json(nlohmann::json::parse(j.dump()));
    EXPECT_EQ(to_json(d), j) << name;
    EXPECT_EQ(d.num_classes, 3);
  }
}

TEST(NetConfig, RotationOutputRoundTripsDefaultsToEulerAndSetsTheHeadWidth) {
  NetConfig c = fast_preset();
  EXPECT_EQ(c.rotation_output, "euler");
  EXPECT_EQ(c.rotation_output_dims(), 3);
  const double euler_macs = count_macs(c, 4096).heads;
  c.rotation_output = "6d";
  EXPECT_EQ(c.rotation_output_dims(), 6);
  EXPECT_GT(count_macs(c, 4096).heads, euler_macs);
  nlohmann::json j = to_json(c);
  EXPECT_EQ(net_config_from_json(j).rotation_output, "6d");
  j["rotation_output"] = "quat";
  EXPECT_EQ(net_config_from_json(j).rotation_output_dims(), 4);
  // A configuration written before the option existed is the paper's Euler head.
  j.erase("rotation_output");
  EXPECT_EQ(net_config_from_json(j).rotation_output, "euler");
  j["rotation_output"] = "axis-angle";
  try {
    net_config_from_json(j, "cfg.json");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("cfg.json"));
    EXPECT_THAT(e.what(), HasSubstr("axis-angle"));
  }
}

TEST(NetConfig, ConfidenceHeadIsOptionalRoundTripsAndIsCounted) {
  NetConfig c = fast_preset();
  EXPECT_FALSE(c.has_confidence_head());  // the presets have none
  const double heads = count_macs(c, 4096).heads;
  c.confidence_head = kConfidenceHeadWidths;
  // By hand: (F + 3 + 3 + 1) → 64 → 64 → 1 per point, F = 128.
  EXPECT_DOUBLE_EQ(count_macs(c, 4096).heads - heads,
                   4096.0 * ((128 + 7) * 64 + 64 * 64 + 64 * 1));
  nlohmann::json j = to_json(c);
  EXPECT_EQ(net_config_from_json(j).confidence_head, kConfidenceHeadWidths);
  // A configuration written before the head existed has none.
  j.erase("confidence_head");
  EXPECT_FALSE(net_config_from_json(j).has_confidence_head());
  j["confidence_head"] = {64, 0};
  try {
    net_config_from_json(j, "cfg.json");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("confidence_head"));
  }
}

TEST(NetConfig, UnknownPresetListsTheKnownOnes) {
  try {
    preset_by_name("huge");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("huge"));
    EXPECT_THAT(e.what(), HasSubstr("paper"));
  }
}

TEST(NetConfig, ValidationNamesTheField) {
  nlohmann::json j = to_json(fast_preset());
  j["sa"][1]["radius"] = {30.0, 40.0};  // two radii, one nsample
  try {
    net_config_from_json(j, "cfg.json");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("cfg.json"));
    EXPECT_THAT(e.what(), HasSubstr("sa[1]"));
  }
  j = to_json(fast_preset());
  j["sa"][2]["npoint"] = 100000;
  EXPECT_THROW(net_config_from_json(j), Error);
  j = to_json(fast_preset());
  j.erase("fp");
  try {
    net_config_from_json(j);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("'fp'"));
  }
  j = to_json(fast_preset());
  j["num_classes"] = "two";
  EXPECT_THROW(net_config_from_json(j), Error);
}

TEST(NetConfig, MacCountOfASmallNetworkByHand) {
  NetConfig c;
  c.npoints = 100;
  c.num_classes = 2;
  SALevel s;
  s.npoint = 10;
  s.radius = {1.0};
  s.nsample = {4};
  s.mlps = {{8, 16}};
  c.sa = {s};
  c.fp = {{12}};
  c.semantic_head = {5};
  c.translation_head = {6};
  c.rotation_head = {7};
  c.visibility_head = {};
  c.validate();
  const MacCount m = count_macs(c, 100);
  EXPECT_DOUBLE_EQ(m.sa, 10.0 * 4 * (3 * 8 + 8 * 16));
  EXPECT_DOUBLE_EQ(m.fp, 100.0 * (16 + 0) * 12);
  // semantic 12→5→2, then heads see 12+2 = 14 channels.
  EXPECT_DOUBLE_EQ(m.heads, 100.0 * ((12 * 5 + 5 * 2) + (14 * 6 + 6 * 3) + (14 * 7 + 7 * 3) + 14));
  EXPECT_DOUBLE_EQ(m.total(), m.sa + m.fp + m.heads);
}

// As run, a level whose grouped input (3 + C) is at least as wide as its first
// layer runs that layer per input point (plus the centres' 3 coordinates),
// the rest per neighbour slot; a narrower one is counted as nominal.
TEST(NetConfig, MacCountAsRunProjectsTheWideLevelsFirst) {
  NetConfig c;
  c.npoints = 100;
  c.num_classes = 1;
  SALevel a;  // grouped input 3 < 8: grouped first
  a.npoint = 20;
  a.radius = {1.0};
  a.nsample = {4};
  a.mlps = {{8, 16}};
  SALevel b;  // grouped input 16 + 3 = 19 ≥ 10: projected first
  b.npoint = 5;
  b.radius = {2.0};
  b.nsample = {6};
  b.mlps = {{10, 12}};
  c.sa = {a, b};
  c.fp = {{12}, {12}};
  c.validate();
  ASSERT_EQ(a.out_channels(), 16);
  const MacCount nominal = count_macs(c, 100), run = count_macs(c, 100, MacMode::AsRun);
  EXPECT_DOUBLE_EQ(nominal.sa, 20.0 * 4 * (3 * 8 + 8 * 16) + 5.0 * 6 * (19 * 10 + 10 * 12));
  EXPECT_DOUBLE_EQ(run.sa, 20.0 * 4 * (3 * 8 + 8 * 16) +
                               (20.0 * 19 * 10 + 5.0 * 3 * 10 + 5.0 * 6 * 10 * 12));
  // FP: level 1 (12 coarse channels ≥ 12) projects them at its 5 known
  // points and its 16 skip channels at its 20; level 0 (12 ≥ 12, no skip
  // features) at its 20 known points instead of 100.
  EXPECT_DOUBLE_EQ(nominal.fp, 20.0 * 28 * 12 + 100.0 * 12 * 12);
  EXPECT_DOUBLE_EQ(run.fp, (5.0 * 12 * 12 + 20.0 * 16 * 12) + 20.0 * 12 * 12);
  EXPECT_DOUBLE_EQ(run.heads, nominal.heads);
  EXPECT_FALSE(projects_before_gather(3, {8, 16}));
  EXPECT_TRUE(projects_before_gather(19, {10, 12}));
  EXPECT_TRUE(projects_before_gather(10, {10, 12}));
}

TEST(NetConfig, FastPresetIsMuchCheaperThanPaper) {
  const double paper = count_macs(paper_preset(), 16384).total();
  const double fast = count_macs(fast_preset(), 4096).total();
  EXPECT_GT(paper, 10e9);  // ≈ 11.6 G MACs (docs/model.md)
  EXPECT_LT(fast * 10, paper);
}

}  // namespace
}  // namespace pprnet::model
