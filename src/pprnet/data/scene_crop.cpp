#include "pprnet/data/scene_crop.h"

#include "pprnet/core/error.h"

#include <cmath>

#include <algorithm>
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

cloud::EmptyBin read_empty_bin(const std::string& path, const Camera& cam, int median_radius) {
  const Image16 raw = io::read_png16(path);
  PPRNET_CHECK(raw.width == cam.width && raw.height == cam.height && raw.channels == 1,
               "empty-bin depth {} is {}x{} but the camera is {}x{}: it must be a capture of the "
               "same camera",
               path, raw.width, raw.height, cam.width, cam.height);
  const DepthImage d = io::decode_depth_image(raw, cam.clip_start, cam.clip_end);
  const bool any = std::any_of(d.data.begin(), d.data.end(), [](float z) { return z > 0; });
  PPRNET_CHECK(any, "empty-bin depth {} holds no depth at all", path);
  return cloud::make_empty_bin({&d}, median_radius);
}

SceneCropper::SceneCropper(const SileaneDataset& ds, CropSpec spec) : ds_(ds), spec_(std::move(spec)) {
  using K = cloud::CropKind;
  if (spec_.kind == K::BinBox)
    PPRNET_CHECK(!spec_.box_world.isEmpty(), "crop bin-box: no box given (--bin-box x0,y0,z0,x1,y1,z1)");
  PPRNET_CHECK(spec_.reference_margin >= 0 && spec_.reference_margin < 0.1,
               "empty-bin margin {} m outside [0, 0.1)", spec_.reference_margin);
  if (spec_.kind == K::EmptyBin && !spec_.empty_bin_file.empty()) {
    reference_ = read_empty_bin(spec_.empty_bin_file, ds_.camera(), spec_.reference_median_radius);
    reference_path_ = spec_.empty_bin_file;
  }
}

const SceneCrop& SceneCropper::for_scene(const std::string& scene) {
  using K = cloud::CropKind;
  crop_ = SceneCrop{};
  switch (spec_.kind) {
    case K::None: break;
    case K::BinBox:
      crop_.options.mode = cloud::CropOptions::Mode::BinBox;
      crop_.options.box_world = spec_.box_world;
      break;
    case K::OracleSegmentation:
      crop_.options.mode = cloud::CropOptions::Mode::Segmentation;
      crop_.seg = ds_.read_segmentation(scene);
      break;
    case K::EmptyBin: {
      if (spec_.empty_bin_file.empty()) {
        const std::string p = ds_.empty_depth_path(scene);
        PPRNET_CHECK(!p.empty(),
                     "scene {}: the dataset has no empty-bin image for it ({}/empty/); give "
                     "--empty-bin FILE, or another --crop (none, bin-box)",
                     scene, ds_.dir());
        if (p != reference_path_) {
          reference_ = read_empty_bin(p, ds_.camera(), spec_.reference_median_radius);
          reference_path_ = p;
        }
      }
      crop_.options =
          cloud::empty_bin_crop(reference_, spec_.reference_margin, spec_.reference_sigmas);
      break;
    }
  }
  return crop_;
}

}  // namespace pprnet::data
