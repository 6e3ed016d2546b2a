#include "pprnet/data/scene_crop.h"

#include "pprnet/core/error.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <fmt/format.h>

#include <cmath>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <sstream>
#include <vector>

namespace pprnet::data {

Eigen::AlignedBox3d parse_box(const std::string& text) {
  std::vector<double> v;
  std::stringstream s(text);
  for (std::string tok; std::getline(s, tok, ',');) {
    try {
      size_t used = 0;
      v.push_back(std::stod(tok, &used));
      PPRNET_CHECK(used == tok.size() && std::isfinite(v.back()), "bad number");
    } catch (const std::exception&) {
      fail("bin box '{}': '{}' is not a number (expected x0,y0,z0,x1,y1,z1 in metres)", text, tok);
    }
  }
  PPRNET_CHECK(v.size() == 6, "bin box '{}': expected 6 numbers x0,y0,z0,x1,y1,z1 (metres), got {}",
               text, v.size());
  PPRNET_CHECK(v[0] < v[3] && v[1] < v[4] && v[2] < v[5],
               "bin box '{}': each minimum must be below its maximum", text);
  return Eigen::AlignedBox3d(Vec3(v[0], v[1], v[2]), Vec3(v[3], v[4], v[5]));
}

cloud::EmptyBin empty_bin_from_png(std::string_view bytes, const std::string& where,
                                   const Camera& cam, int median_radius) {
  const Image16 raw = io::decode_png16(bytes, where);
  PPRNET_CHECK(raw.width == cam.width && raw.height == cam.height && raw.channels == 1,
               "empty-bin depth {} is {}x{} but the camera is {}x{}: it must be a capture of the "
               "same camera",
               where, raw.width, raw.height, cam.width, cam.height);
  const DepthImage d = io::decode_depth_image(raw, cam.clip_start, cam.clip_end);
  const bool any = std::any_of(d.data.begin(), d.data.end(), [](float z) { return z > 0; });
  PPRNET_CHECK(any, "empty-bin depth {} holds no depth at all", where);
  return cloud::make_empty_bin({&d}, median_radius);
}

cloud::EmptyBin read_empty_bin(const std::string& path, const Camera& cam, int median_radius) {
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "empty-bin depth {}: cannot open the file", path);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  PPRNET_CHECK(!in.bad(), "empty-bin depth {}: read error", path);
  return empty_bin_from_png(bytes, path, cam, median_radius);
}

namespace {
// The checks a spec passes before any scene is read (also SceneCropper's).
void check_crop_spec(const CropSpec& spec, const std::string& hint) {
  PPRNET_CHECK(spec.reference_margin >= 0 && spec.reference_margin < 0.1,
               "empty-bin margin {} m outside [0, 0.1)", spec.reference_margin);
  if (spec.kind == cloud::CropKind::BinBox)
    PPRNET_CHECK(!spec.box_world.isEmpty(), "crop bin-box: no box given{}",
                 hint.empty() ? "" : " (" + hint + ")");
}

const char* hint_of(cloud::CropKind k) {
  switch (k) {
    case cloud::CropKind::EmptyBin: return "give --empty-bin PNG";
    case cloud::CropKind::BinBox: return "give --bin-box x0,y0,z0,x1,y1,z1";
    case cloud::CropKind::OracleSegmentation: return "give --seg PNG";
    default: return "";
  }
}
}  // namespace

SceneCrop make_scene_crop(const CropSpec& spec, std::shared_ptr<const cloud::EmptyBin> reference,
                          Image16 seg, const std::string& hint) {
  using K = cloud::CropKind;
  auto how = [&](const char* what) {
    return hint.empty() ? std::string(what) : fmt::format("{} ({})", what, hint);
  };
  check_crop_spec(spec, hint);
  SceneCrop c;
  switch (spec.kind) {
    case K::None: break;
    case K::BinBox:
      c.options.mode = cloud::CropOptions::Mode::BinBox;
      c.options.box_world = spec.box_world;
      break;
    case K::OracleSegmentation:
      PPRNET_CHECK(!seg.empty(), "crop oracle-segmentation: {}", how("no segmentation image"));
      c.options.mode = cloud::CropOptions::Mode::Segmentation;
      c.seg = std::move(seg);
      break;
    case K::EmptyBin:
      PPRNET_CHECK(reference != nullptr, "crop empty-bin: {}", how("no empty-bin image"));
      c.reference = std::move(reference);
      c.options = cloud::empty_bin_crop(*c.reference, spec.reference_margin, spec.reference_sigmas);
      break;
  }
  return c;
}

SceneInput load_scene_input(const std::string& depth_png, const std::string& camera_params,
                            const CropSpec& spec, const std::string& seg_png) {
  PPRNET_CHECK(seg_png.empty() || spec.kind == cloud::CropKind::OracleSegmentation,
               "{} is the ground-truth mask: it goes with --crop oracle-segmentation only", seg_png);
  SceneInput in;
  in.camera = io::read_camera_params(camera_params);
  const Image16 raw = io::read_png16(depth_png, in.camera.width, in.camera.height);
  in.depth = io::decode_depth_image(raw, in.camera.clip_start, in.camera.clip_end);
  std::shared_ptr<const cloud::EmptyBin> ref;
  if (spec.kind == cloud::CropKind::EmptyBin && !spec.empty_bin_file.empty())
    ref = std::make_shared<const cloud::EmptyBin>(
        read_empty_bin(spec.empty_bin_file, in.camera, spec.reference_median_radius));
  Image16 seg;
  if (spec.kind == cloud::CropKind::OracleSegmentation && !seg_png.empty())
    seg = io::read_png16(seg_png, in.camera.width, in.camera.height);
  in.crop = make_scene_crop(spec, std::move(ref), std::move(seg), hint_of(spec.kind));
  return in;
}

SceneInput scene_input_from_memory(std::string_view depth_png, const Camera& camera,
                                   const CropSpec& spec,
                                   std::shared_ptr<const cloud::EmptyBin> reference) {
  PPRNET_CHECK(!depth_png.empty(), "the depth PNG is empty");
  SceneInput in;
  in.camera = camera;
  const Image16 raw = io::decode_png16(depth_png, "the depth PNG", camera.width, camera.height);
  in.depth = io::decode_depth_image(raw, camera.clip_start, camera.clip_end);
  in.crop = make_scene_crop(spec, std::move(reference), Image16{});
  return in;
}

SceneInput scene_input_from_memory(std::string_view depth_png, const Camera& camera,
                                   const CropSpec& spec, std::string_view empty_bin_png) {
  PPRNET_CHECK(!depth_png.empty(), "the depth PNG is empty");
  std::shared_ptr<const cloud::EmptyBin> ref;
  if (spec.kind == cloud::CropKind::EmptyBin && !empty_bin_png.empty())
    ref = std::make_shared<const cloud::EmptyBin>(empty_bin_from_png(
        empty_bin_png, "the empty-bin PNG", camera, spec.reference_median_radius));
  return scene_input_from_memory(depth_png, camera, spec, std::move(ref));
}

SceneCropper::SceneCropper(const SileaneDataset& ds, CropSpec spec) : ds_(ds), spec_(std::move(spec)) {
  using K = cloud::CropKind;
  check_crop_spec(spec_, hint_of(spec_.kind));  // before the first scene, not at it
  if (spec_.kind == K::EmptyBin && !spec_.empty_bin_file.empty()) {
    reference_ = std::make_shared<const cloud::EmptyBin>(
        read_empty_bin(spec_.empty_bin_file, ds_.camera(), spec_.reference_median_radius));
    reference_path_ = spec_.empty_bin_file;
  }
}

SceneCrop SceneCropper::for_scene(const std::string& scene) {
  using K = cloud::CropKind;
  Image16 seg;
  if (spec_.kind == K::OracleSegmentation) seg = ds_.read_segmentation(scene);
  if (spec_.kind == K::EmptyBin && spec_.empty_bin_file.empty()) {
    const std::string p = ds_.empty_depth_path(scene);
    PPRNET_CHECK(!p.empty(),
                 "scene {}: the dataset has no empty-bin image for it ({}/empty/); give "
                 "--empty-bin FILE, or another --crop (none, bin-box)",
                 scene, ds_.dir());
    if (p != reference_path_) {
      reference_ = std::make_shared<const cloud::EmptyBin>(
          read_empty_bin(p, ds_.camera(), spec_.reference_median_radius));
      reference_path_ = p;
    }
  }
  return make_scene_crop(spec_, spec_.kind == K::EmptyBin ? reference_ : nullptr, std::move(seg));
}

SceneInput SceneCropper::load(const std::string& scene, bool ideal_depth) {
  SceneInput in;
  in.camera = ds_.camera();
  in.depth = ideal_depth ? ds_.read_depth_gt(scene) : ds_.read_depth(scene);
  in.crop = for_scene(scene);
  return in;
}

}  // namespace pprnet::data
