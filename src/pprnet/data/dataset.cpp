#include "pprnet/data/dataset.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/poseutils_io.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <system_error>

namespace pprnet::data {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kManifestName = "dataset.json";
constexpr const char* kFormatName = "pprnet-sileane";
// The dataset's own entries (removed by ExistingOutput::kOverwrite).
const char* const kLayoutEntries[] = {
    "depth",    "depth_gt",       "segmentation",      "gt",           "objects", "rgb",
    "mesh.ply", "poseutils.json", "camera_params.txt", "dataset.json", "empty",   "empty_gt"};
const char* const kImageFolders[] = {"depth", "depth_gt", "segmentation"};

std::string join(const std::string& a, const std::string& b) { return (fs::path(a) / b).string(); }

void make_dirs(const std::string& path) {
  std::error_code ec;
  fs::create_directories(path, ec);
  PPRNET_CHECK(!ec && fs::is_directory(path), "{}: cannot create folder ({})", path,
               ec ? ec.message() : "exists and is not a folder");
}

bool is_regular(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

void rename_or_throw(const std::string& from, const std::string& to) {
  if (std::rename(from.c_str(), to.c_str()) != 0)
    fail("{}: cannot rename {} into place ({})", to, from, std::strerror(errno));
}

void remove_quietly(const std::string& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

bool valid_name_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '-' || c == '.';
}

// What differs between two manifests (for the append error message).
std::string first_difference(const DatasetManifest& a, const DatasetManifest& b) {
  if (a.format_version != b.format_version)
    return fmt::format("format_version {} vs {}", a.format_version, b.format_version);
  if (a.seed != b.seed) return fmt::format("seed {} vs {}", a.seed, b.seed);
  if (a.classes != b.classes)
    return fmt::format("classes {} vs {}", json(a.classes).dump(), json(b.classes).dump());
  if (a.generator != b.generator)
    return fmt::format("generator \"{}\" vs \"{}\"", a.generator, b.generator);
  if (a.scenes != b.scenes) return "scene list";
  if (a.options != b.options) {
    for (auto it = a.options.begin(); it != a.options.end(); ++it) {
      const auto o = b.options.find(it.key());
      if (o == b.options.end() || *o != it.value())
        return fmt::format("option \"{}\": {} vs {}", it.key(), it.value().dump(),
                           o == b.options.end() ? std::string("(absent)") : o->dump());
    }
    return "options";
  }
  return "";
}

}  // namespace

// ---------------------------------------------------------------------------
// Manifest
// ---------------------------------------------------------------------------

json DatasetManifest::to_json() const {
  json j = json::object();
  j["format"] = kFormatName;
  j["format_version"] = format_version;
  j["generator"] = generator;
  j["seed"] = seed;
  j["options"] = options;
  j["classes"] = classes;
  j["num_scenes"] = num_scenes;
  if (!scenes.empty()) j["scenes"] = scenes;
  return j;
}

DatasetManifest DatasetManifest::from_json(const json& j, const std::string& where) {
  DatasetManifest m;
  const auto& fmt_name = io::field(j, "format", where);
  PPRNET_CHECK(fmt_name.is_string() && fmt_name.get<std::string>() == kFormatName,
               "{}: field \"format\" is {}, expected \"{}\"", where, fmt_name.dump(), kFormatName);
  const auto& ver = io::field(j, "format_version", where);
  PPRNET_CHECK(ver.is_number_integer(), "{}: field \"format_version\" is not an integer", where);
  m.format_version = ver.get<int>();
  PPRNET_CHECK(m.format_version >= 1 && m.format_version <= kDatasetFormatVersion,
               "{}: format_version {} is not supported (this build reads 1…{})", where,
               m.format_version, kDatasetFormatVersion);
  if (j.contains("generator")) {
    PPRNET_CHECK(j["generator"].is_string(), "{}: field \"generator\" is not a string", where);
    m.generator = j["generator"].get<std::string>();
  }
  const auto& seed = io::field(j, "seed", where);
  PPRNET_CHECK(seed.is_number_unsigned() || (seed.is_number_integer() && seed.get<int64_t>() >= 0),
               "{}: field \"seed\" is not a non-negative integer", where);
  m.seed = seed.get<uint64_t>();
  if (j.contains("options")) {
    PPRNET_CHECK(j["options"].is_object(), "{}: field \"options\" is not an object", where);
    m.options = j["options"];
  }
  const auto& classes = io::field(j, "classes", where);
  PPRNET_CHECK(classes.is_array() && !classes.empty(),
               "{}: field \"classes\" is not a non-empty list", where);
  for (size_t i = 0; i < classes.size(); ++i) {
    PPRNET_CHECK(classes[i].is_string() && !classes[i].get<std::string>().empty(),
                 "{}: classes[{}] is not a non-empty string", where, i);
    m.classes.push_back(classes[i].get<std::string>());
  }
  const auto& n = io::field(j, "num_scenes", where);
  PPRNET_CHECK(n.is_number_integer() && n.get<int64_t>() >= 0,
               "{}: field \"num_scenes\" is not a non-negative integer", where);
  m.num_scenes = n.get<int64_t>();
  if (j.contains("scenes")) {
    PPRNET_CHECK(j["scenes"].is_array(), "{}: field \"scenes\" is not a list", where);
    for (const auto& s : j["scenes"]) {
      PPRNET_CHECK(s.is_string(), "{}: an entry of \"scenes\" is not a string", where);
      m.scenes.push_back(s.get<std::string>());
    }
  }
  return m;
}

bool DatasetManifest::same_generation(const DatasetManifest& o) const {
  return first_difference(*this, o).empty();
}

const char* to_string(ExistingOutput e) {
  switch (e) {
    case ExistingOutput::kRefuse:
      return "refuse";
    case ExistingOutput::kAppend:
      return "append";
    case ExistingOutput::kOverwrite:
      return "overwrite";
  }
  return "?";
}

bool is_dataset_folder(const std::string& dir) {
  if (is_regular(join(dir, kManifestName))) return true;
  std::error_code ec;
  const std::string gt = join(dir, "gt");
  if (!fs::is_directory(gt, ec)) return false;
  for (const auto& e : fs::directory_iterator(gt, ec))
    if (e.path().extension() == ".json") return true;
  return false;
}

void check_scene_name(const std::string& name) {
  PPRNET_CHECK(!name.empty(), "scene name is empty");
  PPRNET_CHECK(name[0] != '.', "scene name \"{}\" starts with '.' (reserved for temporary files)",
               name);
  for (char c : name)
    PPRNET_CHECK(valid_name_char(c),
                 "scene name \"{}\" has the character '{}' (allowed: letters, digits, _ - .)", name,
                 c);
}

// ---------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------

SileaneDatasetWriter::SileaneDatasetWriter(std::string dir, DatasetManifest manifest,
                                           const std::vector<DatasetObject>& objects,
                                           const Camera& camera, ExistingOutput existing)
    : dir_(std::move(dir)), manifest_(std::move(manifest)), camera_(camera) {
  PPRNET_CHECK(!dir_.empty(), "output folder: empty path");
  camera_.validate("dataset camera");
  PPRNET_CHECK(!objects.empty(), "{}: a dataset needs at least one object", dir_);
  PPRNET_CHECK(objects.size() == manifest_.classes.size(),
               "{}: {} objects but the manifest lists {} classes", dir_, objects.size(),
               manifest_.classes.size());
  for (size_t i = 0; i < objects.size(); ++i) {
    PPRNET_CHECK(objects[i].name == manifest_.classes[i],
                 "{}: object {} is named \"{}\" but the manifest's class {} is \"{}\"", dir_, i,
                 objects[i].name, i, manifest_.classes[i]);
    check_scene_name(objects[i].name);  // same character rules for object folders
    PPRNET_CHECK(!objects[i].mesh.empty(), "{}: object \"{}\" has an empty mesh", dir_,
                 objects[i].name);
  }
  for (const auto& s : manifest_.scenes) check_scene_name(s);

  std::error_code ec;
  if (fs::exists(dir_, ec)) {
    PPRNET_CHECK(fs::is_directory(dir_, ec), "{}: exists and is not a folder", dir_);
  }
  if (is_dataset_folder(dir_)) {
    const std::string mpath = join(dir_, kManifestName);
    switch (existing) {
      case ExistingOutput::kRefuse:
        fail(
            "{}: already holds a dataset; use --append to continue it (complete scenes are "
            "kept) or --force to replace it",
            dir_);
      case ExistingOutput::kAppend: {
        PPRNET_CHECK(is_regular(mpath),
                     "{}: holds a dataset without {} (not written by pprnet); cannot append to "
                     "it (--force replaces it)",
                     dir_, kManifestName);
        const DatasetManifest old = DatasetManifest::from_json(io::read_json_file(mpath), mpath);
        const std::string diff = first_difference(old, manifest_);
        PPRNET_CHECK(diff.empty(),
                     "{}: cannot append: the dataset there was generated differently ({}); use "
                     "the same options, another folder, or --force",
                     dir_, diff);
        manifest_.num_scenes = std::max(manifest_.num_scenes, old.num_scenes);
        break;
      }
      case ExistingOutput::kOverwrite:
        for (const char* entry : kLayoutEntries) {
          const std::string p = join(dir_, entry);
          fs::remove_all(p, ec);
          PPRNET_CHECK(!ec, "{}: cannot remove ({})", p, ec.message());
        }
        break;
    }
  }

  make_dirs(dir_);
  for (const char* sub : kImageFolders) make_dirs(join(dir_, sub));
  make_dirs(join(dir_, "gt"));
  make_dirs(join(dir_, "empty"));
  make_dirs(join(dir_, "empty_gt"));
  for (const auto& obj : objects) {
    const std::string odir = join(join(dir_, "objects"), obj.name);
    make_dirs(odir);
    io::write_mesh_ply(join(odir, "mesh.ply"), obj.mesh);
    io::write_poseutils(join(odir, "poseutils.json"), obj.poseutils);
    io::write_json_file(join(odir, "object.json"), obj.description);
  }
  if (objects.size() == 1) {
    io::write_mesh_ply(join(dir_, "mesh.ply"), objects[0].mesh);
    io::write_poseutils(join(dir_, "poseutils.json"), objects[0].poseutils);
  }
  io::write_camera_params(join(dir_, "camera_params.txt"), camera_);
  io::write_json_file(join(dir_, kManifestName), manifest_.to_json());
}

bool SileaneDatasetWriter::has_scene(const std::string& name) const {
  return is_regular(join(join(dir_, "gt"), name + ".json"));
}

void SileaneDatasetWriter::write_scene(const SceneRecord& s) const {
  check_scene_name(s.name);
  const auto check_size = [&](int w, int h, const char* what) {
    PPRNET_CHECK(w == camera_.width && h == camera_.height,
                 "scene {}: {} image is {}x{}, the dataset camera is {}x{}", s.name, what, w, h,
                 camera_.width, camera_.height);
  };
  check_size(s.depth.width, s.depth.height, "depth");
  check_size(s.depth_gt.width, s.depth_gt.height, "depth_gt");
  check_size(s.segmentation.width, s.segmentation.height, "segmentation");

  struct Pending {
    std::string tmp, final_path;
  };
  std::vector<Pending> files;
  const auto pending = [&](const char* sub, const std::string& file) {
    const std::string folder = join(dir_, sub);
    files.push_back({join(folder, "." + file + ".tmp"), join(folder, file)});
    return files.back();
  };
  try {
    const std::string png = s.name + ".PNG";
    const Pending depth = pending("depth", png);
    io::write_png16(depth.tmp,
                    io::encode_depth_image(s.depth, camera_.clip_start, camera_.clip_end));
    if (after_temp_file) after_temp_file(depth.final_path);
    const Pending depth_gt = pending("depth_gt", png);
    io::write_png16(depth_gt.tmp,
                    io::encode_depth_image(s.depth_gt, camera_.clip_start, camera_.clip_end));
    if (after_temp_file) after_temp_file(depth_gt.final_path);
    const Pending seg = pending("segmentation", png);
    io::write_png16(seg.tmp, s.segmentation);
    if (after_temp_file) after_temp_file(seg.final_path);
    const Pending gt = pending("gt", s.name + ".json");
    io::write_file_atomic(gt.tmp, io::ground_truth_to_json(s.gt).dump() + "\n");
    if (after_temp_file) after_temp_file(gt.final_path);
    // Images first, the gt file last: the scene is complete only when it exists.
    for (const auto& f : files) rename_or_throw(f.tmp, f.final_path);
  } catch (...) {
    for (const auto& f : files) remove_quietly(f.tmp);
    throw;
  }
}

bool SileaneDatasetWriter::has_empty(const std::string& name) const {
  return is_regular(join(join(dir_, "empty"), name + ".PNG")) &&
         is_regular(join(join(dir_, "empty_gt"), name + ".PNG"));
}

void SileaneDatasetWriter::write_empty(const std::string& name, const DepthImage& depth,
                                       const DepthImage& depth_gt) const {
  check_scene_name(name);
  for (const DepthImage* d : {&depth, &depth_gt})
    PPRNET_CHECK(d->width == camera_.width && d->height == camera_.height,
                 "empty bin {}: image is {}x{}, the dataset camera is {}x{}", name, d->width,
                 d->height, camera_.width, camera_.height);
  const std::string file = name + ".PNG";
  const std::string a_tmp = join(join(dir_, "empty"), "." + file + ".tmp");
  const std::string b_tmp = join(join(dir_, "empty_gt"), "." + file + ".tmp");
  try {
    io::write_png16(a_tmp, io::encode_depth_image(depth, camera_.clip_start, camera_.clip_end));
    io::write_png16(b_tmp, io::encode_depth_image(depth_gt, camera_.clip_start, camera_.clip_end));
    // The ideal image first: has_empty() needs both, the noisy one completes the pair.
    rename_or_throw(b_tmp, join(join(dir_, "empty_gt"), file));
    rename_or_throw(a_tmp, join(join(dir_, "empty"), file));
  } catch (...) {
    remove_quietly(a_tmp);
    remove_quietly(b_tmp);
    throw;
  }
}

// ---------------------------------------------------------------------------
// Reader
// ---------------------------------------------------------------------------

SileaneDataset::SileaneDataset(std::string dir) : dir_(std::move(dir)) {
  std::error_code ec;
  PPRNET_CHECK(fs::is_directory(dir_, ec), "{}: not a folder", dir_);
  const std::string cam = join(dir_, "camera_params.txt");
  PPRNET_CHECK(is_regular(cam), "{}: no camera_params.txt (not a Siléane-layout dataset)", dir_);
  camera_ = io::read_camera_params(cam);
  const std::string mpath = join(dir_, kManifestName);
  if (is_regular(mpath)) {
    manifest_ = DatasetManifest::from_json(io::read_json_file(mpath), mpath);
    classes_ = manifest_->classes;
  } else {
    std::string stem = fs::path(dir_).filename().string();
    if (stem.empty()) stem = fs::path(dir_).parent_path().filename().string();
    classes_ = {stem.empty() ? std::string("object") : stem};
  }
  const std::string gt = join(dir_, "gt");
  if (fs::is_directory(gt, ec)) {
    for (const auto& e : fs::directory_iterator(gt, ec)) {
      const std::string file = e.path().filename().string();
      if (file.empty() || file[0] == '.' || e.path().extension() != ".json") continue;
      if (!e.is_regular_file(ec)) continue;
      scenes_.push_back(e.path().stem().string());
    }
    PPRNET_CHECK(!ec, "{}: cannot list ({})", gt, ec.message());
  }
  std::sort(scenes_.begin(), scenes_.end());
}

bool SileaneDataset::has_scene(const std::string& name) const {
  return std::binary_search(scenes_.begin(), scenes_.end(), name);
}

PoseUtils SileaneDataset::poseutils(int class_id) const {
  PPRNET_CHECK(class_id >= 0 && class_id < num_classes(), "{}: class {} out of range (0…{})", dir_,
               class_id, num_classes() - 1);
  const std::string own = join(join(join(dir_, "objects"), classes_[class_id]), "poseutils.json");
  if (is_regular(own)) return io::read_poseutils(own);
  const std::string top = join(dir_, "poseutils.json");
  PPRNET_CHECK(class_id == 0 && num_classes() == 1 && is_regular(top),
               "{}: no poseutils.json for class {} (\"{}\"): looked for {}", dir_, class_id,
               classes_[class_id], own);
  return io::read_poseutils(top);
}

std::string SileaneDataset::mesh_path(int class_id) const {
  PPRNET_CHECK(class_id >= 0 && class_id < num_classes(), "{}: class {} out of range (0…{})", dir_,
               class_id, num_classes() - 1);
  const std::string own = join(join(join(dir_, "objects"), classes_[class_id]), "mesh.ply");
  if (is_regular(own) || num_classes() > 1) return own;
  return join(dir_, "mesh.ply");
}

std::string SileaneDataset::image_path(const char* sub, const std::string& scene) const {
  const std::string folder = join(dir_, sub);
  const std::string upper = join(folder, scene + ".PNG");
  if (is_regular(upper)) return upper;
  const std::string lower = join(folder, scene + ".png");
  if (is_regular(lower)) return lower;
  return upper;  // missing: the reader's error names the expected file
}

std::string SileaneDataset::depth_path(const std::string& s) const {
  return image_path("depth", s);
}
std::string SileaneDataset::depth_gt_path(const std::string& s) const {
  return image_path("depth_gt", s);
}
std::string SileaneDataset::segmentation_path(const std::string& s) const {
  return image_path("segmentation", s);
}
std::string SileaneDataset::gt_path(const std::string& s) const {
  return join(join(dir_, "gt"), s + ".json");
}

namespace {
void check_image_size(const Image16& img, const Camera& cam, const std::string& path) {
  PPRNET_CHECK(img.width == cam.width && img.height == cam.height,
               "{}: image is {}x{}, camera_params.txt says {}x{}", path, img.width, img.height,
               cam.width, cam.height);
}

// "<prefix>_CCCC_KKK" -> "<prefix>_CCCC" (the cycle); anything else unchanged.
std::string cycle_stem(const std::string& scene) {
  const auto us = scene.rfind('_');
  if (us == std::string::npos || us == 0 || us + 1 == scene.size()) return scene;
  for (size_t i = us + 1; i < scene.size(); ++i)
    if (scene[i] < '0' || scene[i] > '9') return scene;
  return scene.substr(0, us);
}

std::string existing_png(const std::string& folder, const std::string& stem) {
  for (const char* ext : {".PNG", ".png"}) {
    const std::string p = join(folder, stem + ext);
    if (is_regular(p)) return p;
  }
  return {};
}
}  // namespace

std::string SileaneDataset::empty_depth_path(const std::string& scene, bool ideal) const {
  const std::string sub = ideal ? "empty_gt" : "empty";
  const std::string folder = join(dir_, sub);
  for (const std::string& stem : {cycle_stem(scene), scene, std::string("empty")}) {
    std::string p = existing_png(folder, stem);
    if (!p.empty()) return p;
  }
  return existing_png(dir_, sub);  // DIR/empty.PNG (DIR/empty_gt.PNG): one for every scene
}

std::optional<DepthImage> SileaneDataset::read_empty_depth(const std::string& scene,
                                                           bool ideal) const {
  const std::string p = empty_depth_path(scene, ideal);
  if (p.empty()) return std::nullopt;
  const Image16 img = io::read_png16(p, camera_.width, camera_.height);
  check_image_size(img, camera_, p);
  return io::decode_depth_image(img, camera_.clip_start, camera_.clip_end);
}

Image16 SileaneDataset::read_depth_raw(const std::string& scene) const {
  const std::string p = depth_path(scene);
  Image16 img = io::read_png16(p, camera_.width, camera_.height);
  check_image_size(img, camera_, p);
  return img;
}

DepthImage SileaneDataset::read_depth(const std::string& scene) const {
  return io::decode_depth_image(read_depth_raw(scene), camera_.clip_start, camera_.clip_end);
}

DepthImage SileaneDataset::read_depth_gt(const std::string& scene) const {
  const std::string p = depth_gt_path(scene);
  Image16 img = io::read_png16(p, camera_.width, camera_.height);
  check_image_size(img, camera_, p);
  return io::decode_depth_image(img, camera_.clip_start, camera_.clip_end);
}

Image16 SileaneDataset::read_segmentation(const std::string& scene) const {
  const std::string p = segmentation_path(scene);
  Image16 img = io::read_png16(p, camera_.width, camera_.height);
  check_image_size(img, camera_, p);
  return img;
}

std::vector<GtInstance> SileaneDataset::read_ground_truth(const std::string& scene) const {
  return io::read_ground_truth(gt_path(scene));
}

SceneRecord SileaneDataset::read_scene(const std::string& scene) const {
  SceneRecord r;
  r.name = scene;
  r.depth = read_depth(scene);
  if (is_regular(depth_gt_path(scene))) r.depth_gt = read_depth_gt(scene);
  r.segmentation = read_segmentation(scene);
  r.gt = read_ground_truth(scene);
  return r;
}

}  // namespace pprnet::data
