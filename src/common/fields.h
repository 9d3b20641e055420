#pragma once
// Fields of a line of delimited text, as hilstand's table readers split them
// (common/table.h, data/recording.h): comma-, tab- or blank-separated.

#include <optional>
#include <string_view>
#include <vector>

namespace hilstand {

// Without blanks, tabs and carriage returns at either end.
std::string_view trim_blanks(std::string_view s);

enum class Separator { kComma, kTab, kBlanks };  // kBlanks: runs of blanks and tabs
std::string_view separator_name(Separator s);    // "comma", "tab", "blank"

// Splits `line` into `out` (cleared first, reused between lines so a row
// allocates nothing). Comma and tab fields are trimmed; comma fields may be
// quoted ("a, b"), the quotes dropped (a doubled quote inside stays as two).
void split_fields(std::string_view line, Separator sep, std::vector<std::string_view>& out);

// A whole field as a number (from_chars: "1.5", "-2e3", "+4", "inf", "nan");
// nullopt for anything else, blanks around it aside.
std::optional<double> parse_number(std::string_view field);

}  // namespace hilstand
