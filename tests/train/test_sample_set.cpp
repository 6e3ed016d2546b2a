// Training samples are cropped the way inference crops (train/sample_set.h).
#include "data/tiny_dataset.h"
#include "pprnet/core/error.h"
#include "pprnet/data/dataset.h"
#include "pprnet/train/sample_set.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <unistd.h>
#include <vector>

namespace pprnet::train {
namespace {

namespace fs = std::filesystem;

class SampleSetCrop : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("pprnet_sample_set_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    data::testing::make_tiny_dataset((root_ / "data").string(), 4, 4, 6, 96);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static SampleSetOptions opts(cloud::CropKind k) {
    SampleSetOptions o;
    o.num_points = 256;
    o.cache_points = 512;
    o.crop = k;
    o.uncropped_fraction = 0;
    o.progress = false;
    o.threads = 1;
    return o;
  }
  static fs::path root_;
};
fs::path SampleSetCrop::root_;

// Counts background points (instance −1) and checks their labels.
size_t background_points(const cloud::Sample& s) {
  size_t n = 0;
  for (size_t i = 0; i < s.num_points(); ++i) {
    if (s.instance[i] >= 0) continue;
    ++n;
    EXPECT_EQ(s.visibility[i], 0.0f);  // the network learns to reject them
  }
  return n;
}

TEST_F(SampleSetCrop, EmptyBinSamplesKeepSomeBackgroundOracleNone) {
  const std::string data = (root_ / "data").string();
  const SampleSet oracle(data, (root_ / "c").string(), opts(cloud::CropKind::OracleSegmentation));
  const SampleSet empty(data, (root_ / "c").string(), opts(cloud::CropKind::EmptyBin));
  const SampleSet none(data, (root_ / "c").string(), opts(cloud::CropKind::None));
  EXPECT_NE(oracle.cache_dir(), empty.cache_dir());  // the crop is part of the cache key
  EXPECT_NE(empty.cache_dir(), none.cache_dir());
  ASSERT_EQ(oracle.size(), 4u);
  ASSERT_EQ(empty.size(), 4u);
  size_t bg_oracle = 0, bg_empty = 0, bg_none = 0;
  for (size_t i = 0; i < 4; ++i) {
    bg_oracle += background_points(oracle.get(i, 1, nullptr));
    bg_empty += background_points(empty.get(i, 1, nullptr));
    bg_none += background_points(none.get(i, 1, nullptr));
  }
  EXPECT_EQ(bg_oracle, 0u);
  const size_t total = 4 * 256;
  EXPECT_GT(bg_empty, 0u);  // some floor noise is left for the network to reject
  // The empty-bin crop removes most of the bin: the parts' share of the
  // sampled points is several times that of an uncropped sample.
  EXPECT_GT(total - bg_empty, 2 * (total - bg_none)) << bg_empty << " vs " << bg_none;
}

// Tiled training: a sample is drawn from a window a quarter of the scene's
// area plus margins, and the points outside its core are input only.
TEST_F(SampleSetCrop, TiledSamplesComeFromAWindowWithItsMarginInputOnly) {
  const std::string data = (root_ / "data").string();
  SampleSetOptions o = opts(cloud::CropKind::OracleSegmentation);
  const SampleSet whole(data, (root_ / "c").string(), o);
  o.tiles = 2;
  o.tile_margin = 0.005;
  const SampleSet tiled(data, (root_ / "c").string(), o);
  EXPECT_EQ(tiled.cache_dir(), whole.cache_dir());  // applied per sample, not cached
  EXPECT_DOUBLE_EQ(tiled.tile_margin(), 0.005);
  auto extent = [](const cloud::Sample& s) {
    float x0 = 1e9f, x1 = -1e9f, y0 = 1e9f, y1 = -1e9f;
    for (const auto& p : s.xyz) {
      x0 = std::min(x0, p.x()), x1 = std::max(x1, p.x());
      y0 = std::min(y0, p.y()), y1 = std::max(y1, p.y());
    }
    return (x1 - x0) * (y1 - y0);
  };
  size_t ignored = 0, labelled = 0;
  for (size_t i = 0; i < tiled.size(); ++i) {
    const cloud::Sample a = whole.get(i, 3, nullptr), b = tiled.get(i, 3, nullptr);
    ASSERT_EQ(b.num_points(), 256u);
    EXPECT_LT(extent(b), 0.8 * extent(a));
    for (size_t k = 0; k < a.num_points(); ++k)
      EXPECT_NE(a.instance[k], cloud::kIgnoredInstance);
    for (size_t k = 0; k < b.num_points(); ++k) {
      ignored += b.instance[k] == cloud::kIgnoredInstance ? 1 : 0;
      labelled += b.instance[k] >= 0 ? 1 : 0;
    }
  }
  EXPECT_GT(ignored, 0u);
  EXPECT_GT(labelled, 0u);
  // A margin of a micrometre: the window is the core, nothing is input only.
  o.tile_margin = 1e-6;
  const SampleSet thin(data, (root_ / "c").string(), o);
  size_t thin_ignored = 0;
  for (size_t i = 0; i < thin.size(); ++i) {
    const cloud::Sample b = thin.get(i, 3, nullptr);
    for (size_t k = 0; k < b.num_points(); ++k)
      thin_ignored += b.instance[k] == cloud::kIgnoredInstance ? 1 : 0;
  }
  EXPECT_LE(thin_ignored, 2u);
  // The default margin is half the largest diameter (10 × the threshold).
  o.tile_margin = 0;
  const SampleSet dflt(data, (root_ / "c").string(), o);
  EXPECT_NEAR(dflt.tile_margin(), 5 * whole.poseutils()[0].distance_threshold, 1e-12);
  o.tiles = 0;
  EXPECT_THROW(SampleSet(data, (root_ / "c").string(), o), Error);
}

bool same_points(const cloud::Sample& a, const cloud::Sample& b) {
  if (a.num_points() != b.num_points()) return false;
  for (size_t i = 0; i < a.num_points(); ++i)
    if (a.xyz[i].x() != b.xyz[i].x() || a.xyz[i].y() != b.xyz[i].y() ||
        a.xyz[i].z() != b.xyz[i].z())
      return false;
  return true;
}

TEST_F(SampleSetCrop, SeveralFoldersAreOneSetEachCachedApart) {
  // A second folder of the same part whose scenes have the same names
  // (the same prefix) but another seed: the names must not collide.
  const std::string a = (root_ / "data").string(), b = (root_ / "data_b").string();
  data::testing::make_tiny_dataset(b, 3, 4, 7, 96);
  const auto o = opts(cloud::CropKind::EmptyBin);
  const std::string cache = (root_ / "multi").string();
  const SampleSet one(a, cache, o);
  const SampleSet both(std::vector<std::string>{a, b}, cache, o);
  ASSERT_EQ(one.size(), 4u);
  ASSERT_EQ(both.size(), 7u);
  for (size_t i = 0; i < both.size(); ++i) EXPECT_EQ(both.folder_of(i), i < 4 ? 0u : 1u) << i;
  EXPECT_EQ(both.scene(0), both.scene(4));  // equal names, different scenes
  EXPECT_FALSE(same_points(both.get(0, 1, nullptr), both.get(4, 1, nullptr)));
  // A folder's samples do not depend on the folders beside it.
  for (size_t i = 0; i < 4; ++i)
    EXPECT_TRUE(same_points(one.get(i, 3, nullptr), both.get(i, 3, nullptr))) << i;
  // The order given changes the set's order, not a folder's cache.
  const SampleSet rev(std::vector<std::string>{b, a}, cache, o);
  ASSERT_EQ(rev.size(), 7u);
  EXPECT_EQ(rev.folder_of(0), 0u);
  for (size_t i = 0; i < 3; ++i)
    EXPECT_TRUE(same_points(rev.get(i, 5, nullptr), both.get(4 + i, 5, nullptr))) << i;
  EXPECT_THROW(SampleSet(std::vector<std::string>{a, b, a}, cache, o), Error);
  EXPECT_THROW(SampleSet(std::vector<std::string>{}, cache, o), Error);
}

TEST_F(SampleSetCrop, MinInstancesKeepsTheFullerScenesWithTheirOwnSamples) {
  const std::string data = (root_ / "data").string();
  const data::SileaneDataset ds(data);
  const auto o = opts(cloud::CropKind::EmptyBin);
  const std::string cache = (root_ / "fuller").string();
  const SampleSet all(data, cache, o);
  for (int k : {1, 2, 3, 4}) {
    auto ok = o;
    ok.min_instances = k;
    const SampleSet fuller(data, cache, ok);
    EXPECT_EQ(fuller.cache_dir(), all.cache_dir());  // a filter, not another preprocessing
    // Exactly the scenes whose ground truth holds k or more parts, in the
    // dataset's order, each with the sample it has in the whole set.
    std::vector<std::string> want;
    for (const auto& n : ds.scene_names())
      if (static_cast<int>(ds.read_ground_truth(n).size()) >= k) want.push_back(n);
    ASSERT_EQ(fuller.size(), want.size()) << k;
    for (size_t i = 0; i < want.size(); ++i) {
      EXPECT_EQ(fuller.scene(i), want[i]) << k;
      size_t j = 0;
      while (all.scene(j) != want[i]) ++j;
      EXPECT_TRUE(same_points(fuller.get(i, 9, nullptr), all.get(j, 9, nullptr))) << want[i];
    }
  }
  // The tiny cycle fills the bin with 1…4 bricks: k = 4 keeps fewer scenes.
  auto four = o;
  four.min_instances = 4;
  EXPECT_LT(SampleSet(data, cache, four).size(), all.size());
  // More than any scene holds: one error naming the option; negative: refused.
  auto none = o;
  none.min_instances = 1000;
  try {
    const SampleSet s(data, cache, none);
    ADD_FAILURE() << "a set of no scene was made";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--min-instances"), std::string::npos) << e.what();
  }
  none.min_instances = -1;
  EXPECT_THROW(SampleSet(data, cache, none), Error);
}

TEST_F(SampleSetCrop, FoldersOfOtherClassesAreRefusedByName) {
  const std::string a = (root_ / "data").string(), w = (root_ / "washers").string();
  data::testing::make_tiny_dataset(w, 1, 3, 9, 96, "washer");
  try {
    const SampleSet s(std::vector<std::string>{a, w}, (root_ / "multi").string(),
                      opts(cloud::CropKind::EmptyBin));
    ADD_FAILURE() << "a folder of washers joined a set of bricks";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(w), std::string::npos) << m;
    EXPECT_NE(m.find("classes"), std::string::npos) << m;
  }
}

TEST_F(SampleSetCrop, MissingEmptyBinImagesAreAnErrorNotAFallBack) {
  const fs::path copy = root_ / "no_empty";
  fs::copy(root_ / "data", copy, fs::copy_options::recursive);
  fs::remove_all(copy / "empty");
  try {
    SampleSet s(copy.string(), (root_ / "c2").string(), opts(cloud::CropKind::EmptyBin));
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("empty-bin"), std::string::npos) << e.what();
  }
  SampleSetOptions box = opts(cloud::CropKind::BinBox);
  EXPECT_THROW(SampleSet(copy.string(), (root_ / "c3").string(), box), Error);
}

TEST(UncroppedShare, IsAStableHashOfNameAndSeed) {
  int n = 0;
  const int N = 4000;
  for (int i = 0; i < N; ++i) n += scene_is_uncropped("scene_" + std::to_string(i), 7, 0.25);
  EXPECT_NEAR(double(n) / N, 0.25, 0.03);
  EXPECT_EQ(scene_is_uncropped("scene_0001_003", 7, 0.25),
            scene_is_uncropped("scene_0001_003", 7, 0.25));
  EXPECT_FALSE(scene_is_uncropped("scene_0001_003", 7, 0.0));
  EXPECT_TRUE(scene_is_uncropped("scene_0001_003", 7, 1.0));
}

}  // namespace
}  // namespace pprnet::train
