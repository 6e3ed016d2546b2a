// pprnet fit — from a CAD mesh (or library parts) to a model with its card,
// in one resumable command with a wall-time budget.
//
// A recipe of stages, each the real pprnet command run as a child process
// (its log under WORK/logs/), the state in WORK/fit.json after every step:
//
//   data   generate training / validation / held-out test heaps (three
//          seeds never shared), their statistics;
//   train  rounds of `pprnet train` (data-parallel ranks on this machine's
//          cores), each followed by the validation AP of its checkpoint (the
//          time-to-AP curve); the round whose checkpoint scores best on
//          validation is the model. The learning-rate schedule is fitted to
//          the budget after the first round has measured the epoch time;
//   tune   the inference settings (visibility threshold, cluster size,
//          instance score) that score best on validation → OUT/inference.json;
//   eval   the model with those settings on the test heaps (Siléane
//          protocol; empty-bin and no crop, with and without ICP) and its
//          latency;
//   card   OUT/README.md, fit.json, the curves.
//
// Killed at any point, the same command picks up at the stage, round and
// checkpoint where it stopped (a finished stage is never redone); the wall
// time of every session is summed. A changed option against an existing
// WORK is refused with the option named (--restart starts over).
#include "child_process.h"
#include "command.h"

#include "pprnet/cluster/instances.h"
#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/data/generate.h"
#include "pprnet/io/json_io.h"
#include "pprnet/draw/curve_plot.h"
#include "pprnet/infer/settings_json.h"
#include "pprnet/model/checkpoint_config.h"
#include "pprnet/model/net_config.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using pprnet::cli::self_exe;

struct Args {
  std::vector<std::string> parts;
  std::string mesh, units = "m", symmetry = "none", poseutils, name;
  std::string out, work;
  double hours = 2.0;
  int train_scenes = 600, val_scenes = 60, test_scenes = 100, max_instances = 60;
  uint64_t seed = 31;
  /// The network preset. Default `wide` since session 28: at equal wall time
  /// it was ahead of `fast` for the T-pipe and the L-bracket (docs/training.md,
  /// "Which preset"). Not given (preset_given false), a fit resumed in a
  /// folder keeps the folder's preset, and a fit --init-from a checkpoint
  /// takes that network's (the weights decide the width).
  std::string preset = "wide", physics = "default", init_from;
  bool preset_given = false;
  /// --init-from given (a file, or `none` for random weights). Not given, a
  /// new fit starts from the shipped network of its preset (shipped_start),
  /// a resumed one keeps its folder's start.
  bool init_given = false;
  int batch = 8, ranks = 0;
  double lr = 1e-3;
  double round_minutes = 10;
  double class_balance = 0;  ///< train --class-balance (a mixed bin's small parts)
  int min_instances = 0;     ///< train --min-instances (the fuller training heaps only)
  /// train --visibility-power and --w-rotation; NaN = not given (train's
  /// defaults, the paper's: γ 1, rotation weight 200). The L-bracket's recipe
  /// (its card) is γ 0 and 400.
  double visibility_power = std::numeric_limits<double>::quiet_NaN();
  double w_rotation = std::numeric_limits<double>::quiet_NaN();
  std::string rotation;      ///< train --rotation ("" = the preset's, Euler angles)
  bool confidence_head = false;  ///< train --confidence-head; tune then picks confidence_select
  std::string point_features;    ///< train --point-features ("" = none)
  /// Validation and test heaps: the pile recorded after every E-th drop
  /// (generate --state-every), so the same scene count spans K/E times as
  /// many piles; -1: data::largest_state_stride (stage_data), chosen once after the training
  /// heaps and kept in the state (Fit::eval_every()).
  int eval_every = -1;
  bool restart = false;
  bool no_icp = false;
  std::string command;  ///< the options as given (the card's "Reproduce")
};

using Clock = std::chrono::steady_clock;

/// The inference settings of a tune point (or of the chosen one), as
/// inference.json holds them: only the keys infer/settings_json.h knows, in
/// its order (a grid point's val_ap and the like stay out).
json settings_of(const json& point) {
  json s = json::object();
  for (const std::string& k : pprnet::infer::settings_keys())
    if (point.contains(k)) s[k] = point[k];
  if (point.contains("min_members") && !s.contains("score")) s["score"] = "visibility";
  return s;
}

/// The same settings as predict's arguments ("--min-bin-freq", "5", ...):
/// what the tune stage passes and what the card prints — spelled by
/// infer/settings_json.h, as predict logs them.
std::vector<std::string> flags_of(const json& settings) {
  std::vector<std::string> keys;
  const auto o = pprnet::infer::apply_options_json(settings, pprnet::infer::PredictOptions(),
                                                   "fit's inference settings", {}, {}, &keys);
  return pprnet::infer::settings_as_args(keys, o);
}

std::string hms(double s) {
  s = std::max(0.0, s);
  const int h = static_cast<int>(s / 3600), m = static_cast<int>(std::fmod(s, 3600) / 60),
            x = static_cast<int>(std::fmod(s, 60));
  return fmt::format("{}:{:02d}:{:02d}", h, m, x);
}

std::string tail_of(const std::string& path, int lines) {
  std::ifstream in(path);
  std::vector<std::string> all;
  for (std::string l; std::getline(in, l);) {
    const auto cr = l.rfind('\r');  // keep the last state of a progress line
    all.push_back(cr == std::string::npos ? l : l.substr(cr + 1));
  }
  std::string s;
  for (size_t i = all.size() > size_t(lines) ? all.size() - lines : 0; i < all.size(); ++i)
    s += "  | " + all[i] + "\n";
  return s;
}

class Fit {
 public:
  explicit Fit(Args a) : a_(std::move(a)) {}
  void run();

 private:
  // --- state ---------------------------------------------------------------
  json config() const;
  void load_or_init();
  void save();
  double elapsed() const {
    return base_elapsed_ + std::chrono::duration<double>(Clock::now() - t0_).count();
  }
  double budget() const { return a_.hours * 3600.0; }

  // --- children ------------------------------------------------------------
  /// Runs `pprnet ARGS...` with its log in WORK/logs/LOG.log; throws naming
  /// the stage and the log's last lines when it fails.
  void child(const std::string& what, const std::string& log, std::vector<std::string> args,
             std::vector<std::string> env = {});
  void children(const std::string& what, const std::string& log,
                const std::vector<std::vector<std::string>>& args,
                const std::vector<std::vector<std::string>>& env);
  std::string child_json(const std::string& what, const std::string& log,
                         std::vector<std::string> args);
  void progress(bool final_line = false);
  static void poll(void* self) { static_cast<Fit*>(self)->progress(); }

  // --- stages ----------------------------------------------------------------
  void stage_data();
  void stage_train();
  void stage_tune();
  void stage_eval();
  void stage_card();
  double val_ap(const std::string& ckpt, const std::string& tag,
                const std::vector<std::string>& extra, json* full = nullptr);
  std::vector<std::string> object_flags() const;
  int ranks() const;
  int eval_every() const;  ///< the validation / test stride in use

  Args a_;
  fs::path work_, out_;
  json st_;
  double base_elapsed_ = 0;
  Clock::time_point t0_ = Clock::now();
  std::string stage_ = "start", detail_;
  std::string watch_dir_;  ///< data: folder whose gt/ is counted
  int watch_total_ = 0;
  fs::path watch_metrics_;  ///< train: metrics.jsonl followed
  bool tty_ = ::isatty(2) != 0;
  Clock::time_point last_line_{};
};

std::vector<std::string> Fit::object_flags() const {
  std::vector<std::string> f;
  for (const auto& p : a_.parts) f.insert(f.end(), {"--part", p});
  if (!a_.mesh.empty()) {
    f.insert(f.end(), {"--mesh", fs::absolute(a_.mesh).string(), "--units", a_.units,
                       "--symmetry", a_.symmetry});
    if (!a_.poseutils.empty()) f.insert(f.end(), {"--poseutils", fs::absolute(a_.poseutils).string()});
  }
  return f;
}

int Fit::eval_every() const {
  if (a_.eval_every > 0) return a_.eval_every;
  return st_.value("eval_state_every", 1);
}

int Fit::ranks() const {
  if (a_.ranks > 0) return a_.ranks;
  const long cores = ::sysconf(_SC_NPROCESSORS_ONLN);
  return static_cast<int>(std::clamp<long>(cores, 1, 2));
}

json Fit::config() const {
  // What the data and the training depend on: a change means another fit.
  json c = {{"parts", a_.parts},          {"mesh", a_.mesh},
          {"units", a_.units},          {"symmetry", a_.symmetry},
          {"poseutils", a_.poseutils},  {"train_scenes", a_.train_scenes},
          {"val_scenes", a_.val_scenes}, {"test_scenes", a_.test_scenes},
          {"max_instances", a_.max_instances}, {"seed", a_.seed},
          {"preset", a_.preset},        {"physics", a_.physics},
          {"init_from", a_.init_from},  {"batch", a_.batch},
          {"lr", a_.lr},                {"hours", a_.hours}};
  // Only when set, so that fits started before the option existed resume.
  if (a_.eval_every > 0) c["eval_state_every"] = a_.eval_every;
  if (a_.class_balance > 0) c["class_balance"] = a_.class_balance;
  if (a_.min_instances > 0) c["min_instances"] = a_.min_instances;
  if (!std::isnan(a_.visibility_power)) c["visibility_power"] = a_.visibility_power;
  if (!std::isnan(a_.w_rotation)) c["w_rotation"] = a_.w_rotation;
  if (!a_.rotation.empty()) c["rotation"] = a_.rotation;
  if (a_.confidence_head) c["confidence_head"] = true;
  if (!a_.point_features.empty()) c["point_features"] = a_.point_features;
  return c;
}

/// The shipped network a fit of this preset starts from when --init-from is
/// not given: the T-pipe's for `wide`, the washer's for `fast` (single-part
/// networks; a mixed bin grows the semantic branch on them, as an explicit
/// --init-from does). Session 29: a flanged-bushing fit started from the
/// T-pipe's wide network had validation AP 0.405 after its first two epochs,
/// where the session-24 fit from random weights ended its 2 h at 0.448
/// (docs/training.md, "Where a fit starts"). Searched in $PPRNET_MODELS_DIR, the
/// installed share/pprnet/models beside bin/, then the source tree's models/.
/// Empty (and *why says so) when there is none to use.
std::string shipped_start(const std::string& preset, const std::string& rotation,
                          std::string* name, std::string* why) {
  static const std::map<std::string, std::string> kByPreset = {{"wide", "t_pipe"},
                                                               {"fast", "washer"}};
  const auto it = kByPreset.find(preset);
  if (it == kByPreset.end()) {
    *why = fmt::format("no shipped `{}` network", preset);
    return {};
  }
  *name = it->second;
  std::vector<fs::path> dirs;
  if (const char* e = std::getenv("PPRNET_MODELS_DIR"); e != nullptr && *e != 0) dirs.emplace_back(e);
  dirs.push_back(fs::path(pprnet::cli::self_exe()).parent_path() / ".." / "share" / "pprnet" / "models");
#ifdef PPRNET_SOURCE_MODELS_DIR
  dirs.emplace_back(PPRNET_SOURCE_MODELS_DIR);
#endif
  for (const auto& d : dirs) {
    const fs::path f = d / *name / "model.ckpt";
    std::error_code ec;
    if (!fs::is_regular_file(f, ec)) continue;
    const auto cfg = pprnet::model::read_checkpoint_config(f.string());
    if (cfg.preset != preset) {
      *why = fmt::format("{} is a `{}` network, not `{}`", f.string(), cfg.preset, preset);
      return {};
    }
    if (!rotation.empty() && rotation != cfg.rotation_output) {
      *why = fmt::format("--rotation {}: the shipped {} network's rotation head has `{}` output",
                         rotation, *name, cfg.rotation_output);
      return {};
    }
    // Relative when under the working directory (models/t_pipe/model.ckpt
    // from the source tree), absolute otherwise.
    const fs::path abs = fs::weakly_canonical(f);
    const fs::path rel = abs.lexically_proximate(fs::current_path());
    return (rel.empty() || *rel.begin() == "..") ? abs.string() : rel.string();
  }
  *why = fmt::format("the shipped {} network was not found (models/{}/model.ckpt; set "
                     "PPRNET_MODELS_DIR)", *name, *name);
  return {};
}

void Fit::load_or_init() {
  const fs::path state = work_ / "fit.json";
  // The folder's state, read once: a resume (not --restart) checks the
  // options against it and keeps its start.
  std::error_code ec;
  const bool resuming = !a_.restart && fs::exists(state, ec);
  json saved = resuming ? pprnet::io::read_json_file(state.string()) : json();
  std::string shipped;  // the shipped network a new fit starts from (shipped_start)
  if (a_.init_given && a_.init_from == "none") {
    a_.init_from.clear();  // random weights, asked for
  } else if (!a_.init_given && resuming) {
    // A resumed fit keeps the start it was begun with (a fit from before
    // session 29 without --init-from: random weights).
    a_.init_from = saved.value("config", json::object()).value("init_from", std::string());
  } else if (!a_.init_given) {
    std::string why;
    a_.init_from = shipped_start(a_.preset, a_.rotation, &shipped, &why);
    if (!a_.init_from.empty()) {
      std::fprintf(stderr,
                   "fit: starting from the shipped %s network (%s; --init-from none: random "
                   "weights)\n",
                   shipped.c_str(), a_.init_from.c_str());
    } else {
      shipped.clear();
      std::fprintf(stderr, "fit: starting from random weights (%s)\n", why.c_str());
    }
  }
  if (!a_.init_from.empty()) {
    // The weights decide the network: train --init-from builds the file's
    // config whatever --preset says, so a --preset that differs is an error
    // here, not a card naming the wrong network.
    const std::string theirs = pprnet::model::read_checkpoint_config(a_.init_from).preset;
    PPRNET_CHECK(!a_.preset_given || theirs == a_.preset,
                 "fit: --preset {} but --init-from {} holds a `{}` network, whose width the "
                 "training keeps; drop --preset (or give --preset {})",
                 a_.preset, a_.init_from, theirs, theirs);
    a_.preset = theirs;
  }
  if (a_.restart && fs::exists(work_)) {
    std::fprintf(stderr, "fit: --restart: removing %s\n", work_.c_str());
    fs::remove_all(work_);
  }
  fs::create_directories(work_ / "logs");
  if (resuming) {
    st_ = std::move(saved);
    const json old = st_.value("config", json::object());
    const std::string was = old.value("preset", a_.preset);
    if (!a_.preset_given && a_.init_from.empty() && was != a_.preset) {
      // A folder started before `wide` became the default (or with another
      // --preset): resumed without --preset, it keeps its own.
      std::fprintf(stderr, "fit: %s was started with --preset %s: resuming it with that preset\n",
                   work_.c_str(), was.c_str());
      a_.preset = was;
    }
    const json now = config();
    for (const auto& [k, v] : now.items())
      PPRNET_CHECK(old.contains(k) && old[k] == v,
                   "fit: {} was started with {} = {}, not {}: the same options resume it "
                   "(or --restart starts over, or --work another folder)",
                   work_.string(), k, old.contains(k) ? old[k].dump() : "(unset)", v.dump());
    // An option the fit was started with and that is not given now (those
    // written only when set: class balance, visibility power, rotation weight,
    // rotation, confidence head, point features).
    for (const auto& [k, v] : old.items())
      PPRNET_CHECK(now.contains(k),
                   "fit: {} was started with {} = {}, not without it: the same options resume "
                   "it (or --restart starts over, or --work another folder)",
                   work_.string(), k, v.dump());
    base_elapsed_ = st_.value("elapsed_s", 0.0);
    std::fprintf(stderr, "fit: resuming %s after %s (stage %s)\n", work_.c_str(),
                 hms(base_elapsed_).c_str(), st_.value("stage", "data").c_str());
  } else {
    // The card's "Reproduce" names the preset even when it was a default
    // (fit's or the --init-from network's), so that it stays true if the
    // default changes again.
    const auto names = pprnet::model::preset_names();  // (a custom network has none to give)
    if (!a_.preset_given && std::find(names.begin(), names.end(), a_.preset) != names.end())
      a_.command += " --preset " + a_.preset;
    if (!a_.init_given) a_.command += " --init-from " + (a_.init_from.empty() ? "none" : a_.init_from);
    st_ = {{"version", 1}, {"config", config()}, {"elapsed_s", 0.0}, {"stage", "data"},
           {"rounds", json::array()}, {"stage_s", json::object()}, {"command", a_.command}};
    if (!shipped.empty()) st_["init_shipped"] = shipped;
  }
}

void Fit::save() {
  st_["elapsed_s"] = elapsed();
  pprnet::io::write_json_file((work_ / "fit.json").string(), st_);
}

// Scenes a dataset folder holds so far (its gt/*.json; 0 without gt/).
int64_t scenes_written(const fs::path& dataset) {
  std::error_code ec;
  int64_t n = 0;
  for (auto it = fs::directory_iterator(dataset / "gt", ec); !ec && it != fs::directory_iterator();
       it.increment(ec))
    n += it->path().extension() == ".json";
  return n;
}

void Fit::progress(bool final_line) {
  std::string what = detail_;
  if (!watch_dir_.empty())
    what += fmt::format(" {}/{} scenes", scenes_written(watch_dir_), watch_total_);
  if (!watch_metrics_.empty()) {
    std::ifstream in(watch_metrics_);
    std::string line, last_step, last_epoch;
    while (std::getline(in, line)) {
      if (line.find("\"kind\":\"epoch\"") != std::string::npos) last_epoch = line;
      if (line.find("\"kind\":\"step\"") != std::string::npos) last_step = line;
    }
    try {
      if (!last_step.empty()) {
        const json j = json::parse(last_step);
        what += fmt::format(" | epoch {} step {} loss {:.2f} ({:.1f} samples/s)",
                            j.value("epoch", 0), j.value("step", 0), j.value("loss", 0.0),
                            j.value("samples_per_s", 0.0));
      }
      if (!last_epoch.empty())
        what += fmt::format(" val loss {:.2f}", json::parse(last_epoch).value("val_loss", 0.0));
    } catch (const std::exception&) {  // a line being written
    }
  }
  const double e = elapsed();
  const std::string line = fmt::format("fit [{}] {} elapsed, {} left of the budget |{}", stage_,
                                       hms(e), hms(budget() - e), what);
  const auto now = Clock::now();
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final_line ? "\n" : "");
  } else if (final_line || now - last_line_ > std::chrono::seconds(60)) {
    std::fprintf(stderr, "%s\n", line.c_str());
    last_line_ = now;
  }
  std::fflush(stderr);
}

void Fit::children(const std::string& what, const std::string& log,
                   const std::vector<std::vector<std::string>>& args,
                   const std::vector<std::vector<std::string>>& env) {
  const std::string path = (work_ / "logs" / (log + ".log")).string();
  {
    std::ofstream l(path, std::ios::app);
    for (const auto& a : args) {
      l << "$ pprnet";
      for (const auto& x : a) l << ' ' << x;
      l << '\n';
    }
  }
  std::vector<pid_t> pids;
  for (size_t i = 0; i < args.size(); ++i) {
    std::vector<std::string> full{self_exe()};
    full.insert(full.end(), args[i].begin(), args[i].end());
    pids.push_back(pprnet::cli::spawn_child(full, i < env.size() ? env[i] : std::vector<std::string>{},
                                            path));
  }
  std::string failed;
  for (pid_t pid : pids) {
    const auto e = pprnet::cli::wait_child(pid, &Fit::poll, this, 2.0);
    if (!e.ok && failed.empty()) failed = pprnet::cli::describe(e);
  }
  if (!failed.empty()) {
    progress(true);
    pprnet::fail("fit: {} failed ({}); the command can be rerun to resume. Last lines of {}:\n{}",
                 what, failed, path, tail_of(path, 6));
  }
}

void Fit::child(const std::string& what, const std::string& log, std::vector<std::string> args,
                std::vector<std::string> env) {
  children(what, log, {std::move(args)}, {std::move(env)});
}

std::string Fit::child_json(const std::string& what, const std::string& log,
                            std::vector<std::string> args) {
  const fs::path out = work_ / "logs" / (log + ".json");
  const std::string path = (work_ / "logs" / (log + ".log")).string();
  std::vector<std::string> full{self_exe()};
  full.insert(full.end(), args.begin(), args.end());
  const pid_t pid = pprnet::cli::spawn_child(full, {}, path, out.string());
  const auto e = pprnet::cli::wait_child(pid, &Fit::poll, this, 2.0);
  PPRNET_CHECK(e.ok, "fit: {} failed ({}). Last lines of {}:\n{}", what, pprnet::cli::describe(e),
               path, tail_of(path, 6));
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// ---------------------------------------------------------------------------
void Fit::stage_data() {
  struct Set {
    const char* name;
    int scenes;
    uint64_t seed;
  };
  const Set sets[] = {{"train", a_.train_scenes, a_.seed},
                      {"val", a_.val_scenes, a_.seed + 1},
                      {"test", a_.test_scenes, a_.seed + 2}};
  const pprnet::Stopwatch t;
  for (const auto& s : sets) {
    const fs::path dir = work_ / s.name;
    const fs::path done = dir / fmt::format(".complete-{}-{}", s.scenes, s.seed);
    if (fs::exists(done)) continue;
    stage_ = std::string("data ") + s.name;
    watch_dir_ = dir.string();
    watch_total_ = s.scenes;
    std::vector<std::string> args{"generate"};
    const auto obj = object_flags();
    args.insert(args.end(), obj.begin(), obj.end());
    args.insert(args.end(), {"--pile", "bulk", "--out", dir.string(), "--scenes",
                             std::to_string(s.scenes), "--seed", std::to_string(s.seed),
                             "--max-instances", std::to_string(a_.max_instances), "--prefix",
                             s.name, "--physics", a_.physics, "--append"});
    const bool train = std::string(s.name) == "train";
    if (!train && a_.eval_every < 0 && !st_.contains("eval_state_every")) {
      // The default stride of the validation and test heaps (--eval-state-every
      // not given): the largest E that divides K, leaves at least ten states a
      // pile and keeps their physics — (V + T)·E drops at the rate the training
      // heaps were generated — within 5 % of the budget; 1 where none does or the
      // rate is unknown. K = 60 at 2 h: E = 6 (the default 60 validation heaps
      // six piles, the 100 test heaps ten) for a part generated at ≥ 2.7 scenes/s
      // (the T-pipe 6.3, L-bracket 5.0, mixed bin 4.1), less for slow physics (the flanged
      // bushing, 0.27 scenes/s: 1). Why: the states of one pile are far from
      // independent (the AP's spread is over piles: eval/interval.h), so more
      // piles for the same scenes make the choices on validation and the card's
      // figure steadier at the same prediction cost, which is most of tune and
      // eval; the drops between recorded states cost physics only. The training
      // heaps keep every state.
      // Chosen once (a resumed fit keeps it; a fit whose training heaps came
      // from before the rate was kept: 1).
      const int e = pprnet::data::largest_state_stride(
          a_.max_instances, a_.val_scenes + a_.test_scenes,
          st_.value("train_scenes_per_s", 0.0), 0.05 * a_.hours * 3600);
      st_["eval_state_every"] = e;
      save();
      const std::string msg =
          e == 1 ? std::string("every state of each pile (more piles would cost more than 5 % of "
                               "the budget in physics, or the rate is unknown)")
                 : fmt::format("the pile recorded every {} drops, {} states a pile", e,
                               a_.max_instances / e);
      std::fprintf(stderr, "fit: validation and test heaps: %s (--eval-state-every)\n",
                   msg.c_str());
    }
    if (!train && eval_every() != 1)
      args.insert(args.end(), {"--state-every", std::to_string(eval_every())});
    const int64_t before = train ? scenes_written(dir) : 0;
    const pprnet::Stopwatch tg;
    child(fmt::format("generating the {} heaps", s.name), "generate-" + std::string(s.name), args);
    // The rate of the scenes this call generated (an --append after a stop made fewer).
    if (train) {
      const int64_t made = scenes_written(dir) - before;
      if (made >= 10) st_["train_scenes_per_s"] = static_cast<double>(made) / tg.s();
    }
    std::ofstream(done.string()) << "ok\n";
    save();
  }
  watch_dir_.clear();
  stage_ = "data stats";
  json stats = json::object();
  for (const auto& s : sets)
    stats[s.name] = json::parse(child_json("dataset statistics", "stats-" + std::string(s.name),
                                           {"dataset", "stats", (work_ / s.name).string(), "--json"}));
  st_["data_stats"] = stats;
  st_["stage_s"]["data"] =
      st_["stage_s"].value("data", 0.0) + t.s();
  st_["stage"] = "train";
  save();
}

/// The number of finished epochs a run's metrics.jsonl records (0 when absent).
int epoch_lines(const fs::path& metrics) {
  std::ifstream in(metrics);
  int n = 0;
  for (std::string line; std::getline(in, line);)
    n += line.find("\"kind\":\"epoch\"") != std::string::npos;
  return n;
}

/// The card's "where the AP is lost" lines from `pprnet eval --breakdown`
/// (test heaps, empty-bin crop, at the best-F1 threshold): one row per
/// class.
std::string breakdown_section(const json& ev) {
  std::vector<std::pair<std::string, json>> rows;
  if (ev.contains("classes")) {
    for (const auto& [c, e] : ev["classes"].items())
      if (e.contains("breakdown")) rows.emplace_back("class " + c, e["breakdown"]["at_best_f1"]);
  } else if (ev.contains("breakdown")) {
    rows.emplace_back("all", ev["breakdown"]["at_best_f1"]);
  }
  if (rows.empty()) return {};
  std::string md =
      "\n## Where the AP is lost (test, empty-bin, at the best F1; `pprnet eval --breakdown`)\n\n"
      "| | TP | false positives: orientation / position / duplicate / background / on hidden "
      "parts | missed: pose off / position off / only other parts' detections near / no "
      "instance | TP median centre error, angle |\n"
      "|---|---|---|---|---|\n";
  for (const auto& [name, b] : rows) {
    const json& f = b["false_positives"];
    const json& m = b["missed"];
    auto num = [](const json& x) { return x.is_number() ? x.get<double>() : 0.0; };
    md += fmt::format("| {} | {} | {} / {} / {} / {} / {} | {} / {} / {} / {} | {:.2f} × threshold, "
                      "{:.1f}° |\n",
                      name, b["tp"].get<int>(), f["orientation"].get<int>(),
                      f["position"].get<int>(), f["duplicate"].get<int>(),
                      f["background"].get<int>(), f["orientation_hidden"].get<int>(),
                      m["orientation"].get<int>(), m["position"].get<int>(),
                      m.value("only_neighbours", 0),
                      m["no_instance_occlusion_le_0.25"].get<int>() +
                          m["no_instance_occlusion_gt_0.25"].get<int>(),
                      num(b["tp_centre_error_median"]), num(b["tp_angle_deg_median"]));
  }
  // Recall by occlusion: one column per bin that holds parts to find in any
  // row; a row's cell per bin, "–" where it has none.
  using Bin = std::pair<double, double>;
  std::vector<std::map<Bin, std::string>> cells;
  std::set<Bin> bins;
  for (const auto& [name, b] : rows) {
    auto& row = cells.emplace_back();
    for (const auto& e : b.value("recall_by_occlusion", json::array())) {
      const Bin bin{e["occlusion"][0].get<double>(), e["occlusion"][1].get<double>()};
      bins.insert(bin);
      row[bin] = fmt::format("{}/{} ({:.0f} %)", e["found"].get<int>(), e["to_find"].get<int>(),
                             100 * e["recall"].get<double>());
    }
  }
  if (bins.empty()) return md;
  md += "\nFound by occlusion (test, at the best F1: found / to find):\n\n| |";
  for (const auto& [lo, hi] : bins) md += fmt::format(" {:.1f}–{:.1f} |", lo, hi);
  md += "\n|---|";
  for (size_t k = 0; k < bins.size(); ++k) md += "---:|";
  md += "\n";
  for (size_t r = 0; r < rows.size(); ++r) {
    md += fmt::format("| {} |", rows[r].first);
    for (const Bin& bin : bins) {
      const auto it = cells[r].find(bin);
      md += fmt::format(" {} |", it != cells[r].end() ? it->second : "–");
    }
    md += "\n";
  }
  return md;
}

/// `pprnet eval` of the predictions `pred` on the dataset `dir`: one
/// poseutils.json, or for a mixed bin CLASS=FILE per class in the order of
/// dataset.json's "classes" (the class ids of gt/ and of the model).
std::vector<std::string> eval_args(const fs::path& dir, const fs::path& pred) {
  std::vector<std::string> a{"eval", "--gt", (dir / "gt").string(), "--results", pred.string(),
                             "--json", "--breakdown"};
  if (fs::exists(dir / "poseutils.json")) {
    a.insert(a.end(), {"--poseutils", (dir / "poseutils.json").string()});
    return a;
  }
  const json m = pprnet::io::read_json_file((dir / "dataset.json").string());
  PPRNET_CHECK(m.contains("classes") && m["classes"].is_array() && !m["classes"].empty(),
               "{}: neither poseutils.json nor the classes of dataset.json", dir.string());
  for (size_t c = 0; c < m["classes"].size(); ++c)
    a.insert(a.end(), {"--poseutils",
                       fmt::format("{}={}", c,
                                   (dir / "objects" / m["classes"][c].get<std::string>() /
                                    "poseutils.json").string())});
  return a;
}

double Fit::val_ap(const std::string& ckpt, const std::string& tag,
                   const std::vector<std::string>& extra, json* full) {
  const fs::path pred = work_ / ("pred-val-" + tag);
  std::vector<std::string> args{"predict", "--model", ckpt, "--dataset", (work_ / "val").string(),
                                "--crop", "empty-bin", "--out", pred.string(), "--force",
                                "--quiet", "--no-pick-order"};
  args.insert(args.end(), extra.begin(), extra.end());
  child("predicting the validation heaps", "predict-val", args);
  const json r = json::parse(child_json(
      "evaluating on the validation heaps", "eval-val",
      eval_args(work_ / "val", pred)));
  fs::remove_all(pred);
  if (full != nullptr) *full = r;
  return r.value("AP", 0.0);
}

void Fit::stage_train() {
  const fs::path run = work_ / "run";
  const int R = ranks();
  const int steps_per_epoch = std::max(1, a_.train_scenes / (a_.batch * R));
  // Time kept for tune + eval + card: predictions of the validation grid and
  // of the test heaps (plain, ICP, no crop) at about 0.2 / 0.8 s per scene
  // for the fast network; the wide one's network pass takes about twice as
  // long (a wide bushing fit's tune + eval took 779 s against a fast
  // network's reserve of 540, session 24), the paper's about three times.
  const double slower = a_.preset == "paper" ? 3.0 : a_.preset == "fast" ? 1.0 : 2.0;
  const double reserve = 120 + slower * (a_.val_scenes * 0.25 * 18 + a_.test_scenes * 1.5);
  st_["reserve_s"] = reserve;
  auto& rounds = st_["rounds"];
  int epochs_done = rounds.empty() ? 0 : rounds.back().value("epochs", 0);
  for (int r = static_cast<int>(rounds.size());; ++r) {
    const double left = budget() - reserve - elapsed();
    const double epoch_s = st_.value("epoch_s", 0.0);
    if (r > 0 && (left < std::max(60.0, epoch_s) || epoch_s <= 0)) break;
    int target;
    if (r == 0) {
      target = 2;  // a short first round measures the epoch time
    } else {
      const int fit_in = static_cast<int>(left / epoch_s);
      const int per_round = std::max(1, static_cast<int>(a_.round_minutes * 60 / epoch_s));
      target = epochs_done + std::min(fit_in, per_round);
      if (!st_.contains("decay_epochs") && r >= 2) {
        // The whole schedule in the budget: the rate falls 0.7× five times.
        // Planned from the second round's epoch time: the first round's two
        // epochs carry the start-up (model, sample cache, warm-up) and
        // overstate it — a bushing fit whose first round shared the machine
        // planned 28 epochs on it (decay every 4) and had time for 57,
        // the last 29 below a tenth of the rate (session 24). The first
        // two rounds run at the full rate.
        const double last = st_.value("last_epoch_s", epoch_s);
        const int total = epochs_done + static_cast<int>(left / last);
        st_["planned_epochs"] = total;
        st_["decay_epochs"] = std::max(1, total / 6);
      }
      if (target <= epochs_done) break;
    }
    const int decay = st_.value("decay_epochs", 1000);
    stage_ = fmt::format("train round {}", r + 1);
    watch_metrics_ = run / "metrics.jsonl";
    detail_.clear();
    const pprnet::Stopwatch rt;
    std::vector<std::vector<std::string>> args, env;
    const int port = 22000 + static_cast<int>(::getpid() % 20000);
    const bool resume = fs::exists(run / "last.ckpt");
    for (int k = 0; k < R; ++k) {
      std::vector<std::string> x{"train", "--data", (work_ / "train").string(), "--val",
                                 (work_ / "val").string(), "--out", run.string(), "--epochs",
                                 std::to_string(target), "--batch", std::to_string(a_.batch),
                                 "--lr", fmt::format("{}", a_.lr), "--decay-epochs",
                                 std::to_string(decay), "--crop", "empty-bin", "--workers", "1",
                                 "--seed", std::to_string(a_.seed)};
      if (a_.class_balance > 0)
        x.insert(x.end(), {"--class-balance", fmt::format("{}", a_.class_balance)});
      if (a_.min_instances > 0)
        x.insert(x.end(), {"--min-instances", std::to_string(a_.min_instances)});
      if (!std::isnan(a_.visibility_power))
        x.insert(x.end(), {"--visibility-power", fmt::format("{}", a_.visibility_power)});
      if (!std::isnan(a_.w_rotation))
        x.insert(x.end(), {"--w-rotation", fmt::format("{}", a_.w_rotation)});
      if (!a_.rotation.empty()) x.insert(x.end(), {"--rotation", a_.rotation});
      if (a_.confidence_head) x.push_back("--confidence-head");
      if (!a_.point_features.empty()) x.insert(x.end(), {"--point-features", a_.point_features});
      if (resume) x.push_back("--resume");
      else if (!a_.init_from.empty())  // the file's network (load_or_init)
        x.insert(x.end(), {"--init-from", a_.init_from});
      else
        x.insert(x.end(), {"--preset", a_.preset});
      if (R > 1)
        x.insert(x.end(), {"--world-size", std::to_string(R), "--rank", std::to_string(k),
                           "--master", fmt::format("127.0.0.1:{}", port)});
      args.push_back(x);
      env.push_back({fmt::format("OMP_NUM_THREADS={}", R > 1 ? 1 : 2)});
    }
    const int epochs_before = epoch_lines(run / "metrics.jsonl");
    children(fmt::format("training round {}", r + 1), "train", args, env);
    const double round_s = rt.s();
    // The epoch time from the epochs this call trained: a round resumed after
    // a stop in its validation trains none (its checkpoint is already at the
    // target), and its few seconds must not plan the rest of the budget.
    const int trained = epoch_lines(run / "metrics.jsonl") - epochs_before;
    if (trained <= 0) {
      std::fprintf(stderr,
                   "fit: round %d: no epoch trained in this call (the round had finished before "
                   "the stop); the epoch time stays %.1f s\n",
                   r + 1, st_.value("epoch_s", 0.0));
    } else {
      st_["last_epoch_s"] = round_s / trained;  // plans the schedule (above)
      if (!st_.contains("epoch_s") || st_.value("epoch_s", 0.0) <= 0)
        st_["epoch_s"] = round_s / trained;
      else  // a running mean of the rounds' epoch times
        st_["epoch_s"] = 0.5 * st_.value("epoch_s", 0.0) + 0.5 * round_s / trained;
    }
    epochs_done = target;
    if (std::getenv("PPRNET_FIT_TEST_STOP_BEFORE_VALIDATION") != nullptr && r == 0 &&
        !st_.contains("test_stopped")) {
      // Tests only: a stop between a round's training and its validation.
      st_["test_stopped"] = true;
      save();
      std::fprintf(stderr, "fit: stopped before validation (PPRNET_FIT_TEST_STOP_BEFORE_VALIDATION)\n");
      std::exit(3);
    }
    watch_metrics_.clear();
    // The round's checkpoint on validation: the time-to-AP curve.
    stage_ = fmt::format("train round {} validation", r + 1);
    const double ap = val_ap((run / "last.ckpt").string(), "round", {});
    json row = {{"round", r + 1},
                {"epochs", target},
                {"steps", target * steps_per_epoch},
                {"elapsed_s", elapsed()},
                {"val_ap", ap}};
    std::ifstream mf(run / "metrics.jsonl");
    for (std::string line; std::getline(mf, line);)
      if (line.find("\"kind\":\"epoch\"") != std::string::npos) {
        const json j = json::parse(line, nullptr, false);
        if (!j.is_discarded()) row["val_loss"] = j.value("val_loss", 0.0);
      }
    rounds.push_back(row);
    if (ap >= st_.value("best_val_ap", -1.0)) {
      st_["best_val_ap"] = ap;
      st_["best_round"] = r + 1;
      fs::copy_file(run / "last.ckpt", work_ / "best-ap.ckpt.tmp",
                    fs::copy_options::overwrite_existing);
      fs::rename(work_ / "best-ap.ckpt.tmp", work_ / "best-ap.ckpt");
    }
    detail_ = fmt::format(" round {}: val AP {:.3f} (best {:.3f})", r + 1, ap,
                          st_.value("best_val_ap", 0.0));
    st_["stage_s"]["train"] = st_["stage_s"].value("train", 0.0) +
                              rt.s();
    save();
    progress(true);
  }
  detail_.clear();
  st_["stage"] = "tune";
  save();
}

void Fit::stage_tune() {
  const pprnet::Stopwatch t;
  const std::string ckpt = (work_ / "best-ap.ckpt").string();
  json grid = st_.value("tune_grid", json::array());
  const double vis[] = {0.1, 0.2, 0.35};
  const int members[] = {10, 20, 40};
  // The confidence score needs a confidence head, which fit does not train:
  // without one it equals the agreement score.
  std::vector<std::string> scores = pprnet::cluster::instance_score_names();
  scores.erase(std::remove(scores.begin(), scores.end(),
                           pprnet::cluster::to_string(pprnet::cluster::InstanceScore::Confidence)),
               scores.end());
  // A point measured before a restart is kept (a grid written before the
  // score was a choice holds visibility-scored points).
  auto measured = [&](double v, int m, const std::string& sc) {
    for (const auto& g : grid)
      if (g["visibility_threshold"].get<double>() == v && g["min_members"].get<int>() == m &&
          g.value("score", std::string("visibility")) == sc)
        return true;
    return false;
  };
  size_t i = 0;
  const size_t points = scores.size() * std::size(vis) * std::size(members);
  for (const std::string& sc : scores)
    for (double v : vis)
      for (int m : members) {
        ++i;
        if (measured(v, m, sc)) continue;
        stage_ = fmt::format("tune {}/{}", i, points);
        const double ap = val_ap(ckpt, "tune",
                                 {"--visibility-threshold", fmt::format("{}", v), "--min-members",
                                  std::to_string(m), "--score", sc});
        grid.push_back(
            {{"visibility_threshold", v}, {"min_members", m}, {"score", sc}, {"val_ap", ap}});
        st_["tune_grid"] = grid;
        save();
      }
  json best = grid[0];
  for (const auto& g : grid)
    if (g["val_ap"].get<double>() > best["val_ap"].get<double>()) best = g;
  if (!best.contains("score")) best["score"] = "visibility";
  // One setting at a time at the best point so far: each value of `values`
  // measured once (kept across a restart under `state_key`); the best
  // strictly better one joins `best`.
  auto tune_one = [&](const char* state_key, const char* key, const std::vector<json>& values,
                      const char* label) {
    json sel = st_.value(state_key, json::array());
    for (size_t j = 0; j < values.size(); ++j) {
      bool done = false;
      for (const auto& g : sel) done = done || g[key] == values[j];
      if (done) continue;
      stage_ = fmt::format("tune {} {}/{}", label, j + 1, values.size());
      json point = settings_of(best);
      point[key] = values[j];
      sel.push_back({{key, values[j]}, {"val_ap", val_ap(ckpt, "tune", flags_of(point))}});
      st_[state_key] = sel;
      save();
    }
    for (const auto& g : sel)
      if (g["val_ap"].get<double>() > best["val_ap"].get<double>()) {
        best["val_ap"] = g["val_ap"];
        best[key] = g[key];
      }
  };
  // The mean shift's seeding threshold: with it at the default 20 per pass
  // the cluster size above hardly matters, and crowded heaps of a small part
  // (the washer: 8.5 mm bins, 2-3 mm vote spread split over several bins)
  // lose whole instances to it (docs/inference.md, "Seeding").
  // Every point voting (visibility 0): below the grid's lowest threshold;
  // many of a small part's points are predicted below it (the mixed bin's
  // hex nut: 13 nut detections on validation at 0.1 and 40 members, 262 at 0
  // and 3; models/mixed_bin/README.md). Before the seeding, which it changes.
  tune_one("tune_visibility_zero", "visibility_threshold", {0.0}, "every point");
  // Sixteen test-time samples instead of four: more of a small or crowded
  // part's points reach the clustering (validation, session 16: L-bracket
  // 0.557 -> 0.581, T-pipe 0.798 -> 0.813, washer 0.883 -> 0.888; the
  // network's time grows fourfold, docs/inference.md). Before the seeding,
  // whose threshold is per pass.
  tune_one("tune_passes", "passes", {16}, "passes");
  tune_one("tune_bin_freq", "min_bin_freq", {10, 5, 3}, "seeding");
  if (a_.confidence_head) {
    // With the PPR-Net++ head: the fraction of each instance's most
    // confident votes that make its pose (its best value depends on the
    // part: docs/model.md); 1 (every member) unless another is better.
    tune_one("tune_confidence", "confidence_select", {0.5, 0.25, 0.1}, "confidence");
    if (!best.contains("confidence_select")) best["confidence_select"] = 1.0;
  }
  st_["inference"] = best;
  st_["stage_s"]["tune"] = t.s();
  st_["stage"] = "eval";
  save();
}

void Fit::stage_eval() {
  const pprnet::Stopwatch t;
  fs::create_directories(out_);
  // The model: the checkpoint that scored best on validation, without its
  // optimiser state (`pprnet model export`: a third of the size; the work
  // folder keeps the resumable one).
  child("exporting the model", "export",
        {"model", "export", (work_ / "best-ap.ckpt").string(), "--out",
         (out_ / "model.ckpt").string(), "--force"});
  const json& inf = st_["inference"];
  json inference_file = settings_of(inf);
  const std::vector<std::string> flags = flags_of(inference_file);
  inference_file["chosen_on"] =
      "validation heaps (seed " + std::to_string(a_.seed + 1) + "), Siléane AP";
  pprnet::io::write_json_file((out_ / "inference.json").string(), inference_file);
  json ev = st_.value("eval", json::object());
  struct Run {
    const char* key;
    const char* crop;
    bool icp;
  };
  std::vector<Run> runs{{"empty-bin", "empty-bin", false}, {"none", "none", false}};
  if (!a_.no_icp) runs.push_back({"empty-bin+icp", "empty-bin", true});
  for (const auto& r : runs) {
    if (ev.contains(r.key)) continue;
    stage_ = std::string("eval ") + r.key;
    const fs::path pred = work_ / (std::string("pred-test-") + r.key);
    std::vector<std::string> args{"predict", "--model", (out_ / "model.ckpt").string(),
                                  "--dataset", (work_ / "test").string(), "--crop", r.crop,
                                  "--out", pred.string(), "--force", "--quiet"};
    args.insert(args.end(), flags.begin(), flags.end());
    if (r.icp) args.push_back("--icp");
    child(std::string("predicting the test heaps (") + r.key + ")", "predict-test", args);
    ev[r.key] = json::parse(child_json(
        "evaluating on the test heaps", "eval-test",
        eval_args(work_ / "test", pred)));
    ev[r.key].erase("scenes");  // the per-scene table stays in the work folder
    if (ev[r.key].contains("classes"))
      for (auto& [c, e] : ev[r.key]["classes"].items()) e.erase("scenes");
    st_["eval"] = ev;
    save();
  }
  if (!st_.contains("latency")) {
    stage_ = "eval latency";
    std::vector<std::string> args{"bench", "predict", "--model", (out_ / "model.ckpt").string(),
                                  "--dataset", (work_ / "test").string(), "--scenes", "5",
                                  "--crop", "empty-bin", "--json"};
    st_["latency"] = json::parse(child_json("timing the model", "latency", args));
  }
  st_["stage_s"]["eval"] = t.s();
  st_["stage"] = "card";
  save();
}

void Fit::stage_card() {
  stage_ = "card";
  const json& ev = st_["eval"];
  // An AP, with its interval over the test piles when they are several
  // (eval's ap_interval: a bootstrap of drop cycles, eval/interval.h).
  const auto ap = [&](const char* k) {
    if (!ev.contains(k)) return std::string("—");
    std::string s = fmt::format("{:.3f}", ev[k].value("AP", 0.0));
    if (ev[k].contains("ap_interval") && ev[k]["ap_interval"]["units"].size() >= 2) {
      const json& iv = ev[k]["ap_interval"];
      s += fmt::format(" ({:.0f} %: {:.3f}–{:.3f} over {} piles)", 100 * iv.value("level", 0.95),
                       iv.value("low", 0.0), iv.value("high", 0.0), iv["units"].size());
    }
    return s;
  };
  // Time-to-AP picture.
  pprnet::draw::CurveSeries s{"validation AP", {20, 90, 200}, {}, {}};
  for (const auto& r : st_["rounds"]) {
    s.x.push_back(r["elapsed_s"].get<double>() / 60.0);
    s.y.push_back(r["val_ap"].get<double>());
  }
  pprnet::draw::CurveAxes axes;
  axes.x_label = "WALL TIME (MIN)";
  axes.log_y = false;
  pprnet::draw::write_curve_png((out_ / "time-to-ap.png").string(), {s},
                                 "Validation AP against wall time (pprnet fit)", axes);
  if (fs::exists(work_ / "run" / "curve.png"))
    fs::copy_file(work_ / "run" / "curve.png", out_ / "curve.png",
                  fs::copy_options::overwrite_existing);

  const std::string name = a_.name.empty() ? out_.filename().string() : a_.name;
  std::string what = a_.mesh.empty() ? "" : fmt::format("mesh `{}` ({}, symmetry `{}`)",
                                                        fs::path(a_.mesh).filename().string(),
                                                        a_.units, a_.symmetry);
  for (const auto& p : a_.parts) what += (what.empty() ? "" : ", ") + fmt::format("`{}`", p);
  std::string md;
  md += fmt::format("# {} — made by `pprnet fit`\n\n", name);
  md += fmt::format("Object(s): {}. {} class(es).\n\n", what,
                    a_.parts.empty() ? 1 : a_.parts.size());
  md += fmt::format(
      "**Wall time, {}: {}** (budget {:.2f} h) on this machine "
      "({} cores; `pprnet fit` with {} training rank(s)).\n\n",
      // Not "from nothing" when the weights came from another model, even
      // the shipped default start: the part's data and training are this
      // fit's, but the network had learnt on another part.
      a_.init_from.empty() ? std::string("from nothing to this card")
      : st_.contains("init_shipped")
          ? fmt::format("from the part to this card (the network started from the shipped {} "
                        "network's weights)",
                        st_.value("init_shipped", std::string()))
          : std::string("from the part to this card (the network started from `--init-from`'s "
                        "weights)"),
      hms(elapsed()), a_.hours, ::sysconf(_SC_NPROCESSORS_ONLN), ranks());
  md += "| stage | wall time |\n|---|---|\n";
  for (const char* k : {"data", "train", "tune", "eval"})
    md += fmt::format("| {} | {} |\n", k, hms(st_["stage_s"].value(k, 0.0)));
  md += "\n## Test (held-out heaps, Siléane protocol: occlusion ≤ 0.5, 0.1 × diameter)\n\n";
  md += fmt::format("{} scenes of seed {}, never used in training or tuning.\n\n", a_.test_scenes,
                    a_.seed + 2);
  md += "| crop | AP | AP + ICP |\n|---|---|---|\n";
  md += fmt::format("| empty-bin (what a user has) | {} | {} |\n", ap("empty-bin"),
                    ap("empty-bin+icp"));
  md += fmt::format("| none | {} | |\n", ap("none"));
  if (ev.contains("empty-bin") && ev["empty-bin"].contains("classes")) {
    md += "\nPer class (empty-bin, no ICP):\n\n| class | AP |\n|---|---|\n";
    for (const auto& [c, e] : ev["empty-bin"]["classes"].items())
      md += fmt::format("| {} {} | {:.3f} |\n", c,
                        std::stoul(c) < a_.parts.size() ? "`" + a_.parts[std::stoul(c)] + "`" : "",
                        e.value("AP", 0.0));
  }
  if (ev.contains("empty-bin") && ev["empty-bin"].contains("ap_by_size") &&
      ev["empty-bin"]["ap_by_size"].size() >= 2) {
    // How the figure falls as the bin fills (eval/interval.h, ap_by_scene_size).
    md += "\nBy scene size (empty-bin, no ICP; the last row is the fullest bins):\n\n"
          "| instances in the scene | scenes | AP |\n|---|---|---|\n";
    for (const auto& b : ev["empty-bin"]["ap_by_size"])
      md += fmt::format("| {}–{} | {} | {:.3f} |\n", b.value("min_instances", 0),
                        b.value("max_instances", 0), b.value("scenes", 0), b.value("ap", 0.0));
  }
  if (ev.contains("empty-bin")) md += breakdown_section(ev["empty-bin"]);
  if (st_.contains("latency")) {
    const json& l = st_["latency"];
    md += fmt::format("\nLatency (`pprnet bench predict`, 5 test scenes): {:.0f} ms end to end per "
                      "scene, network {:.0f} ms.\n",
                      l.value("end_to_end_ms", 0.0), l.value("network_ms", 0.0));
  }
  md += "\n## Time to AP (validation heaps, empty-bin crop, after each training round)\n\n";
  md += "![time to AP](time-to-ap.png)\n\n| round | epochs | steps | wall time | val loss | val AP |\n"
        "|---|---|---|---|---|---|\n";
  for (const auto& r : st_["rounds"])
    md += fmt::format("| {} | {} | {} | {} | {:.2f} | {:.3f} |\n", r["round"].get<int>(),
                      r["epochs"].get<int>(), r["steps"].get<int>(),
                      hms(r["elapsed_s"].get<double>()), r.value("val_loss", 0.0),
                      r["val_ap"].get<double>());
  md += fmt::format("\nThe model is round {}'s checkpoint (best validation AP).\n",
                    st_.value("best_round", 0));
  const json& inf = st_["inference"];
  md += fmt::format(
      "\n## Inference settings (chosen on validation, `inference.json`)\n\n"
      "`{}` (validation AP {:.3f}; grid of visibility 0.1/0.2/0.35 × cluster size 10/20/40 × "
      "score agreement/visibility, then every point voting (visibility 0), then 16 test-time "
      "passes instead of 4, then the seeding threshold 20/10/5/3 per pass at the best "
      "point{}).\n",
      fmt::join(flags_of(settings_of(inf)), " "), inf["val_ap"].get<double>(),
      inf.contains("confidence_select")
          ? ", then the confidence head's vote fraction 1/0.5/0.25/0.1"
          : "");
  const int states = a_.max_instances / eval_every();  // scenes a validation / test pile
  const auto piles = [&](int scenes) { return (scenes + states - 1) / states; };
  md += fmt::format(
      "\n## Data and training\n\n"
      "Bulk heaps (`generate --pile bulk`, 1…{} parts, structured-light sensor, per-cycle "
      "empty-bin captures): {} training (seed {}), {} validation (seed {}), {} test (seed {}) "
      "scenes{}; physics `{}`. Preset `{}`, batch {} per rank, Adam lr {} {}, empty-bin crop with a quarter of the scenes uncropped{}. Training curve: "
      "curve.png.\n",
      a_.max_instances, a_.train_scenes, a_.seed, a_.val_scenes, a_.seed + 1, a_.test_scenes,
      a_.seed + 2,
      eval_every() == 1
          ? std::string()
          : fmt::format(" (validation and test: the pile recorded every {} drops, {} states a "
                        "pile, so {} validation and {} test piles)",
                        eval_every(), states, piles(a_.val_scenes), piles(a_.test_scenes)),
      a_.physics, a_.preset, a_.batch, a_.lr,
      st_.contains("decay_epochs")
          ? fmt::format("decayed 0.7× every {} epochs from the third round on",
                        st_.value("decay_epochs", 0))
          : std::string("not decayed (the fit ended within two rounds)"),
      (a_.init_from.empty()
           ? std::string(", from random weights")
           : st_.contains("init_shipped")
                 ? fmt::format(", started from the shipped {} network (`{}`, fit's default start)",
                               st_.value("init_shipped", std::string()), a_.init_from)
                 : fmt::format(", started from `{}`", a_.init_from)) +
          (a_.class_balance > 0 ? fmt::format(", class balance α = {}", a_.class_balance)
                                : std::string()) +
          (a_.min_instances > 0
               ? fmt::format(", trained on the heaps of {} or more parts only", a_.min_instances)
               : std::string()) +
          (std::isnan(a_.visibility_power)
               ? std::string()
               : fmt::format(", visibility power γ = {}", a_.visibility_power)) +
          (std::isnan(a_.w_rotation) ? std::string()
                                     : fmt::format(", rotation loss weight {}", a_.w_rotation)) +
          (a_.rotation.empty() ? std::string()
                               : fmt::format(", rotation output `{}`", a_.rotation)) +
          (a_.confidence_head ? ", with the PPR-Net++ confidence head" : "") +
          (a_.point_features.empty()
               ? std::string()
               : fmt::format(", point features `{}` as input", a_.point_features)));
  md += fmt::format("\nReproduce: `pprnet fit {}`\n", st_.value("command", std::string()));
  pprnet::io::write_file_atomic((out_ / "README.md").string(), md);
  json summary = st_;
  summary.erase("tune_grid");
  pprnet::io::write_json_file((out_ / "fit.json").string(), summary);
  st_["stage"] = "done";
  save();
  progress(true);
  std::printf(
      "pprnet fit: %s in %s\n  test AP (empty-bin) %s, with ICP %s, no crop %s\n"
      "  best validation AP %.3f (round %d)\n  model %s, card %s\n",
      name.c_str(), hms(elapsed()).c_str(), ap("empty-bin").c_str(), ap("empty-bin+icp").c_str(),
      ap("none").c_str(), st_.value("best_val_ap", 0.0), st_.value("best_round", 0),
      (out_ / "model.ckpt").c_str(), (out_ / "README.md").c_str());
}

void Fit::run() {
  PPRNET_CHECK(!a_.parts.empty() || !a_.mesh.empty(), "fit: give --mesh FILE or --part NAME");
  PPRNET_CHECK(a_.parts.empty() || a_.mesh.empty(), "fit: give --mesh or --part, not both");
  PPRNET_CHECK(a_.hours > 0 && a_.hours <= 1000, "fit: --hours must be in (0, 1000] (got {})",
               a_.hours);
  PPRNET_CHECK(a_.eval_every < 0 || a_.max_instances % a_.eval_every == 0,
               "fit: --eval-state-every {} does not divide --max-instances {}", a_.eval_every,
               a_.max_instances);
  PPRNET_CHECK(a_.min_instances <= a_.max_instances,
               "fit: --min-instances {} is above --max-instances {}: no training heap would "
               "hold that many parts",
               a_.min_instances, a_.max_instances);
  out_ = a_.out;
  work_ = a_.work.empty() ? fs::path("work") / "fit" / out_.filename() : fs::path(a_.work);
  load_or_init();
  save();
  for (;;) {
    const std::string s = st_.value("stage", "data");
    if (s == "data") stage_data();
    else if (s == "train") stage_train();
    else if (s == "tune") stage_tune();
    else if (s == "eval") stage_eval();
    else if (s == "card") stage_card();
    else break;
  }
  if (st_.value("stage", "") == "done" && stage_ != "card")
    std::printf("pprnet fit: %s is complete (card %s); --restart starts over\n", work_.c_str(),
                (out_ / "README.md").c_str());
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(
      root, "fit",
      "From a mesh (or library parts) to a model with its card: data, training, tuning and "
      "evaluation in one resumable command with a wall-time budget");
  auto a = std::make_shared<Args>();
  cmd->add_option("--part", a->parts, "Library part (repeatable: a mixed bin, one class each)");
  cmd->add_option("--mesh", a->mesh, "The part's mesh (PLY/OBJ/STL)")->check(CLI::ExistingFile);
  cmd->add_option("--units", a->units, "Units of --mesh: m or mm")->capture_default_str();
  cmd->add_option("--symmetry", a->symmetry,
                  "Symmetry of --mesh: none | cyclic:N[:axis] | dihedral:N[:axis] | "
                  "revolution[:axis] | revolution-flip[:axis]")
      ->capture_default_str();
  cmd->add_option("--poseutils", a->poseutils, "poseutils.json for --mesh")->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "Model folder (model.ckpt, README.md card, figures)")->required();
  cmd->add_option("--work", a->work, "Work folder (data, runs, logs; default work/fit/NAME)");
  cmd->add_option("--name", a->name, "The model's name on its card (default: --out's name)");
  cmd->add_option("--hours", a->hours, "Wall-time budget of the whole fit")->capture_default_str();
  cmd->add_option("--train-scenes", a->train_scenes)->check(pprnet::cli::scene_count())->capture_default_str();
  cmd->add_option("--val-scenes", a->val_scenes)->check(pprnet::cli::scene_count())->capture_default_str();
  cmd->add_option("--test-scenes", a->test_scenes)->check(pprnet::cli::scene_count())->capture_default_str();
  cmd->add_option("--max-instances", a->max_instances, "Parts per heap cycle")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--eval-state-every", a->eval_every,
                  "Validation and test heaps: record the pile after every E-th drop (E divides "
                  "--max-instances; default: the largest leaving ten states a pile whose physics "
                  "fits in 5 % of --hours, 6 at 60 parts for a fast part)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", a->seed, "Training data seed (validation +1, test +2)")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_option("--preset", a->preset,
                  "Network preset (default wide; a resumed fit keeps its folder's, a fit "
                  "--init-from takes the checkpoint's)")
      ->check(CLI::IsMember(pprnet::model::preset_names()))
      ->capture_default_str();
  cmd->add_option("--physics", a->physics, "generate --physics")->capture_default_str();
  cmd->add_option("--init-from", a->init_from,
                  "Start from this checkpoint's weights, or `none`: random weights (default: "
                  "the shipped network of the preset, the T-pipe's for wide, the washer's for "
                  "fast; a resumed fit keeps its own)")
      ->check(CLI::IsMember({"none"}) | CLI::ExistingFile);
  cmd->add_option("--batch", a->batch, "Samples per step and rank")
      ->check(CLI::Range(2, 256))
      ->capture_default_str();
  cmd->add_option("--lr", a->lr)->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--class-balance", a->class_balance,
                  "train --class-balance: weigh a mixed bin's classes by (mean / own point "
                  "count)^α (0 = the paper)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--min-instances", a->min_instances,
                  "train --min-instances: train on the training heaps of at least this many "
                  "parts only (the fuller states of each pile; 0 = all); validation and test "
                  "keep every state")
      ->check(CLI::Range(0, 1 << 20))
      ->capture_default_str();
  cmd->add_option("--visibility-power", a->visibility_power,
                  "train --visibility-power γ: the pose terms weigh a point by its visibility "
                  "label^γ (not given: train's 1, the paper's; the L-bracket's recipe: 0)")
      ->check(CLI::Range(-1.0, 2.0));
  cmd->add_option("--w-rotation", a->w_rotation,
                  "train --w-rotation: the rotation loss weight (not given: train's 200, the "
                  "paper's; the L-bracket's recipe: 400)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--confidence-head", a->confidence_head,
                "train --confidence-head (PPR-Net++); tune then also picks the fraction of "
                "confident votes each pose uses (inference.json confidence_select)");
  cmd->add_option("--rotation", a->rotation,
                  "train --rotation: the rotation head's output (euler = the paper's, 6d, quat)")
      ->check(CLI::IsMember(pprnet::model::rotation_output_names()));
  cmd->add_option("--point-features", a->point_features,
                  "train --point-features: normals (each point's surface normal as the "
                  "network's input; docs/model.md)")
      ->check(CLI::IsMember(pprnet::model::point_feature_names()));
  cmd->add_option("--ranks", a->ranks, "Training processes (0: one per core, at most 2)")
      ->check(CLI::Range(0, 64));
  cmd->add_option("--round-minutes", a->round_minutes,
                  "Training time between two validation APs (the time-to-AP curve)")
      ->check(CLI::Range(1.0, 600.0))
      ->capture_default_str();
  cmd->add_flag("--no-icp", a->no_icp, "Skip the ICP evaluation");
  cmd->add_flag("--restart", a->restart, "Remove the work folder and start over");
  cmd->callback([a, cmd] {
    Args x = *a;
    x.preset_given = cmd->get_option("--preset")->count() > 0;
    x.init_given = cmd->get_option("--init-from")->count() > 0;
    for (const auto* o : cmd->get_options()) {
      if (o->count() == 0 || o->get_name() == "--help" || o->get_name() == "--restart") continue;
      for (const auto& v : o->results())
        x.command += (x.command.empty() ? "" : " ") + o->get_name() + (o->get_expected_min() == 0 ? "" : " " + v);
    }
    Fit f(x);
    f.run();
  });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
