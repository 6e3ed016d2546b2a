#include "pprnet/infer/settings_json.h"

#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <map>

namespace pprnet::infer {
namespace {

using nlohmann::json;

struct Key {
  const char* name;
  /// Sets the field from v, or throws with a message that follows "<ctx>: <key> <v> ".
  std::function<void(const json& v, PredictOptions& o)> set;
  /// The field's value as the CLI spells it.
  std::function<std::string(const PredictOptions& o)> show;
  /// The field's value as JSON.
  std::function<json(const PredictOptions& o)> get;
};

[[noreturn]] void bad(const std::string& ctx, const char* key, const json& v, const std::string& why) {
  throw Error(fmt::format("{}: {} {} {}", ctx, key, v.dump(), why));
}

/// A float field as the double its shortest decimal spelling means (0.35f →
/// 0.35, not 0.3499999940395355), so JSON shows what was set.
double shortest(float f) { return std::stod(fmt::format("{}", f)); }

/// A key naming one value of an enum field: `find` maps a name of
/// `names()` to it; shown as the name.
template <class E, class Names>
Key named_key(const char* name, E PredictOptions::*field,
              std::optional<E> (*find)(const std::string&), Names names) {
  return {name,
          [field, find, names](const json& v, PredictOptions& o) {
            const auto e = v.is_string() ? find(v.get<std::string>()) : std::nullopt;
            if (!e)
              throw std::invalid_argument(
                  fmt::format("is not one of \"{}\"", fmt::join(names(), "\", \"")));
            o.*field = *e;
          },
          [field](const PredictOptions& o) { return std::string(to_string(o.*field)); },
          [field](const PredictOptions& o) { return json(std::string(to_string(o.*field))); }};
}

/// An integer field in [lo, hi]; shown as the number.
template <class T>
Key range_key(const char* name, T PredictOptions::*field, int64_t lo, int64_t hi) {
  return {name,
          [field, lo, hi](const json& v, PredictOptions& o) {
            if (!v.is_number_integer() || v.get<int64_t>() < lo || v.get<int64_t>() > hi)
              throw std::invalid_argument(fmt::format("is not an integer in [{}, {}]", lo, hi));
            o.*field = static_cast<T>(v.get<int64_t>());
          },
          [field](const PredictOptions& o) { return fmt::format("{}", o.*field); },
          [field](const PredictOptions& o) { return json(o.*field); }};
}

/// A length field in metres, finite and >= 0; `zero` says what 0 means.
Key metres_key(const char* name, double PredictOptions::*field, const char* zero) {
  return {name,
          [field, zero](const json& v, PredictOptions& o) {
            if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0)
              throw std::invalid_argument(fmt::format("is not a number of metres >= 0 (0: {})", zero));
            o.*field = v.get<double>();
          },
          [field](const PredictOptions& o) { return fmt::format("{}", o.*field); },
          [field](const PredictOptions& o) { return json(o.*field); }};
}

const std::vector<Key>& keys() {
  static const std::vector<Key> k = {
      {"visibility_threshold",
       [](const json& v, PredictOptions& o) {
         if (!v.is_number() || !std::isfinite(v.get<double>())) throw std::invalid_argument("is not a finite number");
         o.visibility_threshold = v.get<float>();
       },
       [](const PredictOptions& o) { return fmt::format("{}", o.visibility_threshold); },
       [](const PredictOptions& o) { return json(shortest(o.visibility_threshold)); }},
      {"min_members",
       [](const json& v, PredictOptions& o) {
         if (!v.is_number_integer() || v.get<int64_t>() < 1) throw std::invalid_argument("is not an integer >= 1");
         o.min_members = v.get<int64_t>();
       },
       [](const PredictOptions& o) { return fmt::format("{}", o.min_members); },
       [](const PredictOptions& o) { return json(o.min_members); }},
      {"min_bin_freq",
       [](const json& v, PredictOptions& o) {
         if (!v.is_number_integer() || v.get<int64_t>() < 1 || v.get<int64_t>() > (1 << 30))
           throw std::invalid_argument("is not an integer >= 1");
         o.min_bin_freq = v.get<int>();
       },
       [](const PredictOptions& o) { return fmt::format("{}", o.min_bin_freq); },
       [](const PredictOptions& o) { return json(o.min_bin_freq); }},
      metres_key("bandwidth", &PredictOptions::bandwidth, "from the diameter"),
      range_key("passes", &PredictOptions::network_passes, 1, 64),
      range_key("tiles", &PredictOptions::tiles, 1, 8),
      metres_key("tile_margin", &PredictOptions::tile_margin, "half the diameter"),
      named_key("score", &PredictOptions::score, cluster::find_instance_score,
                cluster::instance_score_names),
      {"confidence_select",
       [](const json& v, PredictOptions& o) {
         if (!v.is_number() || !(v.get<double>() > 0 && v.get<double>() <= 1))
           throw std::invalid_argument("is not a fraction in (0, 1]");
         o.confidence_fraction = v.get<double>();
       },
       [](const PredictOptions& o) { return fmt::format("{}", o.confidence_fraction); },
       [](const PredictOptions& o) { return json(o.confidence_fraction); }},
      {"min_confidence",
       [](const json& v, PredictOptions& o) {
         if (!v.is_number() || !(v.get<double>() >= 0 && v.get<double>() <= 1))
           throw std::invalid_argument("is not a number in [0, 1]");
         o.min_confidence = v.get<float>();
       },
       [](const PredictOptions& o) { return fmt::format("{}", o.min_confidence); },
       [](const PredictOptions& o) { return json(shortest(o.min_confidence)); }},
      {"icp",
       [](const json& v, PredictOptions& o) {
         if (!v.is_boolean()) throw std::invalid_argument("is not true or false");
         o.icp = v.get<bool>();
       },
       [](const PredictOptions& o) { return o.icp ? std::string("true") : std::string("false"); },
       [](const PredictOptions& o) { return json(o.icp); }},
      range_key("icp_starts", &PredictOptions::icp_starts, 1, kMaxIcpStarts),
      named_key("icp_crop", &PredictOptions::icp_crop, find_icp_crop, icp_crop_names),
      named_key("icp_accept", &PredictOptions::icp_accept, find_icp_accept, icp_accept_names),
  };
  return k;
}

const Key* find_key(const std::string& name) {
  for (const Key& k : keys())
    if (name == k.name) return &k;
  return nullptr;
}

}  // namespace

const std::vector<std::string>& settings_keys() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const Key& k : keys()) n.emplace_back(k.name);
    return n;
  }();
  return names;
}

PredictOptions apply_options_json(const json& j, PredictOptions o, const std::string& context,
                                  const std::set<std::string>& skip,
                                  const std::set<std::string>& notes,
                                  std::vector<std::string>* applied) {
  PPRNET_CHECK(j.is_object(), "{} must be a JSON object, got {}", context, j.type_name());
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!find_key(it.key()) && !notes.count(it.key()))
      throw Error(fmt::format("{}: unknown option \"{}\" (known: {})", context, it.key(),
                              fmt::join(settings_keys(), ", ")));
  std::vector<std::string> set;
  for (const Key& k : keys()) {  // settings_keys() order: the same result for any key order
    const auto it = j.find(k.name);
    if (it == j.end() || skip.count(k.name)) continue;
    try {
      k.set(*it, o);
    } catch (const std::invalid_argument& e) {
      bad(context, k.name, *it, e.what());
    }
    set.emplace_back(k.name);
  }
  try {
    o.validate();
  } catch (const Error& e) {
    throw Error(fmt::format("{}: {}", context, e.what()));
  }
  if (applied) *applied = std::move(set);
  return o;
}

json settings_to_json(const PredictOptions& o) {
  json j = json::object();
  for (const Key& k : keys()) j[k.name] = k.get(o);
  return j;
}

std::filesystem::path model_settings_path(const std::filesystem::path& checkpoint) {
  return checkpoint.parent_path() / "inference.json";
}

std::optional<ModelSettings> load_model_settings(const std::filesystem::path& checkpoint) {
  const std::filesystem::path f = model_settings_path(checkpoint);
  if (!std::filesystem::is_regular_file(f)) return std::nullopt;
  ModelSettings s{f, io::read_json_file(f.string())};
  (void)apply_model_settings(s, PredictOptions());  // every error now, before any work
  return s;
}

PredictOptions apply_model_settings(const ModelSettings& s, PredictOptions o,
                                    const std::set<std::string>& given,
                                    std::vector<std::string>* applied) {
  return apply_options_json(s.values, std::move(o), s.file.string(), given,
                            {"chosen_on", "val_ap"}, applied);
}

std::string settings_flag(std::string key) {
  for (char& c : key)
    if (c == '_') c = '-';
  return "--" + key;
}

std::vector<std::string> settings_as_args(const std::vector<std::string>& names,
                                          const PredictOptions& o) {
  std::vector<std::string> args;
  for (const std::string& n : names)
    if (const Key* k = find_key(n)) {
      args.push_back(settings_flag(n));
      args.push_back(k->show(o));
    }
  return args;
}

std::string settings_as_flags(const std::vector<std::string>& names, const PredictOptions& o) {
  return fmt::format("{}", fmt::join(settings_as_args(names, o), " "));
}

PredictOptions apply_model_settings_logged(const std::filesystem::path& checkpoint,
                                           PredictOptions o, const std::set<std::string>& given,
                                           const std::string& who, bool quiet) {
  const auto s = load_model_settings(checkpoint);
  if (!s) return o;
  std::vector<std::string> used;
  o = apply_model_settings(*s, std::move(o), given, &used);
  if (!used.empty() && !quiet)
    std::fprintf(stderr, "%s: the model's settings (%s): %s\n", who.c_str(), s->file.c_str(),
                 settings_as_flags(used, o).c_str());
  return o;
}

}  // namespace pprnet::infer
