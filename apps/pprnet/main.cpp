// pprnet — command-line entry point. Parses options into structs, calls the
// library, writes results. All logic lives in the library (src/pprnet/).
#include "command.h"
#include "pprnet/core/error.h"

#include <malloc.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <climits>
#include <cstdio>
#include <cstdlib>
#include <exception>

namespace pprnet::cli {

std::vector<Setup>& registry() {
  static std::vector<Setup> r;
  return r;
}

CLI::App* subcommand(CLI::App& parent, const std::string& name, const std::string& description) {
  for (auto* sub : parent.get_subcommands([](CLI::App*) { return true; }))
    if (sub->get_name() == name) return sub;
  auto* sub = parent.add_subcommand(name, description);
  return sub;
}

}  // namespace pprnet::cli

namespace {

// Keep freed memory in the process for reuse. By default glibc serves every
// block above 32 MB (the network's first-level activations) with a fresh
// mmap and unmaps it on free, so every forward pass pays first-touch page
// faults again (~6 µs per 4 KB page on these machines, SPEC §6). Measured
// with `pprnet bench net --preset paper --threads 2`: forward 1304 ms with
// glibc's defaults, 552 ms with these settings. PPRNET_SYSTEM_MALLOC=1 keeps
// the defaults.
void configure_allocator() {
  const char* keep = std::getenv("PPRNET_SYSTEM_MALLOC");
  if (keep && std::string(keep) == "1") return;
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
  mallopt(M_TOP_PAD, 64 << 20);
}

}  // namespace

int main(int argc, char** argv) {
  configure_allocator();
  // Logs go to stderr: stdout carries results (--json output must parse).
  spdlog::set_default_logger(spdlog::stderr_color_mt("pprnet"));
  CLI::App app{
      "pprnet: find every part in a bin — class, points and symmetry-aware 6D pose "
      "(PPR-Net) — from one depth image or point cloud"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("pprnet 0.1.0"));
  bool verbose = false, quiet = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging");
  app.add_flag("-q,--quiet", quiet, "Only warnings and errors");
  app.parse_complete_callback([&] {
    spdlog::set_pattern("%^[%l]%$ %v");
    spdlog::set_level(verbose ? spdlog::level::debug
                              : quiet ? spdlog::level::warn : spdlog::level::info);
  });
  for (auto& setup : pprnet::cli::registry()) setup(app);
  // Group parents (e.g. "bench") need a child command.
  for (auto* sub : app.get_subcommands([](CLI::App*) { return true; }))
    if (!sub->get_subcommands([](CLI::App*) { return true; }).empty())
      sub->require_subcommand(1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const pprnet::cli::ExitCode& e) {
    return e.code;
  } catch (const pprnet::Error& e) {
    std::fprintf(stderr, "pprnet: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pprnet: internal error: %s\n", e.what());
    return 2;
  }
  return 0;
}
