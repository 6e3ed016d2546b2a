// infer/settings_json.h: one parser for a model's inference.json and a
// request's "options" — each key sets its field, given options win, and bad
// files or values are one error naming the source and the key.
#include "pprnet/infer/settings_json.h"

#include "../test_errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;
using pprnet::infer::PredictOptions;

namespace {

fs::path temp_model_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("pprnet_settings_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

}  // namespace

TEST(SettingsJson, EveryKeySetsItsField) {
  const json j = {{"visibility_threshold", 0.35}, {"min_members", 7},  {"min_bin_freq", 5},
                  {"bandwidth", 0.012},           {"passes", 3},       {"score", "visibility"},
                  {"confidence_select", 0.25},    {"min_confidence", 0.1}, {"icp", true},
                  {"icp_starts", 5},              {"icp_accept", "cost"},
                  {"icp_crop", "sphere"},         {"tiles", 3},        {"tile_margin", 0.04}};
  ASSERT_EQ(j.size(), pprnet::infer::settings_keys().size()) << "a key without a test";
  std::vector<std::string> applied;
  const PredictOptions o = pprnet::infer::apply_options_json(j, PredictOptions(), "t", {}, {}, &applied);
  EXPECT_FLOAT_EQ(o.visibility_threshold, 0.35f);
  EXPECT_EQ(o.min_members, 7);
  EXPECT_EQ(o.min_bin_freq, 5);
  EXPECT_DOUBLE_EQ(o.bandwidth, 0.012);
  EXPECT_EQ(o.network_passes, 3);
  EXPECT_EQ(o.score, pprnet::cluster::InstanceScore::Visibility);
  EXPECT_DOUBLE_EQ(o.confidence_fraction, 0.25);
  EXPECT_FLOAT_EQ(o.min_confidence, 0.1f);
  EXPECT_TRUE(o.icp);
  EXPECT_EQ(o.icp_starts, 5);
  EXPECT_EQ(o.icp_accept, pprnet::infer::IcpAccept::kCost);
  EXPECT_EQ(o.icp_crop, pprnet::infer::IcpCrop::kSphere);
  EXPECT_EQ(o.tiles, 3);
  EXPECT_DOUBLE_EQ(o.tile_margin, 0.04);
  EXPECT_EQ(applied, pprnet::infer::settings_keys());
  EXPECT_EQ(pprnet::infer::settings_as_flags({"min_bin_freq", "score"}, o),
            "--min-bin-freq 5 --score visibility");
}

TEST(SettingsJson, ToJsonRoundTripsEveryKey) {
  // Random settings → JSON → parsed onto the defaults: the same settings.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    PredictOptions o;
    o.visibility_threshold = std::uniform_int_distribution<int>(0, 100)(rng) / 100.0f;
    o.min_members = std::uniform_int_distribution<int64_t>(1, 200)(rng);
    o.min_bin_freq = std::uniform_int_distribution<int>(1, 80)(rng);
    o.bandwidth = std::uniform_real_distribution<double>(0, 0.1)(rng);
    o.network_passes = std::uniform_int_distribution<int64_t>(1, 64)(rng);
    o.score = pprnet::cluster::find_instance_score(
                  pprnet::cluster::instance_score_names()[trial % pprnet::cluster::instance_score_names().size()])
                  .value();
    o.confidence_fraction = std::uniform_int_distribution<int>(1, 100)(rng) / 100.0;
    o.min_confidence = std::uniform_int_distribution<int>(0, 100)(rng) / 100.0f;
    o.icp = trial % 2 == 1;
    o.icp_starts = std::uniform_int_distribution<int>(1, pprnet::infer::kMaxIcpStarts)(rng);
    o.icp_accept = trial % 3 == 0 ? pprnet::infer::IcpAccept::kCost : pprnet::infer::IcpAccept::kInliers;
    o.icp_crop = trial % 5 < 2 ? pprnet::infer::IcpCrop::kSphere : pprnet::infer::IcpCrop::kMembers;
    // Within the batch limit: passes × tiles² ≤ 256.
    const int max_tiles = static_cast<int>(std::sqrt(256.0 / static_cast<double>(o.network_passes)));
    o.tiles = std::uniform_int_distribution<int>(1, std::min(8, max_tiles))(rng);
    o.tile_margin = std::uniform_real_distribution<double>(0, 0.2)(rng);
    const json j = pprnet::infer::settings_to_json(o);
    ASSERT_EQ(j.size(), pprnet::infer::settings_keys().size());
    const PredictOptions b = pprnet::infer::apply_options_json(j, PredictOptions(), "t");
    EXPECT_EQ(b.visibility_threshold, o.visibility_threshold);
    EXPECT_EQ(b.min_members, o.min_members);
    EXPECT_EQ(b.min_bin_freq, o.min_bin_freq);
    EXPECT_EQ(b.bandwidth, o.bandwidth);
    EXPECT_EQ(b.network_passes, o.network_passes);
    EXPECT_EQ(b.score, o.score);
    EXPECT_EQ(b.confidence_fraction, o.confidence_fraction);
    EXPECT_EQ(b.min_confidence, o.min_confidence);
    EXPECT_EQ(b.icp, o.icp);
    EXPECT_EQ(b.icp_starts, o.icp_starts);
    EXPECT_EQ(b.icp_accept, o.icp_accept);
    EXPECT_EQ(b.icp_crop, o.icp_crop);
    EXPECT_EQ(b.tiles, o.tiles);
    EXPECT_EQ(b.tile_margin, o.tile_margin);
  }
  PredictOptions o;
  o.visibility_threshold = 0.35f;
  EXPECT_EQ(pprnet::infer::settings_to_json(o)["visibility_threshold"].dump(), "0.35");
}

TEST(SettingsJson, SkippedKeysKeepTheCallersValue) {
  PredictOptions base;
  base.min_bin_freq = 20;
  base.visibility_threshold = 0.2f;
  std::vector<std::string> applied;
  const PredictOptions o = pprnet::infer::apply_options_json(
      {{"min_bin_freq", 5}, {"visibility_threshold", 0.35}}, base, "t", {"min_bin_freq"}, {}, &applied);
  EXPECT_EQ(o.min_bin_freq, 20);
  EXPECT_FLOAT_EQ(o.visibility_threshold, 0.35f);
  EXPECT_EQ(applied, std::vector<std::string>{"visibility_threshold"});
}

TEST(SettingsJson, BadValuesAreOneErrorNamingSourceAndKey) {
  const std::vector<std::pair<json, std::string>> cases = {
      {{{"min_members", -5}}, "min_members -5"},
      {{{"min_members", 2.5}}, "min_members 2.5"},
      {{{"min_bin_freq", 0}}, "min_bin_freq 0"},
      {{{"bandwidth", -1}}, "bandwidth -1"},
      {{{"passes", 65}}, "passes 65"},
      {{{"tiles", 0}}, "tiles 0 is not an integer in [1, 8]"},
      {{{"tiles", 2.5}}, "tiles 2.5"},
      {{{"tile_margin", -0.01}}, "tile_margin -0.01"},
      {{{"passes", 64}, {"tiles", 3}}, "576 network samples per scene; at most 256"},
      {{{"score", "best"}}, "score \"best\" is not one of"},
      {{{"score", 1}}, "score 1"},
      {{{"confidence_select", 1.5}}, "confidence_select 1.5 is not a fraction in (0, 1]"},
      {{{"confidence_select", 0}}, "confidence_select 0"},
      {{{"min_confidence", 2}}, "min_confidence 2"},
      {{{"visibility_threshold", "high"}}, "visibility_threshold \"high\""},
      {{{"icp", 1}}, "icp 1"},
      {{{"icp_starts", 0}}, "icp_starts 0 is not an integer in [1, 7]"},
      {{{"icp_starts", 8}}, "icp_starts 8"},
      {{{"icp_accept", "best"}}, "icp_accept \"best\" is not one of"},
      {{{"icp_crop", "box"}}, "icp_crop \"box\" is not one of"},
      {{{"min_bin_frequency", 5}}, "unknown option \"min_bin_frequency\""},
  };
  for (const auto& [j, msg] : cases)
    EXPECT_ERROR_WITH(pprnet::infer::apply_options_json(j, PredictOptions(), "SRC"), "SRC: ", msg);
  EXPECT_ERROR_WITH(pprnet::infer::apply_options_json(json(3), PredictOptions(), "SRC"), "SRC",
                    "object");
}

TEST(ModelSettings, NoFileIsNoSettings) {
  const fs::path d = temp_model_dir("none");
  EXPECT_FALSE(pprnet::infer::load_model_settings(d / "model.ckpt").has_value());
  fs::remove_all(d);
}

TEST(ModelSettings, FileBesideTheCheckpointAppliesExceptGivenKeys) {
  const fs::path d = temp_model_dir("apply");
  write(d / "inference.json",
        R"J({"chosen_on": "validation heaps (seed 12)", "val_ap": 0.84, "min_members": 10,
            "visibility_threshold": 0.35, "score": "agreement", "confidence_select": 0.5,
            "min_bin_freq": 5})J");
  const auto s = pprnet::infer::load_model_settings(d / "model.ckpt");
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->file, d / "inference.json");
  std::vector<std::string> applied;
  const PredictOptions o =
      pprnet::infer::apply_model_settings(*s, PredictOptions(), {"visibility_threshold"}, &applied);
  EXPECT_EQ(o.min_members, 10);
  EXPECT_EQ(o.min_bin_freq, 5);
  EXPECT_DOUBLE_EQ(o.confidence_fraction, 0.5);
  EXPECT_FLOAT_EQ(o.visibility_threshold, PredictOptions().visibility_threshold);
  EXPECT_EQ(applied, (std::vector<std::string>{"min_members", "min_bin_freq", "score", "confidence_select"}));
  fs::remove_all(d);
}

TEST(ModelSettings, BadFilesAreRefusedAtLoadNamingTheFile) {
  const fs::path d = temp_model_dir("bad");
  const std::string f = (d / "inference.json").string();
  write(d / "inference.json", R"J({"min_bin_freq": "five"})J");
  EXPECT_ERROR_WITH(pprnet::infer::load_model_settings(d / "model.ckpt"), f, "min_bin_freq \"five\"");
  write(d / "inference.json", R"J({"visibility": 0.2})J");
  EXPECT_ERROR_WITH(pprnet::infer::load_model_settings(d / "model.ckpt"), f, "unknown option \"visibility\"");
  write(d / "inference.json", R"J([0.2])J");
  EXPECT_ERROR_WITH(pprnet::infer::load_model_settings(d / "model.ckpt"), f, "object");
  write(d / "inference.json", "{\"min_members\": 10,");
  EXPECT_ERROR_WITH(pprnet::infer::load_model_settings(d / "model.ckpt"), "inference.json");
  fs::remove_all(d);
}

TEST(ModelSettings, ShippedModelsFilesAreValid) {
  // Every model in models/ must load with its own file (a typo there would
  // otherwise surface only when a user runs the model).
  const fs::path models = fs::path(PPRNET_SOURCE_DIR) / "models";
  int seen = 0;
  for (const auto& e : fs::directory_iterator(models))
    if (fs::is_regular_file(e.path() / "inference.json")) {
      EXPECT_NO_THROW((void)pprnet::infer::load_model_settings(e.path() / "model.ckpt")) << e.path();
      ++seen;
    }
  EXPECT_GE(seen, 1);
}
