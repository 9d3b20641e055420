#pragma once
// Text for the HTML the reports write.

#include <string>
#include <string_view>

namespace hilstand::report {

// JSON inside <script> must not contain "</" (it would close the element early).
std::string script_safe(std::string s);
std::string html_escape(std::string_view s);

}  // namespace hilstand::report
