// `pprnet serve` as a process: it prints its port, answers, and on SIGTERM
// finishes and exits 0 (skips without the binary or the shipped model).
#include "pprnet/io/json_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <httplib.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>

extern char** environ;

namespace fs = std::filesystem;

TEST(ServeCli, AnswersAndStopsCleanlyOnSigterm) {
  const fs::path bin = fs::path(PPRNET_BINARY_DIR) / "pprnet";
  const fs::path model = fs::path(PPRNET_SOURCE_DIR) / "models" / "washer" / "model.ckpt";
  if (!fs::exists(bin) || !fs::exists(model)) GTEST_SKIP() << "no binary or model";
  int out[2];
  ASSERT_EQ(::pipe(out), 0);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, out[1], 1);
  posix_spawn_file_actions_addclose(&fa, out[0]);
  const std::string b = bin.string(), m = model.string();
  const char* argv[] = {b.c_str(), "serve", "--model", m.c_str(), "--port", "0",
                        "--torch-threads", "1", nullptr};
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, b.c_str(), &fa, nullptr, const_cast<char**>(argv), environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  ::close(out[1]);
  // "pprnet serve: MODEL on http://127.0.0.1:PORT (...)"
  std::string line;
  char c;
  while (::read(out[0], &c, 1) == 1 && c != '\n') line += c;
  const auto at = line.find("http://127.0.0.1:");
  ASSERT_NE(at, std::string::npos) << line;
  const int port = std::stoi(line.substr(at + 17));
  httplib::Client cl("127.0.0.1", port);
  cl.set_read_timeout(30, 0);
  auto h = cl.Get("/health");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  // The model's own settings (models/washer/inference.json) are the
  // service's defaults, not the library's.
  const nlohmann::json inf = pprnet::io::read_json_file((model.parent_path() / "inference.json").string());
  const nlohmann::json opts = nlohmann::json::parse(h->body).at("options");
  for (const char* k : {"visibility_threshold", "min_members", "min_bin_freq", "score"})
    if (inf.contains(k)) {
      EXPECT_EQ(opts.at(k), inf.at(k)) << k << " in " << h->body;
    }
  ::kill(pid, SIGTERM);
  int st = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (::waitpid(pid, &st, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(20)) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &st, 0);
      FAIL() << "serve did not stop within 20 s of SIGTERM";
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::close(out[0]);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}
