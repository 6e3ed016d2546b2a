#include "pprnet/model/benchmark.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/model/loss.h"
#include "pprnet/model/pprnet_net.h"

#include <ATen/Parallel.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <functional>

namespace pprnet::model {

namespace {

std::string first_line(std::string s) {
  if (auto nl = s.find('\n'); nl != std::string::npos) s.resize(nl);
  return s;
}

double median_ms(int warmup, int iters, const std::function<void()>& f) {
  for (int i = 0; i < warmup; ++i) f();
  std::vector<double> t;
  for (int i = 0; i < std::max(1, iters); ++i) {
    const Stopwatch sw;
    f();
    t.push_back(sw.ms());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

/// A depth-scan-like cloud (metres): points on a bumpy height field over a
/// 0.4 × 0.3 m bin, like the top surface of a pile.
torch::Tensor scene_cloud(int64_t B, int64_t N, uint64_t seed) {
  torch::manual_seed(seed);
  auto xy = torch::rand({B, N, 2});
  auto x = xy.select(2, 0) * 0.4, y = xy.select(2, 1) * 0.3;
  auto z =
      0.1 * torch::abs(torch::sin(x * 25.0) * torch::cos(y * 20.0)) + 0.002 * torch::randn({B, N});
  return torch::stack({x, y, z}, 2).contiguous();
}

double measure_mm_gflops(int warmup, int iters) {
  const int64_t n = 2048;
  torch::NoGradGuard ng;
  auto a = torch::rand({n, n}), b = torch::rand({n, n}), c = torch::empty({n, n});
  const double ms = median_ms(warmup, iters, [&] { torch::mm_out(c, a, b); });
  return 2.0 * double(n) * n * n / (ms * 1e-3) / 1e9;
}

std::vector<OpTiming> time_ops(const NetBenchOptions& o) {
  torch::NoGradGuard ng;
  // Paper sizes, millimetres (net units).
  const auto xyz = scene_cloud(1, 16384, 1) * 1000.0;
  const auto xyz_t = xyz.transpose(1, 2).contiguous();
  const auto centres_idx = ops::furthest_point_sample(xyz, 4096);
  const auto centres = ops::gather_points(xyz_t, centres_idx).transpose(1, 2).contiguous();
  const auto c1024 = centres.narrow(1, 0, 1024).contiguous();
  const auto nbr = ops::ball_query(centres, xyz, 30.0, 32);
  const auto feat195 = torch::rand({1, 195, 4096});
  const auto nbr2 = ops::ball_query(c1024, centres, 60.0, 32);
  const auto feat128 = torch::rand({1, 128, 4096});
  const auto [d2, nn_idx] = ops::three_nn(xyz, centres);
  const auto w = torch::full_like(d2, 1.0 / 3);

  struct Case {
    std::string name, sizes;
    std::function<void(bool)> run;
  };
  std::vector<Case> cases{
      {"furthest_point_sample", "[1,16384,3] -> 4096",
       [&](bool ref) {
         ref ? (void)ops::reference::furthest_point_sample(xyz, 4096)
             : (void)ops::furthest_point_sample(xyz, 4096);
       }},
      {"ball_query", "4096 centres in [1,16384,3], r 30 mm, 32",
       [&](bool ref) {
         ref ? (void)ops::reference::ball_query(centres, xyz, 30.0, 32)
             : (void)ops::ball_query(centres, xyz, 30.0, 32);
       }},
      {"group_points", "[1,195,4096] by [1,1024,32]",
       [&](bool ref) {
         ref ? (void)ops::reference::group_points(feat195, nbr2)
             : (void)ops::group_points(feat195, nbr2);
       }},
      {"gather_points", "[1,3,16384] by [1,4096]",
       [&](bool ref) {
         ref ? (void)ops::reference::gather_points(xyz_t, centres_idx)
             : (void)ops::gather_points(xyz_t, centres_idx);
       }},
      {"three_nn", "16384 unknown, 4096 known",
       [&](bool ref) {
         ref ? (void)ops::reference::three_nn(xyz, centres) : (void)ops::three_nn(xyz, centres);
       }},
      {"three_interpolate", "[1,128,4096] -> 16384",
       [&](bool ref) {
         ref ? (void)ops::reference::three_interpolate(feat128, nn_idx, w)
             : (void)ops::three_interpolate(feat128, nn_idx, w);
       }},
  };
  (void)nbr;
  std::vector<OpTiming> out;
  for (const auto& c : cases) {
    OpTiming t;
    t.name = c.name;
    t.sizes = c.sizes;
    t.custom_ms = median_ms(o.warmup, o.iters, [&] { c.run(false); });
    if (o.with_reference) {
      try {
        t.reference_ms = median_ms(1, std::max(1, o.iters / 2), [&] { c.run(true); });
      } catch (const std::exception& e) {
        t.reference_error = first_line(e.what());
      }
    }
    out.push_back(t);
  }
  return out;
}

PresetTiming time_preset(const std::string& name, const NetBenchOptions& o, double mm_gflops) {
  const NetConfig cfg = preset_by_name(name, o.num_classes);
  PresetTiming t;
  t.preset = name;
  t.npoints = cfg.npoints;
  t.gmacs = count_macs(cfg, cfg.npoints).total() / 1e9;
  t.gmacs_as_run = count_macs(cfg, cfg.npoints, MacMode::AsRun).total() / 1e9;
  torch::manual_seed(0);
  PPRNet net(cfg);
  t.parameters = net->num_parameters();
  const auto x1 = scene_cloud(1, cfg.npoints, 2);
  {
    net->eval();
    torch::NoGradGuard ng;
    net->set_backend(ops::Backend::Custom);
    t.forward_ms = median_ms(o.warmup, o.iters, [&] { net->forward(x1); });
    if (o.profile) t.forward_profile = record_profile([&] { net->forward(x1); }, o.profile_top);
    if (o.with_reference) {
      net->set_backend(ops::Backend::Reference);
      try {
        t.forward_ref_ms = median_ms(1, std::max(1, o.iters / 2), [&] { net->forward(x1); });
        t.forward_speedup_vs_torch_ops = t.forward_ref_ms / t.forward_ms;
      } catch (const std::exception& e) {
        t.reference_error = first_line(e.what());
      }
      net->set_backend(ops::Backend::Custom);
    }
  }
  t.achieved_gflops = 2.0 * t.gmacs / (t.forward_ms * 1e-3);
  t.fraction_of_mm = mm_gflops > 0 ? t.achieved_gflops / mm_gflops : 0;
  if (o.with_train) {
    const int64_t B = std::max(2, o.train_batch);
    t.train_batch = int(B);
    net->train();
    const auto xb = scene_cloud(B, cfg.npoints, 3);
    LossTargets tg;
    tg.centres = xb + 0.01 * torch::randn_like(xb);
    tg.rotations = euler_to_matrix(torch::rand({B, cfg.npoints, 3}) * 3.0);
    tg.visibility = torch::rand({B, cfg.npoints});
    if (cfg.num_classes > 1)
      tg.class_ids = torch::randint(0, cfg.num_classes, {B, cfg.npoints}, torch::kLong);
    std::vector<ClassSymmetry> classes(size_t(cfg.num_classes));
    for (auto& c : classes) c.Lambda = Vec3(0.02, 0.03, 0.04).asDiagonal();
    const auto step = [&] {
      net->zero_grad();
      const auto out = net->forward(xb);
      compute_loss(out, tg, classes).total.backward();
    };
    const double ms = median_ms(1, std::max(1, o.iters / 2), step);
    t.train_ms_per_sample = ms / double(B);
    if (o.profile) t.train_profile = record_profile(step, o.profile_top);
  }
  return t;
}

}  // namespace

NetBenchReport run_net_benchmark(const NetBenchOptions& o) {
  for (const auto& p : o.presets) (void)preset_by_name(p);  // validate names first
  if (o.threads > 0) at::set_num_threads(o.threads);
  NetBenchReport r;
  r.threads = at::get_num_threads();
  r.mm_gflops = measure_mm_gflops(1, 3);
  if (o.with_ops) r.ops = time_ops(o);
  for (const auto& p : o.presets) r.presets.push_back(time_preset(p, o, r.mm_gflops));
  return r;
}

namespace {
nlohmann::json profile_json(const Profile& p) {
  auto rows = [](const std::vector<ProfileRow>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& r : v)
      a.push_back({{"name", r.name}, {"ms", r.ms}, {"calls", r.calls}, {"share", r.share}});
    return a;
  };
  return {{"wall_ms", p.wall_ms},
          {"operator_ms", p.operator_ms},
          {"layers", rows(p.layers)},
          {"operators", rows(p.ops)}};
}
}  // namespace

nlohmann::json to_json(const NetBenchReport& r) {
  nlohmann::json j;
  j["threads"] = r.threads;
  j["mm_gflops"] = r.mm_gflops;
  j["ops"] = nlohmann::json::array();
  for (const auto& o : r.ops) {
    nlohmann::json e{{"name", o.name}, {"sizes", o.sizes}, {"custom_ms", o.custom_ms}};
    if (o.reference_ms > 0) {
      e["reference_ms"] = o.reference_ms;
      e["speedup"] = o.reference_ms / o.custom_ms;
    }
    if (!o.reference_error.empty()) e["reference_error"] = o.reference_error;
    j["ops"].push_back(e);
  }
  j["presets"] = nlohmann::json::array();
  for (const auto& p : r.presets) {
    nlohmann::json e{{"preset", p.preset},
                     {"npoints", p.npoints},
                     {"parameters", p.parameters},
                     {"gmacs", p.gmacs},
                     {"gmacs_as_run", p.gmacs_as_run},
                     {"forward_ms", p.forward_ms},
                     {"achieved_gflops", p.achieved_gflops},
                     {"fraction_of_mm", p.fraction_of_mm}};
    if (p.forward_ref_ms > 0) {
      e["forward_torch_ops_ms"] = p.forward_ref_ms;
      e["forward_speedup_vs_torch_ops"] = p.forward_speedup_vs_torch_ops;
    }
    if (!p.reference_error.empty()) e["reference_error"] = p.reference_error;
    if (p.train_batch > 0) {
      e["train_batch"] = p.train_batch;
      e["train_ms_per_sample"] = p.train_ms_per_sample;
    }
    if (p.forward_profile) e["forward_profile"] = profile_json(*p.forward_profile);
    if (p.train_profile) e["train_profile"] = profile_json(*p.train_profile);
    j["presets"].push_back(e);
  }
  return j;
}

std::string to_text(const NetBenchReport& r) {
  std::string s =
      fmt::format("torch threads: {}   torch::mm 2048²: {:.1f} GFLOP/s\n", r.threads, r.mm_gflops);
  if (!r.ops.empty()) {
    s += fmt::format("\n{:<22} {:<42} {:>10} {:>12} {:>8}\n", "operator", "sizes", "custom ms",
                     "torch ops ms", "speedup");
    for (const auto& o : r.ops)
      s += fmt::format(
          "{:<22} {:<42} {:>10.2f} {:>12} {:>8}\n", o.name, o.sizes, o.custom_ms,
          o.reference_ms > 0 ? fmt::format("{:.2f}", o.reference_ms) : "-",
          o.reference_ms > 0 ? fmt::format("{:.1f}x", o.reference_ms / o.custom_ms) : "-");
  }
  for (const auto& p : r.presets) {
    s += fmt::format(
        "\npreset {} ({} points, {:.2f} M parameters, {:.2f} G MACs; {:.2f} G as run)\n"
        "  forward (batch 1, eval):         {:8.1f} ms   {:.1f} GFLOP/s = {:.0f}% of mm"
        " (nominal MACs)\n",
        p.preset, p.npoints, p.parameters / 1e6, p.gmacs, p.gmacs_as_run, p.forward_ms,
        p.achieved_gflops, 100.0 * p.fraction_of_mm);
    if (p.forward_ref_ms > 0)
      s += fmt::format("  forward with plain-torch ops:    {:8.1f} ms   speedup {:.2f}x\n",
                       p.forward_ref_ms, p.forward_speedup_vs_torch_ops);
    if (!p.reference_error.empty())
      s += fmt::format("  forward with plain-torch ops failed: {}\n", p.reference_error);
    if (p.train_batch > 0)
      s += fmt::format("  forward+backward (batch {}):      {:8.1f} ms per sample\n", p.train_batch,
                       p.train_ms_per_sample);
    if (p.forward_profile)
      s += format_profile(*p.forward_profile, "profile of one forward (batch 1, eval)");
    if (p.train_profile)
      s += format_profile(*p.train_profile,
                          fmt::format("profile of one training step (batch {})", p.train_batch));
  }
  return s;
}

}  // namespace pprnet::model
