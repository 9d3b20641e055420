#include "common/verdict.h"

namespace hilstand {

std::string_view to_string(Verdict v) {
  switch (v) {
    case Verdict::kSafe: return "safe";
    case Verdict::kUncertain: return "uncertain";
    case Verdict::kUnsafe: return "unsafe";
  }
  return "?";
}

std::optional<Verdict> parse_verdict(std::string_view text) {
  for (Verdict v : {Verdict::kSafe, Verdict::kUncertain, Verdict::kUnsafe}) {
    if (to_string(v) == text) return v;
  }
  return std::nullopt;
}

}  // namespace hilstand
