#pragma once
// An HTTP request target ("/events?run=4&token=..."): its path and query
// parameters, percent-decoded. Pure; tested on strings.

#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace hilstand::web {

struct RequestTarget {
  std::string path;
  std::map<std::string, std::string> query;  // a repeated name keeps its first value

  const std::string* param(const std::string& name) const {
    auto it = query.find(name);
    return it == query.end() ? nullptr : &it->second;
  }
};

// nullopt with `error` for a target that is not an absolute path, or a bad
// percent escape.
std::optional<RequestTarget> parse_target(std::string_view target, std::string& error);

// A run id as a query gives it: digits only, no sign, fits in 63 bits.
std::optional<std::int64_t> parse_run_id(std::string_view text);

}  // namespace hilstand::web
