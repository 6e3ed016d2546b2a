// Inference settings as JSON — a model's own (MODEL_DIR/inference.json,
// written by `pprnet fit`'s tune stage) and a service request's "options"
// object — read by one parser, so a key means the same wherever it appears.
//
//   infer::PredictOptions o;                                  // library defaults
//   if (auto s = infer::load_model_settings("models/washer/model.ckpt"))
//     infer::apply_model_settings(*s, o, {"score"});          // "score" was given: it wins
//   o = infer::apply_options_json(request["options"], o, "\"options\"");  // a request's own
//
// Keys (JSON name → PredictOptions field; the CLI flag is the name with '-'):
//   visibility_threshold (number), min_members (integer ≥ 1), min_bin_freq
//   (integer ≥ 1), bandwidth (metres ≥ 0), passes (integer 1…64 →
//   network_passes), tiles (integer 1…8), tile_margin (metres ≥ 0), score ("agreement" | "visibility" | "confidence"),
//   confidence_select (fraction in (0, 1] → confidence_fraction),
//   min_confidence ([0, 1]), icp (bool), icp_starts (1…7), icp_crop
//   ("members" | "sphere"), icp_accept ("inliers" | "cost").
// A model's file may also hold notes that set nothing: chosen_on, val_ap.
// Anything else — an unknown key, a wrong type, a value out of range — is one
// error naming the file (or "options") and the key, and sets nothing.
#pragma once

#include "pprnet/infer/detect.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace pprnet::infer {

/// The keys apply_options_json understands, in a fixed order.
const std::vector<std::string>& settings_keys();

/// `o` with the keys of the JSON object `j` applied, except those in `skip`
/// (left as in `o`). `context` names the source in errors ("\"options\"",
/// a file path). Throws pprnet::Error "<context>: <key> ..." for a key
/// outside settings_keys() and `notes`, a wrong type or an invalid value;
/// `applied` (optional) receives the keys set, in settings_keys() order.
PredictOptions apply_options_json(const nlohmann::json& j, PredictOptions o,
                                  const std::string& context,
                                  const std::set<std::string>& skip = {},
                                  const std::set<std::string>& notes = {},
                                  std::vector<std::string>* applied = nullptr);

/// Every key of settings_keys() with its value in `o` (the same types the
/// parser takes: apply_options_json(settings_to_json(o), x) sets them all).
nlohmann::json settings_to_json(const PredictOptions& o);

/// A model's own inference settings.
struct ModelSettings {
  std::filesystem::path file;  ///< MODEL_DIR/inference.json
  nlohmann::json values;       ///< the file's object
};

/// MODEL_DIR/inference.json for a checkpoint MODEL_DIR/NAME.ckpt.
std::filesystem::path model_settings_path(const std::filesystem::path& checkpoint);

/// The checkpoint's inference.json, or nullopt when there is none. Throws
/// pprnet::Error naming the file when it is not a JSON object or holds an
/// unknown key or a bad value (checked here, before anything runs).
std::optional<ModelSettings> load_model_settings(const std::filesystem::path& checkpoint);

/// `o` with the model's settings applied, except the keys in `given` (the
/// caller's explicit choices win). `applied` (optional): the keys set.
PredictOptions apply_model_settings(const ModelSettings& s, PredictOptions o,
                                    const std::set<std::string>& given = {},
                                    std::vector<std::string>* applied = nullptr);

/// The command-line flag of a key: min_bin_freq → "--min-bin-freq".
std::string settings_flag(std::string key);

/// predict's arguments for the keys given, with their values in `o`:
/// {"--visibility-threshold", "0.35", "--min-members", "10"}.
std::vector<std::string> settings_as_args(const std::vector<std::string>& keys,
                                          const PredictOptions& o);

/// The same joined: "--visibility-threshold 0.35 --min-members 10" (for a
/// log line saying what a model's file set).
std::string settings_as_flags(const std::vector<std::string>& keys, const PredictOptions& o);

/// Loads the checkpoint's inference.json (if any) and applies it over `o`
/// except the keys in `given`; logs "<who>: the model's settings (FILE):
/// FLAGS" to stderr unless `quiet` — what predict, serve and the benchmarks
/// do at start-up.
PredictOptions apply_model_settings_logged(const std::filesystem::path& checkpoint,
                                           PredictOptions o, const std::set<std::string>& given,
                                           const std::string& who, bool quiet = false);

}  // namespace pprnet::infer
