// apps/pprnet/child_process.h — running this program's own subcommands as
// child processes (pprnet fit, pprnet bench train): each stage is the real
// command, with its own log, and several ranks can run side by side.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace pprnet::cli {

/// This executable's path (/proc/self/exe).
std::string self_exe();

/// Starts args[0] with `args`, this process's environment plus `extra_env`
/// ("NAME=value", replacing a variable of the same name), stdout and stderr
/// appended to `log` — or, with `stdout_path`, stdout written to that file
/// (truncated) and stderr to `log`. Throws pprnet::Error when it cannot start.
pid_t spawn_child(const std::vector<std::string>& args, const std::vector<std::string>& extra_env,
                  const std::string& log, const std::string& stdout_path = "");

struct ChildExit {
  bool ok = false;          ///< exited with status 0
  int status = 0;           ///< exit code, or the signal number when `signaled`
  bool signaled = false;
  double peak_rss_mb = 0;   ///< its peak resident set
};

/// Waits for `pid`. With `poll` set, calls it about every `poll_s` seconds
/// while the child runs (progress lines).
ChildExit wait_child(pid_t pid, void (*poll)(void*) = nullptr, void* ctx = nullptr,
                     double poll_s = 2.0);

/// "exit code 3" / "signal 9 (Killed)".
std::string describe(const ChildExit& e);

}  // namespace pprnet::cli
