// Arguments the CLI must refuse (issue 12 §2): negative or absurd counts and
// seeds, predict writing into a dataset's own folders or over earlier
// results without --force. Runs the built binary (skips when it is absent).
#include "pprnet/core/error.h"
#include "pprnet/infer/dataset_predict.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace fs = std::filesystem;

namespace {

struct Proc {
  int status = -1;
  std::string out;
};

Proc run(const std::string& args) {
  const fs::path bin = fs::path(PPRNET_BINARY_DIR) / "pprnet";
  Proc r;
  FILE* p = ::popen((bin.string() + " " + args + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

class CmdArgs : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(fs::path(PPRNET_BINARY_DIR) / "pprnet")) GTEST_SKIP() << "no pprnet binary";
    root_ = fs::temp_directory_path() / ("pprnet_cmd_args_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    // A dataset's layout (enough for the checks, which run before any work).
    ds_ = root_ / "ds";
    fs::create_directories(ds_ / "gt");
    fs::create_directories(ds_ / "depth");
    std::ofstream(ds_ / "camera_params.txt") << "width\t64\n";
    std::ofstream(ds_ / "gt" / "scene_0000.json") << "[]";
    model_ = (fs::path(PPRNET_SOURCE_DIR) / "models" / "washer" / "model.ckpt").string();
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  std::string predict(const std::string& rest) const {
    return "predict --model " + model_ + " --dataset " + ds_.string() + " " + rest;
  }
  fs::path root_, ds_;
  std::string model_;
};

void expect_refused(const Proc& p, const std::string& needle) {
  EXPECT_NE(p.status, 0) << p.out;
  EXPECT_NE(p.out.find(needle), std::string::npos) << p.out;
}

TEST_F(CmdArgs, PredictNeverWritesIntoTheDatasetsFolders) {
  const std::string gt_before = [&] {
    std::ifstream in(ds_ / "gt" / "scene_0000.json");
    return std::string(std::istreambuf_iterator<char>(in), {});
  }();
  expect_refused(run(predict("--out " + (ds_ / "gt").string())), "dataset's own folders");
  expect_refused(run(predict("--out " + ds_.string())), "dataset folder");
  expect_refused(run(predict("--out " + (ds_ / "depth" / "x").string())), "dataset's own folders");
  // One scene into a dataset's gt/ folder: refused too.
  expect_refused(run("predict --model " + model_ + " --depth d.png --camera c.txt --out " +
                     (ds_ / "gt" / "scene_0000.json").string()),
                 "dataset's own folders");
  std::ifstream in(ds_ / "gt" / "scene_0000.json");
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), gt_before);
}

TEST_F(CmdArgs, PredictKeepsEarlierResultsWithoutForce) {
  const fs::path res = root_ / "results";
  fs::create_directories(res);
  std::ofstream(res / "scene_0000.json") << "[]";
  expect_refused(run(predict("--out " + res.string())), "--force");
}

TEST_F(CmdArgs, NegativeAndAbsurdCountsAreRefused) {
  const std::string out = " --out " + (root_ / "r").string();
  expect_refused(run(predict("--scenes -5" + out)), "--scenes");
  expect_refused(run(predict("--seed -1" + out)), "--seed");
  expect_refused(run(predict("--num-points 100000000" + out)), "--num-points");
  expect_refused(run(predict("--threads -2" + out)), "--threads");
  expect_refused(run("generate --part brick --out " + (root_ / "g").string() +
                     " --scenes 2147483648"),
                 "--scenes");
  expect_refused(run("generate --part brick --out " + (root_ / "g").string() + " --scenes -3"),
                 "--scenes");
  expect_refused(run("generate --part brick --out " + (root_ / "g").string() +
                     " --scenes 2 --seed -1"),
                 "--seed");
  const std::string train = "train --data " + ds_.string() + " --out " + (root_ / "t").string();
  expect_refused(run(train + " --seed -1"), "--seed");
  expect_refused(run(train + " --epochs 0"), "--epochs");
  expect_refused(run(train + " --batch -4"), "--batch");
  expect_refused(run(train + " --workers 0"), "--workers");
  expect_refused(run(train + " --checkpoint-every 0"), "--checkpoint-every");
  expect_refused(run("baseline ppf --dataset " + ds_.string() + out + " --scenes -5"), "--scenes");
  expect_refused(run("serve --model " + model_ + " --threads 0"), "--threads");
  expect_refused(run("serve --model " + model_ + " --queue -1"), "--queue");
  expect_refused(run("serve --model " + model_ + " --max-connections 0"), "--max-connections");
  EXPECT_FALSE(fs::exists(root_ / "g"));
  EXPECT_FALSE(fs::exists(root_ / "t"));
}

TEST(ResultsDestination, LibraryCheck) {
  const fs::path root =
      fs::temp_directory_path() / ("pprnet_dest_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root / "ds" / "gt");
  std::ofstream(root / "ds" / "camera_params.txt") << "width\t64\n";
  using pprnet::infer::check_results_destination;
  const std::string ds = (root / "ds").string();
  EXPECT_THROW(check_results_destination(ds + "/gt", ds, true, false), pprnet::Error);
  EXPECT_THROW(check_results_destination(ds + "/gt/", ds, true, true), pprnet::Error);
  EXPECT_THROW(check_results_destination(ds + "/gt/../gt", "", true, true), pprnet::Error);
  EXPECT_THROW(check_results_destination(ds, ds, true, true), pprnet::Error);
  EXPECT_NO_THROW(check_results_destination(ds + "/results", ds, true, false));
  EXPECT_NO_THROW(check_results_destination((root / "elsewhere").string(), ds, true, false));
  fs::create_directories(root / "full");
  std::ofstream(root / "full" / "a.json") << "[]";
  EXPECT_THROW(check_results_destination((root / "full").string(), ds, true, false), pprnet::Error);
  EXPECT_NO_THROW(check_results_destination((root / "full").string(), ds, true, true));
  EXPECT_NO_THROW(check_results_destination((root / "one.json").string(), "", false, false));
  fs::remove_all(root);
}

}  // namespace
