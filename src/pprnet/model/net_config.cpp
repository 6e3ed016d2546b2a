#include "pprnet/model/net_config.h"

#include "pprnet/core/error.h"

#include <nlohmann/json.hpp>

#include <numeric>

namespace pprnet::model {

int64_t SALevel::out_channels() const {
  int64_t c = 0;
  for (const auto& m : mlps) c += m.empty() ? 0 : m.back();
  return c;
}

namespace {
struct RotationOutput {
  const char* name;
  int64_t dims;
};
constexpr RotationOutput kRotationOutputs[] = {{"euler", 3}, {"6d", 6}, {"quat", 4}};
}  // namespace

std::vector<std::string> rotation_output_names() {
  std::vector<std::string> n;
  for (const auto& r : kRotationOutputs) n.emplace_back(r.name);
  return n;
}

int64_t NetConfig::rotation_output_dims() const {
  for (const auto& r : kRotationOutputs)
    if (rotation_output == r.name) return r.dims;
  fail("net config: rotation_output must be euler, 6d or quat (got \"{}\")", rotation_output);
}

int64_t NetConfig::feature_dim() const {
  return fp.empty() || fp.front().empty() ? 0 : fp.front().back();
}

std::vector<std::string> point_feature_names() { return {"normals"}; }

int64_t point_feature_dims(const std::string& point_features) {
  if (point_features.empty()) return 0;
  if (point_features == "normals") return 3;
  fail("net config: point_features must be \"normals\" or empty (got \"{}\")", point_features);
}

void NetConfig::validate() const {
  PPRNET_CHECK(npoints > 0, "net config: npoints must be > 0 (got {})", npoints);
  PPRNET_CHECK(input_feature_dims >= 0, "net config: input_feature_dims must be >= 0 (got {})",
               input_feature_dims);
  if (!point_features.empty())
    PPRNET_CHECK(input_feature_dims == point_feature_dims(point_features),
                 "net config: point_features \"{}\" needs input_feature_dims {} (got {})",
                 point_features, point_feature_dims(point_features), input_feature_dims);
  PPRNET_CHECK(point_features != "normals" || (normal_neighbours >= 3 && normal_neighbours <= 4096),
               "net config: point_features \"normals\" needs normal_neighbours in [3, 4096] (got "
               "{})",
               normal_neighbours);
  PPRNET_CHECK(num_classes >= 1, "net config: num_classes must be >= 1 (got {})", num_classes);
  PPRNET_CHECK(input_scale > 0, "net config: input_scale must be > 0 (got {})", input_scale);
  PPRNET_CHECK(!sa.empty(), "net config: at least one SA level is needed");
  PPRNET_CHECK(fp.size() == sa.size(),
               "net config: fp must have one entry per SA level ({} SA levels, {} fp entries)",
               sa.size(), fp.size());
  int64_t prev = npoints;
  for (size_t l = 0; l < sa.size(); ++l) {
    const SALevel& s = sa[l];
    PPRNET_CHECK(s.npoint > 0 && s.npoint <= prev,
                 "net config: sa[{}].npoint must be in [1, {}] (got {})", l, prev, s.npoint);
    prev = s.npoint;
    PPRNET_CHECK(!s.radius.empty(), "net config: sa[{}] has no scale", l);
    PPRNET_CHECK(s.radius.size() == s.nsample.size() && s.radius.size() == s.mlps.size(),
                 "net config: sa[{}]: radius ({}), nsample ({}) and mlps ({}) differ in length", l,
                 s.radius.size(), s.nsample.size(), s.mlps.size());
    for (size_t k = 0; k < s.radius.size(); ++k) {
      PPRNET_CHECK(s.radius[k] > 0, "net config: sa[{}].radius[{}] must be > 0 (got {})", l, k,
                   s.radius[k]);
      PPRNET_CHECK(s.nsample[k] > 0, "net config: sa[{}].nsample[{}] must be > 0 (got {})", l, k,
                   s.nsample[k]);
      PPRNET_CHECK(!s.mlps[k].empty(), "net config: sa[{}].mlps[{}] is empty", l, k);
      for (int64_t w : s.mlps[k])
        PPRNET_CHECK(w > 0, "net config: sa[{}].mlps[{}] has a width {} <= 0", l, k, w);
    }
  }
  for (size_t l = 0; l < fp.size(); ++l) {
    PPRNET_CHECK(!fp[l].empty(), "net config: fp[{}] is empty", l);
    for (int64_t w : fp[l]) PPRNET_CHECK(w > 0, "net config: fp[{}] has a width {} <= 0", l, w);
  }
  auto check_head = [](const std::vector<int64_t>& h, const char* name) {
    for (int64_t w : h) PPRNET_CHECK(w > 0, "net config: {} has a width {} <= 0", name, w);
  };
  check_head(semantic_head, "semantic_head");
  check_head(translation_head, "translation_head");
  check_head(rotation_head, "rotation_head");
  check_head(visibility_head, "visibility_head");
  check_head(confidence_head, "confidence_head");
  (void)rotation_output_dims();  // throws on an unknown name
  PPRNET_CHECK(bn_momentum > 0 && bn_momentum <= 1,
               "net config: bn_momentum must be in (0, 1] (got {})", bn_momentum);
  PPRNET_CHECK(bn_eps > 0, "net config: bn_eps must be > 0 (got {})", bn_eps);
}

int64_t confidence_extra_inputs(const NetConfig& c) {
  return 3 + c.rotation_output_dims() + 1;  // offset, rotation parameters, visibility
}

NetConfig paper_preset(int64_t num_classes) {
  NetConfig c;
  c.preset = "paper";
  c.npoints = 16384;
  c.num_classes = num_classes;
  const int64_t npoint[4] = {4096, 1024, 256, 64};
  const std::vector<std::vector<double>> radii = {
      {10, 20, 30}, {30, 45, 60}, {60, 80, 120}, {120, 160, 240}};
  const std::vector<std::vector<int64_t>> mlp = {
      {32, 32, 64}, {64, 64, 128}, {128, 128, 256}, {256, 256, 512}};
  for (int l = 0; l < 4; ++l) {
    SALevel s;
    s.npoint = npoint[l];
    s.radius = radii[l];
    s.nsample.assign(3, 32);
    s.mlps.assign(3, mlp[l]);
    c.sa.push_back(s);
  }
  c.fp = {{128, 128, 128}, {256, 128}, {256, 256}, {512, 512}};
  c.validate();
  return c;
}

NetConfig fast_preset(int64_t num_classes) {
  NetConfig c;
  c.preset = "fast";
  c.npoints = 4096;
  c.num_classes = num_classes;
  // Same centre densities and radii as the paper's levels 2-4 (plus a
  // coarser one), one scale each, narrower MLPs, 16 neighbours.
  const int64_t npoint[4] = {1024, 256, 64, 16};
  const double radius[4] = {30, 60, 120, 240};
  const std::vector<std::vector<int64_t>> mlp = {
      {32, 32, 64}, {64, 64, 128}, {128, 128, 256}, {256, 256, 256}};
  for (int l = 0; l < 4; ++l) {
    SALevel s;
    s.npoint = npoint[l];
    s.radius = {radius[l]};
    s.nsample = {16};
    s.mlps = {mlp[l]};
    c.sa.push_back(s);
  }
  c.fp = {{128, 128}, {128, 128}, {256, 128}, {256, 256}};
  c.semantic_head = {64, 64};
  c.translation_head = {64, 64};
  c.rotation_head = {64, 64};
  c.visibility_head = {32, 32};
  c.validate();
  return c;
}

NetConfig wide_preset(int64_t num_classes) {
  // The fast network's points, centres, radii and neighbours with every
  // layer twice as wide (the heads at the reference's 128): the capacity
  // ablation of issue 11 (docs/model.md, "Width ablation").
  NetConfig c = fast_preset(num_classes);
  c.preset = "wide";
  auto twice = [](std::vector<int64_t>& widths) {
    for (auto& w : widths) w *= 2;
  };
  for (auto& s : c.sa)
    for (auto& m : s.mlps) twice(m);
  for (auto& f : c.fp) twice(f);
  twice(c.semantic_head);
  twice(c.translation_head);
  twice(c.rotation_head);
  twice(c.visibility_head);
  c.validate();
  return c;
}

std::vector<std::string> preset_names() { return {"paper", "fast", "wide"}; }

NetConfig preset_by_name(const std::string& name, int64_t num_classes) {
  if (name == "paper") return paper_preset(num_classes);
  if (name == "fast") return fast_preset(num_classes);
  if (name == "wide") return wide_preset(num_classes);
  fail("unknown network preset '{}' (known: paper, fast, wide)", name);
}

nlohmann::json to_json(const NetConfig& c) {
  nlohmann::json j;
  j["preset"] = c.preset;
  j["npoints"] = c.npoints;
  j["input_feature_dims"] = c.input_feature_dims;
  if (!c.point_features.empty()) {  // absent before
    j["point_features"] = c.point_features;
    j["normal_neighbours"] = c.normal_neighbours;
  }
  j["num_classes"] = c.num_classes;
  j["input_scale"] = c.input_scale;
  j["sa"] = nlohmann::json::array();
  for (const auto& s : c.sa)
    j["sa"].push_back(
        {{"npoint", s.npoint}, {"radius", s.radius}, {"nsample", s.nsample}, {"mlps", s.mlps}});
  j["fp"] = c.fp;
  j["semantic_head"] = c.semantic_head;
  j["translation_head"] = c.translation_head;
  j["rotation_head"] = c.rotation_head;
  j["rotation_output"] = c.rotation_output;
  j["visibility_head"] = c.visibility_head;
  j["confidence_head"] = c.confidence_head;
  j["bn_momentum"] = c.bn_momentum;
  j["bn_eps"] = c.bn_eps;
  return j;
}

namespace {
template <typename T>
T get_field(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) fail("{}: missing field '{}'", where, key);
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception& e) {
    fail("{}: field '{}' has the wrong type ({})", where, key, e.what());
  }
}
template <typename T>
T get_optional(const nlohmann::json& j, const char* key, const T& dflt, const std::string& where) {
  return j.contains(key) ? get_field<T>(j, key, where) : dflt;
}
}  // namespace

NetConfig net_config_from_json(const nlohmann::json& j, const std::string& where) {
  PPRNET_CHECK(j.is_object(), "{}: expected a JSON object", where);
  NetConfig c;
  c.preset = get_optional<std::string>(j, "preset", "custom", where);
  c.npoints = get_field<int64_t>(j, "npoints", where);
  c.input_feature_dims = get_optional<int64_t>(j, "input_feature_dims", 0, where);
  c.point_features = get_optional<std::string>(j, "point_features", "", where);
  if (c.point_features == "normals")
    c.normal_neighbours = get_optional<int64_t>(j, "normal_neighbours", 16, where);
  c.num_classes = get_field<int64_t>(j, "num_classes", where);
  c.input_scale = get_optional<double>(j, "input_scale", 1000.0, where);
  if (!j.contains("sa") || !j["sa"].is_array()) fail("{}: missing list 'sa'", where);
  for (size_t l = 0; l < j["sa"].size(); ++l) {
    const std::string w = fmt::format("{}: sa[{}]", where, l);
    const auto& e = j["sa"][l];
    PPRNET_CHECK(e.is_object(), "{}: expected an object", w);
    SALevel s;
    s.npoint = get_field<int64_t>(e, "npoint", w);
    s.radius = get_field<std::vector<double>>(e, "radius", w);
    s.nsample = get_field<std::vector<int64_t>>(e, "nsample", w);
    s.mlps = get_field<std::vector<std::vector<int64_t>>>(e, "mlps", w);
    c.sa.push_back(std::move(s));
  }
  c.fp = get_field<std::vector<std::vector<int64_t>>>(j, "fp", where);
  c.semantic_head = get_optional(j, "semantic_head", c.semantic_head, where);
  c.translation_head = get_optional(j, "translation_head", c.translation_head, where);
  c.rotation_head = get_optional(j, "rotation_head", c.rotation_head, where);
  c.rotation_output = get_optional(j, "rotation_output", c.rotation_output, where);
  c.visibility_head = get_optional(j, "visibility_head", c.visibility_head, where);
  c.confidence_head = get_optional(j, "confidence_head", c.confidence_head, where);
  c.bn_momentum = get_optional(j, "bn_momentum", c.bn_momentum, where);
  c.bn_eps = get_optional(j, "bn_eps", c.bn_eps, where);
  try {
    c.validate();
  } catch (const Error& e) {
    fail("{}: {}", where, e.what());
  }
  return c;
}

namespace {
double mlp_macs(int64_t cin, const std::vector<int64_t>& widths, double elements) {
  double m = 0;
  for (int64_t w : widths) {
    m += double(cin) * double(w) * elements;
    cin = w;
  }
  return m;
}
}  // namespace

bool projects_before_gather(int64_t grouped_channels, const std::vector<int64_t>& mlp) {
  return !mlp.empty() && grouped_channels >= mlp.front();
}

MacCount count_macs(const NetConfig& c, int64_t npoints, MacMode mode) {
  MacCount r;
  std::vector<int64_t> channels{c.input_feature_dims};  // per level, level 0 = input
  std::vector<int64_t> counts{npoints};
  for (const auto& s : c.sa) {
    const int64_t cin = channels.back() + 3;
    for (size_t k = 0; k < s.mlps.size(); ++k) {
      const double slots = double(s.npoint) * double(s.nsample[k]);
      if (mode == MacMode::AsRun && projects_before_gather(cin, s.mlps[k])) {
        const double w0 = double(s.mlps[k].front());
        r.sa += double(cin) * w0 * double(counts.back()) + 3.0 * w0 * double(s.npoint) +
                mlp_macs(s.mlps[k].front(), {s.mlps[k].begin() + 1, s.mlps[k].end()}, slots);
      } else {
        r.sa += mlp_macs(cin, s.mlps[k], slots);
      }
    }
    channels.push_back(s.out_channels());
    counts.push_back(s.npoint);
  }
  // FP from coarse to fine: level l+1 interpolated onto level l.
  int64_t coarse = channels.back();
  for (int l = int(c.sa.size()) - 1; l >= 0; --l) {
    const int64_t cin = coarse + channels[l];
    if (mode == MacMode::AsRun && projects_before_gather(coarse, c.fp[l])) {
      const double w0 = double(c.fp[l].front());
      r.fp += double(coarse) * w0 * double(counts[l + 1]) +
              double(channels[l]) * w0 * double(counts[l]) +
              mlp_macs(c.fp[l].front(), {c.fp[l].begin() + 1, c.fp[l].end()}, double(counts[l]));
    } else {
      r.fp += mlp_macs(cin, c.fp[l], double(counts[l]));
    }
    coarse = c.fp[l].back();
  }
  const double n = double(npoints);
  int64_t f = c.feature_dim();
  auto head = [&](const std::vector<int64_t>& hidden, int64_t cin, int64_t out) {
    std::vector<int64_t> w = hidden;
    w.push_back(out);
    return mlp_macs(cin, w, n);
  };
  if (c.num_classes > 1) {
    r.heads += head(c.semantic_head, f, c.num_classes);
    f += c.num_classes;
  }
  r.heads += head(c.translation_head, f, 3) + head(c.rotation_head, f, c.rotation_output_dims()) +
             head(c.visibility_head, f, 1);
  if (c.has_confidence_head())
    r.heads += head(c.confidence_head, f + confidence_extra_inputs(c), 1);
  return r;
}

}  // namespace pprnet::model
