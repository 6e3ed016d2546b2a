#include "infer/infer_test_util.h"
#include "pprnet/baseline/run_dataset.h"
#include "pprnet/core/error.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/io/scene_io.h"

#include <gtest/gtest.h>

namespace pprnet::baseline {
namespace {

namespace fs = std::filesystem;

TEST(PpfOnDataset, WritesOneResultsFilePerSceneInsideTheTote) {
  const fs::path root = infer::testing::temp_root("ppf_run");
  const std::string data = (root / "data").string();
  infer::testing::make_tiny_dataset(data, /*scenes=*/2, /*max_instances=*/2, /*seed=*/9);
  PpfRunOptions o;
  o.dataset_dir = data;
  o.out_dir = (root / "results").string();
  o.ppf.model_points = 300;
  o.ppf.max_results = 5;
  o.progress = false;
  o.crop.kind = cloud::CropKind::BinBox;  // no box given: the tote's
  const PpfRunReport r = run_ppf_on_dataset(o);
  EXPECT_EQ(r.scenes, 2);
  EXPECT_FALSE(r.used_floor_only);  // the tote comes from dataset.json
  EXPECT_NEAR(r.box_world.max().x(), 0.15 - o.wall_margin, 1e-12);
  const auto scenes = eval::load_scenes(data + "/gt", o.out_dir, eval::MissingResults::Error);
  ASSERT_EQ(scenes.size(), 2u);
  for (const auto& s : scenes) {
    EXPECT_LE(s.results.size(), 5u);
    for (const auto& d : s.results) {
      EXPECT_EQ(d.class_id, 0);
      EXPECT_TRUE(is_rotation(d.T_world_obj.R, 1e-4));
    }
  }
  o.dataset_dir = (root / "missing").string();
  EXPECT_THROW(run_ppf_on_dataset(o), Error);
  fs::remove_all(root);
}

}  // namespace
}  // namespace pprnet::baseline
