// pprnet/core/parallel.h — a parallel loop that exceptions can leave.
//
//   pprnet::parallel_for(n, [&](int64_t i) { out[i] = work(i); });
//
// OpenMP (dynamic schedule, one index at a time: the bodies here are
// uneven — one instance's ICP, one mode's rotation average). No exception
// may cross an OpenMP region, so each index's exception is caught; after the
// loop the first failed index (lowest i) is rethrown as pprnet::Error
// "WHAT i: message" (`what`, e.g. "instance"), so the error names the item
// whatever the thread interleaving. Serial when n < min_parallel or inside
// another parallel region.
#pragma once

#include "pprnet/core/error.h"

#include <cstdint>
#include <exception>
#include <string>
#include <vector>

namespace pprnet {

template <class F>
void parallel_for(int64_t n, F&& body, const char* what = "item", int64_t min_parallel = 2) {
  if (n <= 0) return;
  std::vector<std::string> errors(static_cast<size_t>(n));
  bool any = false;
#pragma omp parallel for schedule(dynamic, 1) if (n >= min_parallel) reduction(|| : any)
  for (int64_t i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (const std::exception& e) {
      errors[static_cast<size_t>(i)] = *e.what() != 0 ? e.what() : "(no message)";
      any = true;
    } catch (...) {
      errors[static_cast<size_t>(i)] = "unknown exception";
      any = true;
    }
  }
  if (!any) return;
  for (int64_t i = 0; i < n; ++i)
    if (!errors[static_cast<size_t>(i)].empty())
      fail("{} {}: {}", what, i, errors[static_cast<size_t>(i)]);
}

}  // namespace pprnet
