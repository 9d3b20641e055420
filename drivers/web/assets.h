#pragma once
// The live view's page script and styles, compiled in by cmake/web_assets.cmake.

#include <string_view>

namespace hilstand::web::assets {

extern const std::string_view kLiveJs;   // drivers/web/live.js
extern const std::string_view kLiveCss;  // drivers/web/live.css

}  // namespace hilstand::web::assets
