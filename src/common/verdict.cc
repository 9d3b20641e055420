#include "common/verdict.h"

#include "common/enum_text.h"

namespace hilstand {
namespace {

constexpr EnumText<Verdict> kVerdicts[] = {
    {Verdict::kSafe, "safe"},
    {Verdict::kUncertain, "uncertain"},
    {Verdict::kUnsafe, "unsafe"},
};
constexpr auto kAllVerdicts = values_of(kVerdicts);

}  // namespace

std::string_view to_string(Verdict v) { return text_of(kVerdicts, v); }
std::optional<Verdict> parse_verdict(std::string_view text) { return value_of(kVerdicts, text); }
std::span<const Verdict> all_verdicts() { return kAllVerdicts; }

}  // namespace hilstand
