// The bin removal of a dataset's scenes (data/scene_crop.h).
#include "data/test_util.h"
#include "data/tiny_dataset.h"
#include "pprnet/core/error.h"
#include "pprnet/data/scene_crop.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

namespace pprnet::data {
namespace {

using testing::TempDir;

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(ParseBox, ReadsSixNumbersAndRefusesTrailingText) {
  const auto b = parse_box("-0.1,-0.2,0.005,0.1,0.2,0.3");
  EXPECT_DOUBLE_EQ(b.min().z(), 0.005);
  EXPECT_DOUBLE_EQ(b.max().y(), 0.2);
  EXPECT_NE(message_of([] { parse_box("0,0,0,1.0abc,1,1"); }).find("'1.0abc'"), std::string::npos);
  EXPECT_FALSE(message_of([] { parse_box("0,0,0,1,1"); }).empty());
  EXPECT_FALSE(message_of([] { parse_box("0,0,1,1,1,0"); }).empty());
  EXPECT_FALSE(message_of([] { parse_box("0,0,0,nan,1,1"); }).empty());
}

class SceneCropperTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("pprnet_scene_crop");
    testing::make_tiny_dataset(dir_->sub("d"), /*scenes=*/3, /*max_instances=*/3, /*seed=*/4, 96);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static TempDir* dir_;
};
TempDir* SceneCropperTest::dir_ = nullptr;

TEST_F(SceneCropperTest, EmptyBinCropKeepsThePartsAndDropsMostOfTheBin) {
  const SileaneDataset ds(dir_->sub("d"));
  const std::string scene = ds.scene_names().back();
  ASSERT_FALSE(ds.empty_depth_path(scene).empty()) << "the generator writes empty/";
  SceneCropper cropper(ds, CropSpec{});
  const SceneCrop& c = cropper.for_scene(scene);
  EXPECT_EQ(c.options.mode, cloud::CropOptions::Mode::ReferenceDepth);
  const DepthImage depth = ds.read_depth(scene);
  const Image16 seg = ds.read_segmentation(scene);
  const auto kept = cloud::depth_to_cloud(depth, ds.camera(), c.options);
  const auto all = cloud::depth_to_cloud(depth, ds.camera());
  size_t part_all = 0, part_kept = 0;
  for (int32_t p : all.pixel) part_all += seg.data[size_t(p)] > 0;
  for (int32_t p : kept.pixel) part_kept += seg.data[size_t(p)] > 0;
  ASSERT_GT(part_all, 0u);
  EXPECT_GT(part_kept, 0.9 * part_all);
  const size_t bg_all = all.size() - part_all, bg_kept = kept.size() - part_kept;
  EXPECT_LT(bg_kept, 0.25 * bg_all) << bg_kept << " of " << bg_all << " background points kept";
}

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The one scene loader: files (predict --depth), bytes (serve) and the
// dataset (predict --dataset) give the same camera, depth and crop.
TEST_F(SceneCropperTest, OneLoaderFromFilesFromMemoryAndFromTheDataset) {
  const SileaneDataset ds(dir_->sub("d"));
  const std::string scene = ds.scene_names().back();
  const std::string empty = ds.empty_depth_path(scene);
  ASSERT_FALSE(empty.empty());
  const std::string camera = (testing::fs::path(dir_->sub("d")) / "camera_params.txt").string();
  CropSpec spec;  // empty-bin
  spec.empty_bin_file = empty;
  const SceneInput files = load_scene_input(ds.depth_path(scene), camera, spec);
  const SceneInput mem = scene_input_from_memory(file_bytes(ds.depth_path(scene)), ds.camera(),
                                                 spec, file_bytes(empty));
  SceneCropper cropper(ds, CropSpec{});  // the dataset's own capture of the scene's cycle
  const SceneInput from_ds = cropper.load(scene);
  for (const SceneInput* in : {&files, &mem, &from_ds}) {
    EXPECT_EQ(in->camera.width, ds.camera().width);
    EXPECT_EQ(in->depth.data, from_ds.depth.data);
    EXPECT_EQ(in->crop.options.mode, cloud::CropOptions::Mode::ReferenceDepth);
    EXPECT_DOUBLE_EQ(in->crop.options.reference_margin, from_ds.crop.options.reference_margin);
  }
  const size_t kept = cloud::depth_to_cloud(from_ds.depth, from_ds.camera, from_ds.crop.options).size();
  EXPECT_EQ(cloud::depth_to_cloud(files.depth, files.camera, files.crop.options).size(), kept);
  EXPECT_EQ(cloud::depth_to_cloud(mem.depth, mem.camera, mem.crop.options).size(), kept);
  EXPECT_LT(kept, cloud::depth_to_cloud(from_ds.depth, from_ds.camera).size());

  // A crop outlives what made it: the copy's options still point at a live reference.
  SceneCrop copy;
  {
    SceneInput tmp = load_scene_input(ds.depth_path(scene), camera, spec);
    copy = tmp.crop;
  }
  EXPECT_EQ(cloud::depth_to_cloud(files.depth, files.camera, copy.options).size(), kept);

  // What a crop needs and does not have is named, with how to give it.
  CropSpec eb;
  EXPECT_NE(message_of([&] { load_scene_input(ds.depth_path(scene), camera, eb); })
                .find("--empty-bin"),
            std::string::npos);
  CropSpec box;
  box.kind = cloud::CropKind::BinBox;
  EXPECT_NE(message_of([&] { load_scene_input(ds.depth_path(scene), camera, box); })
                .find("--bin-box"),
            std::string::npos);
  CropSpec none;
  none.kind = cloud::CropKind::None;
  EXPECT_NE(message_of([&] {
              load_scene_input(ds.depth_path(scene), camera, none, ds.segmentation_path(scene));
            }).find("oracle-segmentation"),
            std::string::npos);
  CropSpec oracle;
  oracle.kind = cloud::CropKind::OracleSegmentation;
  EXPECT_NE(load_scene_input(ds.depth_path(scene), camera, oracle, ds.segmentation_path(scene))
                .crop.segmentation(),
            nullptr);
  // Bytes of another size: named as the client knows them.
  io::write_png16(dir_->sub("small.PNG"), Image16(8, 6, 1, 1000));
  const std::string small = file_bytes(dir_->sub("small.PNG"));
  EXPECT_NE(message_of([&] { scene_input_from_memory(small, ds.camera(), none); })
                .find("the depth PNG"),
            std::string::npos);
  EXPECT_NE(message_of([&] {
              scene_input_from_memory(file_bytes(ds.depth_path(scene)), ds.camera(), spec, small);
            }).find("the empty-bin PNG"),
            std::string::npos);
}

TEST_F(SceneCropperTest, EveryKindAndItsErrors) {
  const SileaneDataset ds(dir_->sub("d"));
  const std::string scene = ds.scene_names().front();
  CropSpec none;
  none.kind = cloud::CropKind::None;
  EXPECT_EQ(SceneCropper(ds, none).for_scene(scene).options.mode, cloud::CropOptions::Mode::None);
  CropSpec oracle;
  oracle.kind = cloud::CropKind::OracleSegmentation;
  SceneCropper oc(ds, oracle);
  EXPECT_NE(oc.for_scene(scene).segmentation(), nullptr);
  CropSpec box;
  box.kind = cloud::CropKind::BinBox;
  const std::string nobox = message_of([&] { SceneCropper(ds, box); });
  EXPECT_NE(nobox.find("no box"), std::string::npos) << nobox;
  EXPECT_NE(nobox.find("--bin-box"), std::string::npos) << nobox;
  // A bad margin is refused when the cropper is made, before any scene is read.
  CropSpec far;
  far.reference_margin = 0.5;
  EXPECT_NE(message_of([&] { SceneCropper(ds, far); }).find("margin 0.5"), std::string::npos);
  // An empty-bin file of another camera's size.
  const std::string small = dir_->sub("small.PNG");
  io::write_png16(small, Image16(8, 6, 1, 1000));
  CropSpec wrong;
  wrong.empty_bin_file = small;
  EXPECT_NE(message_of([&] { SceneCropper(ds, wrong); }).find("same camera"), std::string::npos);
  // A dataset without empty-bin images: a clear error naming the scene, no fall-back.
  testing::fs::remove_all(testing::fs::path(dir_->sub("d")) / "empty");
  SceneCropper missing(ds, CropSpec{});
  const std::string m = message_of([&] { missing.for_scene(scene); });
  EXPECT_NE(m.find(scene), std::string::npos) << m;
  EXPECT_NE(m.find("empty-bin"), std::string::npos) << m;
}

}  // namespace
}  // namespace pprnet::data
