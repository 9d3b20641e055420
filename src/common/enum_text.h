#pragma once
// An enum's values with the text they are stored and printed as, written once
// per enum as a table, and the two lookups every such enum needs. The tables
// themselves live next to their enums (common/verdict.cc, common/input_file.cc,
// records/records.cc).
//
//   constexpr EnumText<Verdict> kVerdicts[] = {{Verdict::kSafe, "safe"}, ...};
//   text_of(kVerdicts, v);  value_of(kVerdicts, "safe");

#include <cstddef>
#include <optional>
#include <string_view>

namespace hilstand {

template <typename E>
struct EnumText {
  E value;
  std::string_view text;
};

// The text of `value`; empty when the table does not have it.
template <typename E, std::size_t N>
constexpr std::string_view text_of(const EnumText<E> (&table)[N], E value) {
  for (const auto& [v, text] : table) {
    if (v == value) return text;
  }
  return {};
}

// The value whose text is `text`; nullopt for any other text.
template <typename E, std::size_t N>
constexpr std::optional<E> value_of(const EnumText<E> (&table)[N], std::string_view text) {
  for (const auto& [v, t] : table) {
    if (t == text) return v;
  }
  return std::nullopt;
}

}  // namespace hilstand
