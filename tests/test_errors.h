// Shared by the tests of bad input: the message of the pprnet::Error a call
// throws, and an expectation that it throws one naming given parts.
#pragma once

#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <functional>
#include <initializer_list>
#include <string>

namespace pprnet::test_errors {

/// The message of the pprnet::Error `f` throws ("" when it does not throw;
/// any other exception fails the test).
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace pprnet::test_errors

/// `call` throws a pprnet::Error whose message contains every further argument.
#define EXPECT_ERROR_WITH(call, ...)                                                         \
  do {                                                                                        \
    const std::string msg_ = ::pprnet::test_errors::error_of([&] { (void)(call); });             \
    ASSERT_FALSE(msg_.empty()) << #call " did not throw";                                     \
    for (const std::string& part_ : std::initializer_list<std::string>{__VA_ARGS__})          \
      EXPECT_NE(msg_.find(part_), std::string::npos) << "'" << part_ << "' not in: " << msg_; \
  } while (0)
