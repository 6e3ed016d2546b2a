#include "child_process.h"

#include "pprnet/core/error.h"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

extern char** environ;

namespace pprnet::cli {

std::string self_exe() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

pid_t spawn_child(const std::vector<std::string>& args, const std::vector<std::string>& extra_env,
                  const std::string& log, const std::string& stdout_path) {
  PPRNET_CHECK(!args.empty(), "spawn_child: no program");
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string s(*e);
    bool replaced = false;
    for (const auto& x : extra_env)
      if (s.substr(0, s.find('=')) == x.substr(0, x.find('='))) replaced = true;
    if (!replaced) env.push_back(s);
  }
  env.insert(env.end(), extra_env.begin(), extra_env.end());
  std::vector<char*> envp, argv;
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::vector<std::string> a = args;
  for (auto& x : a) argv.push_back(x.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (stdout_path.empty()) {
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
  } else {
    posix_spawn_file_actions_addopen(&fa, 1, stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  }
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, a[0].c_str(), &fa, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&fa);
  PPRNET_CHECK(rc == 0, "cannot start {}: {}", a[0], std::strerror(rc));
  return pid;
}

ChildExit wait_child(pid_t pid, void (*poll)(void*), void* ctx, double poll_s) {
  ChildExit out;
  int status = 0;
  struct rusage ru {};
  const auto period = std::chrono::duration<double>(poll_s);
  auto next = std::chrono::steady_clock::now() + period;
  for (;;) {
    const pid_t r = ::wait4(pid, &status, poll != nullptr ? WNOHANG : 0, &ru);
    if (r == pid) break;
    if (r < 0 && errno == EINTR) continue;
    PPRNET_CHECK(r >= 0, "waiting for process {}: {}", pid, std::strerror(errno));
    // r == 0: still running (WNOHANG)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (std::chrono::steady_clock::now() >= next) {
      poll(ctx);
      next += period;
    }
  }
  out.peak_rss_mb = static_cast<double>(ru.ru_maxrss) / 1024.0;
  if (WIFEXITED(status)) {
    out.status = WEXITSTATUS(status);
    out.ok = out.status == 0;
  } else if (WIFSIGNALED(status)) {
    out.signaled = true;
    out.status = WTERMSIG(status);
  }
  return out;
}

std::string describe(const ChildExit& e) {
  if (e.signaled) return "signal " + std::to_string(e.status) + " (" + strsignal(e.status) + ")";
  return "exit code " + std::to_string(e.status);
}

}  // namespace pprnet::cli
