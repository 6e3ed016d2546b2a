// pprnet/model/profile.h — where a forward or a training step spends its
// time, by operator and by layer (the header is torch-free).
//
// `pprnet bench net --profile` records one call with LibTorch's profiler
// (benchmark.cpp) and turns its ranges into ProfileEvents: every operator
// that goes through the dispatcher (aten::…, the point ops pprnet::…, the
// autograd nodes of the backward pass) and the network's own layer scopes
// (names starting with "layer:", recorded by PPRNetImpl::forward: "layer:sa1",
// "layer:fp0", "layer:heads", …). aggregate_profile() sums, per name,
//   - operators: the self time (the range's time less its children's), so
//     the rows add up to the time the recording threads spent in operators;
//   - layers: the inclusive time (a layer is the sum of its operators).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace pprnet::model {

/// One range boundary, in the order recorded on its thread.
struct ProfileEvent {
  uint64_t thread = 0;  ///< recording thread (ranges nest within a thread)
  uint64_t handle = 0;  ///< pairs a push with its pop
  bool push = true;     ///< push (start) or pop (end)
  std::string name;     ///< the push's name (pops may be unnamed)
  double us = 0;        ///< time stamp, microseconds (any common origin)
};

struct ProfileRow {
  std::string name;
  double ms = 0;       ///< self time (operators) or inclusive time (layers)
  int64_t calls = 0;
  double share = 0;    ///< ms / the profile's wall time
};

struct Profile {
  double wall_ms = 0;             ///< the recorded call's wall time
  double operator_ms = 0;         ///< sum of all operators' self times
  std::vector<ProfileRow> ops;    ///< by self time, largest first
  std::vector<ProfileRow> layers; ///< by inclusive time, in first-seen order
};

/// The prefix that marks a layer scope.
inline constexpr const char* kLayerScopePrefix = "layer:";

/// Aggregates `events` (any threads, each thread's events in order). A range
/// directly inside one of the same name (an operator dispatched again to
/// its kernel) is the same call. A push
/// without its pop (the call ended inside it) is closed at the thread's last
/// time stamp; a pop without a push is ignored. `top` keeps the largest
/// operator rows (0 = all); the rest are summed into one "(other)" row.
Profile aggregate_profile(const std::vector<ProfileEvent>& events, double wall_ms,
                          size_t top = 0);

/// Runs f once under LibTorch's CPU profiler (on the calling thread and the
/// threads it hands work to, the autograd engine's included) and aggregates
/// the ranges it recorded; wall_ms is f's wall time. An exception from f
/// stops the profiler and propagates.
Profile record_profile(const std::function<void()>& f, size_t top = 0);

/// A text table: the layers, then the operators.
std::string format_profile(const Profile& p, const std::string& title);

}  // namespace pprnet::model
