#pragma once
// The verdict of an end-of-mission prediction: one type for the predictor that
// makes it, the store that keeps it (as its text) and the report that scores it.

#include <optional>
#include <span>
#include <string_view>

namespace hilstand {

// kSafe: no trajectory reaches the cut-off before the end of the plan; kUnsafe:
// every one does; kUncertain: some do (the prediction commits to neither).
enum class Verdict { kSafe, kUncertain, kUnsafe };

std::string_view to_string(Verdict v);  // "safe", "uncertain", "unsafe": the text stored in predictions.verdict
std::optional<Verdict> parse_verdict(std::string_view text);  // nullopt for any other text
std::span<const Verdict> all_verdicts();

}  // namespace hilstand
