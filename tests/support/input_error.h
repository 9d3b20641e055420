#pragma once
// Helpers for the tests of bad input: what error a call reports, and small
// edits of a known-good text to make a bad one.

#include <gtest/gtest.h>

#include <string>
#include <utility>

#include "common/error.h"

namespace hilstand::testing {

// The message of the InputError that `call` throws, or "(no error)" when it
// throws none (which no expected message contains, so the test fails).
template <class Call>
std::string input_error_of(Call&& call) {
  try {
    std::forward<Call>(call)();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// `s` with its first `from` replaced by `to`; a test failure if `from` is not there.
inline std::string replace_first(std::string s, const std::string& from, const std::string& to) {
  const auto pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos == std::string::npos) return s;
  return s.replace(pos, from.size(), to);
}

}  // namespace hilstand::testing
