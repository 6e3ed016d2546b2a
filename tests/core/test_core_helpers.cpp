// core/parallel.h and core/stopwatch.h.
#include "pprnet/core/error.h"
#include "pprnet/core/parallel.h"
#include "pprnet/core/stopwatch.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

TEST(ParallelFor, RunsEveryIndexOnce) {
  std::vector<int> hits(1000, 0);
  pprnet::parallel_for(1000, [&](int64_t i) { hits[static_cast<size_t>(i)] += 1; });
  for (int h : hits) EXPECT_EQ(h, 1);
}

TEST(ParallelFor, RethrowsTheLowestFailedIndexNamed) {
  std::atomic<int> ran{0};
  try {
    pprnet::parallel_for(
        64,
        [&](int64_t i) {
          ++ran;
          if (i == 41 || i == 7) throw std::runtime_error("bad item " + std::to_string(i));
        },
        "instance");
    FAIL() << "no exception";
  } catch (const pprnet::Error& e) {
    EXPECT_EQ(std::string(e.what()), "instance 7: bad item 7");
  }
  EXPECT_EQ(ran.load(), 64);  // the other items still ran
}

TEST(ParallelFor, EmptyMessagesAndNonStdExceptionsAreNamed) {
  struct Empty : std::exception {
    const char* what() const noexcept override { return ""; }
  };
  EXPECT_THROW(
      {
        try {
          pprnet::parallel_for(3, [](int64_t i) {
            if (i == 1) throw Empty();
          });
        } catch (const pprnet::Error& e) {
          EXPECT_EQ(std::string(e.what()), "item 1: (no message)");
          throw;
        }
      },
      pprnet::Error);
  try {
    pprnet::parallel_for(2, [](int64_t i) {
      if (i == 0) throw 5;
    });
    FAIL() << "no exception";
  } catch (const pprnet::Error& e) {
    EXPECT_EQ(std::string(e.what()), "item 0: unknown exception");
  }
}

TEST(ParallelFor, ZeroAndNegativeCountsDoNothing) {
  int calls = 0;
  pprnet::parallel_for(0, [&](int64_t) { ++calls; });
  pprnet::parallel_for(-3, [&](int64_t) { ++calls; });
  EXPECT_EQ(calls, 0);
}

TEST(Stopwatch, TimedMsAddsTheTimeAlsoWhenTheBodyThrows) {
  double ms = 1.0;
  const int v = pprnet::timed_ms(ms, [] {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    return 42;
  });
  EXPECT_EQ(v, 42);
  EXPECT_GE(ms, 1.0 + 4.0);  // sleep_for waits at least as long as asked
  const double before = ms;
  EXPECT_THROW(pprnet::timed_ms(ms, []() -> int { throw std::runtime_error("x"); }),
               std::runtime_error);
  EXPECT_GE(ms, before);
  pprnet::Stopwatch sw;
  std::this_thread::sleep_for(std::chrono::milliseconds(2));
  EXPECT_GE(sw.ms(), 1.5);
  EXPECT_NEAR(sw.s() * 1000.0, sw.ms(), 5.0);
  sw.reset();
  EXPECT_LT(sw.ms(), 1000.0);
}

}  // namespace
