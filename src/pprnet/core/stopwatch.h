// pprnet/core/stopwatch.h — wall-clock timing of a stage.
//
//   pprnet::Stopwatch sw;            // starts now
//   ...; double ms = sw.ms();        // milliseconds since start (or reset)
//   auto r = pprnet::timed_ms(t.cluster_ms, [&] { return find_modes(...); });
//
// Monotonic (steady_clock): durations, never dates.
#pragma once

#include <chrono>
#include <type_traits>
#include <utility>

namespace pprnet {

class Stopwatch {
 public:
  using Clock = std::chrono::steady_clock;
  Stopwatch() : t0_(Clock::now()) {}
  void reset() { t0_ = Clock::now(); }
  double ms() const { return std::chrono::duration<double, std::milli>(Clock::now() - t0_).count(); }
  double s() const { return std::chrono::duration<double>(Clock::now() - t0_).count(); }

 private:
  Clock::time_point t0_;
};

/// Runs f(), adds its wall time in milliseconds to `ms_out` (also when f
/// throws), returns what f returns.
template <class F>
decltype(auto) timed_ms(double& ms_out, F&& f) {
  struct Add {
    double& out;
    Stopwatch sw;
    ~Add() { out += sw.ms(); }
  } add{ms_out, {}};
  return std::forward<F>(f)();
}

}  // namespace pprnet
