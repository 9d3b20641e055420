#pragma once
// An enum's values with the text they are stored and printed as, written once
// per enum as a table, and the two lookups every such enum needs. The tables
// themselves live next to their enums (common/verdict.cc, common/input_file.cc,
// records/records.cc).
//
//   constexpr EnumText<Verdict> kVerdicts[] = {{Verdict::kSafe, "safe"}, ...};
//   text_of(kVerdicts, v);  value_of(kVerdicts, "safe");

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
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

// Every value of the table, in its order (what all_outcomes() and the like return).
template <typename E, std::size_t N>
constexpr std::array<E, N> values_of(const EnumText<E> (&table)[N]) {
  std::array<E, N> out{};
  for (std::size_t k = 0; k < N; ++k) out[k] = table[k].value;
  return out;
}

// "a, b, c": the text of each value, for a message that lists what is known.
template <typename E>
std::string texts_of(std::span<const E> values) {
  std::string out;
  for (const E v : values) {
    if (!out.empty()) out += ", ";
    out += to_string(v);
  }
  return out;
}

}  // namespace hilstand
