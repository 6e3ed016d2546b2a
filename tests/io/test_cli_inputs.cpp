// End-to-end checks of the CLI on hostile inputs (issue 12 §1; skipped when
// the pprnet binary is absent): one "pprnet: error: ..." line and exit 1,
// never a crash; logs on stderr, so `--json` output on stdout parses.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace fs = std::filesystem;

namespace {

struct Proc {
  int status = -1;  // exit code, or 128 + signal
  std::string out;
};

Proc run(const std::string& cmd) {
  Proc r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return r;
}

class CliInputs : public ::testing::Test {
 protected:
  void SetUp() override {
    bin_ = (fs::path(PPRNET_BINARY_DIR) / "pprnet").string();
    if (!fs::exists(bin_)) GTEST_SKIP() << "no " << bin_;
    dir_ = fs::temp_directory_path() / ("pprnet_cli_inputs_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string write(const std::string& name, const std::string& content) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  }
  std::string bin_;
  fs::path dir_;
};

TEST_F(CliInputs, NegativeFaceIndexIsOneErrorLine) {
  // Was: exit 139 (Assimp segfault).
  const std::string p = write(
      "neg.ply",
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 -5\n");
  const Proc r = run(bin_ + " object info " + p + " 2>&1");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_EQ(r.out.rfind("pprnet: error: ", 0), 0u) << r.out;
  EXPECT_NE(r.out.find(p), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
}

TEST_F(CliInputs, JsonOutputHasNoLogLines) {
  // An open mesh: a warning is logged, on stderr; stdout is the JSON alone.
  const std::string p = write("open.obj",
                              "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                              "f 1 3 2\nf 1 2 4\nf 1 4 3\n");
  const Proc r = run(bin_ + " object info --json " + p + " 2>/dev/null");
  ASSERT_EQ(r.status, 0) << r.out;
  nlohmann::json j;
  ASSERT_NO_THROW(j = nlohmann::json::parse(r.out)) << r.out;
  EXPECT_EQ(j["triangles"].get<int>(), 3);
  const Proc e = run(bin_ + " object info --json " + p + " 2>&1 >/dev/null");
  EXPECT_NE(e.out.find("[warning]"), std::string::npos) << e.out;
}

}  // namespace
