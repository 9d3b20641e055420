#pragma once
// Errors that end a command or a run. Expected outcomes (a timeout, a rejected
// command, a missing row) are returned values, not exceptions.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

namespace hilstand {

// A field or row from outside, fit to quote in a message: at most `max_chars`
// characters, then "... (N bytes)"; bytes that are not printable ASCII written
// as \xNN (and '\\' as "\\\\"), so a 5 MB field or binary bytes never reach the
// terminal as they are.
std::string excerpt(std::string_view text, std::size_t max_chars = 60);

// Bad user input: a file, a line, a key. The message names all three it knows
// and says what was expected, so the user can fix the file without reading code.
class InputError : public std::runtime_error {
 public:
  InputError(std::string file, std::int64_t line, std::string what);
  explicit InputError(std::string what) : InputError({}, 0, std::move(what)) {}

  const std::string& file() const { return file_; }
  std::int64_t line() const { return line_; }

 private:
  std::string file_;
  std::int64_t line_ = 0;
};

}  // namespace hilstand
