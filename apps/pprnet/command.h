// apps/pprnet/command.h — how a subcommand plugs into the `pprnet` CLI.
//
// Each cmd_*.cpp defines its options and handler and registers itself:
//
//   static void setup(CLI::App& root) {
//     auto* cmd = pprnet::cli::subcommand(root, "eval", "Evaluate results");
//     auto opts = std::make_shared<EvalOptions>();
//     cmd->add_option("--gt", opts->gt_dir, "...")->required();
//     cmd->callback([opts] { run_eval(*opts); });
//   }
//   PPRNET_REGISTER_COMMAND(setup);
//
// Nested commands ("bench net") use subcommand(*subcommand(root, "bench"), "net").
// Handlers throw pprnet::Error on bad input; main() prints it and exits 1.
// A handler that wants another exit code throws pprnet::cli::ExitCode.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace pprnet::cli {

using Setup = std::function<void(CLI::App&)>;

/// The registered setups, in registration order.
std::vector<Setup>& registry();

struct Registrar {
  explicit Registrar(Setup s) { registry().push_back(std::move(s)); }
};

/// Finds the subcommand `name` of `parent`, or adds it with `description`.
CLI::App* subcommand(CLI::App& parent, const std::string& name,
                     const std::string& description = "");

/// Thrown by a handler to exit with `code` without an error message.
struct ExitCode {
  int code;
};

// Bounds of counts given on the command line: a negative number or a typo
// must be an error, not "all", a wrapped 2^64-1 or a job of 57,000 hours.
inline constexpr int64_t kMaxScenes = 1000000;    ///< scenes of one command
inline constexpr int kMaxThreads = 1024;          ///< any --threads / --workers
inline constexpr int64_t kMaxPoints = 1 << 20;    ///< points given to the network

/// --seed: a non-negative integer (CLI11 would store "-1" as 2^64-1).
inline const CLI::Validator& seed_check() { return CLI::NonNegativeNumber; }
/// --scenes of a command over a dataset: -1 (all) or 0..kMaxScenes.
inline CLI::Range scenes_or_all() { return CLI::Range(int64_t{-1}, kMaxScenes); }
/// --scenes of a command that makes them: 1..kMaxScenes.
inline CLI::Range scene_count() { return CLI::Range(int64_t{1}, kMaxScenes); }
/// --threads (0: the default) and --workers.
inline CLI::Range thread_count() { return CLI::Range(0, kMaxThreads); }

/// --tiles and --tile-margin (docs/inference.md, "Tiled sampling"), for
/// predict and train; `tiles_help` says what the tiles do there.
inline void add_tile_options(CLI::App* cmd, int& tiles, double& margin, const std::string& tiles_help) {
  cmd->add_option("--tiles", tiles, tiles_help)->check(CLI::Range(1, 8))->capture_default_str();
  cmd->add_option("--tile-margin", margin,
                  "Metres a tile's core is grown by (0: half the largest part diameter)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

}  // namespace pprnet::cli

#define PPRNET_CLI_CONCAT2(a, b) a##b
#define PPRNET_CLI_CONCAT(a, b) PPRNET_CLI_CONCAT2(a, b)
#define PPRNET_REGISTER_COMMAND(fn) \
  static ::pprnet::cli::Registrar PPRNET_CLI_CONCAT(pprnet_registrar_, __LINE__)(fn)
