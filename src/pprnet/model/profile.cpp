#include "pprnet/model/profile.h"

#include "pprnet/core/stopwatch.h"

#include <fmt/format.h>
#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <map>
#include <unordered_map>

namespace pprnet::model {

namespace {

struct Open {
  uint64_t handle;
  const std::string* name;
  double start, child_us;
  bool layer;
  bool repeat;  ///< directly inside a range of the same name (an op re-dispatched to its kernel)
};

bool is_layer(const std::string& n) { return n.rfind(kLayerScopePrefix, 0) == 0; }

}  // namespace

Profile aggregate_profile(const std::vector<ProfileEvent>& events, double wall_ms, size_t top) {
  struct Acc {
    double us = 0;
    int64_t calls = 0;
  };
  std::map<std::string, Acc> ops;
  std::vector<std::pair<std::string, Acc>> layers;  // in first-seen order
  struct Thread {
    std::vector<Open> open;
    double last_us = 0;
  };
  std::unordered_map<uint64_t, Thread> threads;
  auto close = [&](std::vector<Open>& st, double end) {
    const Open o = st.back();
    st.pop_back();
    if (o.repeat) {  // the same call as the enclosing range: its children are that range's
      st.back().child_us += o.child_us;
      return;
    }
    const double incl = std::max(0.0, end - o.start);
    if (!st.empty()) st.back().child_us += incl;
    if (!o.layer) {
      Acc& a = ops[*o.name];
      a.us += std::max(0.0, incl - o.child_us);
      ++a.calls;
      return;
    }
    const std::string name = o.name->substr(std::char_traits<char>::length(kLayerScopePrefix));
    auto it = std::find_if(layers.begin(), layers.end(), [&](const auto& l) { return l.first == name; });
    if (it == layers.end()) it = layers.insert(layers.end(), {name, Acc{}});
    it->second.us += incl;
    ++it->second.calls;
  };
  for (const ProfileEvent& e : events) {
    Thread& t = threads[e.thread];
    t.last_us = std::max(t.last_us, e.us);
    auto& st = t.open;
    if (e.push) {
      const bool repeat = !st.empty() && *st.back().name == e.name;
      st.push_back({e.handle, &e.name, e.us, 0.0, is_layer(e.name), repeat});
      continue;
    }
    auto it = std::find_if(st.rbegin(), st.rend(), [&](const Open& o) { return o.handle == e.handle; });
    if (it == st.rend()) continue;  // a pop whose push was not recorded
    const size_t depth = size_t(st.rend() - it);  // the matching entry is st[depth − 1]
    while (st.size() >= depth) close(st, e.us);
  }
  for (auto& [id, t] : threads)
    while (!t.open.empty()) close(t.open, t.last_us);

  Profile p;
  p.wall_ms = wall_ms;
  auto row = [&](const std::string& name, const Acc& a) {
    const double ms = a.us / 1000.0;
    return ProfileRow{name, ms, a.calls, wall_ms > 0 ? ms / wall_ms : 0.0};
  };
  for (const auto& [name, a] : ops) {
    p.ops.push_back(row(name, a));
    p.operator_ms += a.us / 1000.0;
  }
  std::sort(p.ops.begin(), p.ops.end(), [](const ProfileRow& a, const ProfileRow& b) {
    return a.ms != b.ms ? a.ms > b.ms : a.name < b.name;
  });
  if (top > 0 && p.ops.size() > top) {
    Acc other;
    for (size_t i = top; i < p.ops.size(); ++i) {
      other.us += p.ops[i].ms * 1000.0;
      other.calls += p.ops[i].calls;
    }
    p.ops.resize(top);
    p.ops.push_back(row("(other)", other));
  }
  for (const auto& [name, a] : layers) p.layers.push_back(row(name, a));
  return p;
}

// The legacy profiler: the one both LibTorch 1.13 and 2.x have without Kineto.
Profile record_profile(const std::function<void()>& f, size_t top) {
  namespace prof = torch::autograd::profiler;
  namespace impl = torch::profiler::impl;
  prof::enableProfilerLegacy(impl::ProfilerConfig(impl::ProfilerState::CPU));
  double wall = 0;
  try {
    const Stopwatch sw;
    f();
    wall = sw.ms();
  } catch (...) {
    prof::disableProfilerLegacy();
    throw;
  }
  const auto lists = prof::disableProfilerLegacy();
  const prof::LegacyEvent* origin = nullptr;
  std::vector<ProfileEvent> events;
  for (size_t t = 0; t < lists.size(); ++t)
    for (const auto& e : lists[t]) {
      const bool push = e.kind() == prof::EventKind::PushRange;
      if (!push && e.kind() != prof::EventKind::PopRange) continue;
      if (origin == nullptr) origin = &e;
      events.push_back({uint64_t(t), uint64_t(e.handle()), push, push ? e.name() : "",
                        origin->cpuElapsedUs(e)});
    }
  return aggregate_profile(events, wall, top);
}

std::string format_profile(const Profile& p, const std::string& title) {
  std::string s = fmt::format("  {}: {:.1f} ms wall, {:.1f} ms in operators\n", title, p.wall_ms,
                              p.operator_ms);
  if (!p.layers.empty()) {
    s += fmt::format("    {:<40} {:>9} {:>6} {:>7}\n", "layer (inclusive)", "ms", "calls", "share");
    for (const auto& r : p.layers)
      s += fmt::format("    {:<40} {:>9.2f} {:>6} {:>6.1f}%\n", r.name, r.ms, r.calls,
                       100.0 * r.share);
  }
  s += fmt::format("    {:<40} {:>9} {:>6} {:>7}\n", "operator (self)", "ms", "calls", "share");
  for (const auto& r : p.ops)
    s += fmt::format("    {:<40} {:>9.2f} {:>6} {:>6.1f}%\n", r.name.substr(0, 40), r.ms, r.calls,
                     100.0 * r.share);
  return s;
}

}  // namespace pprnet::model
