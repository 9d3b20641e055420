# The live view's own script and styles, compiled into hilstand_web (see
# drivers/web/assets.h); uPlot comes from hilstand_report's embedded copy.
set(web_assets
  kLiveJs=${CMAKE_CURRENT_SOURCE_DIR}/drivers/web/live.js
  kLiveCss=${CMAKE_CURRENT_SOURCE_DIR}/drivers/web/live.css)
set(web_asset_paths "")
foreach(entry IN LISTS web_assets)
  string(REGEX REPLACE "^[^=]*=" "" path "${entry}")
  list(APPEND web_asset_paths "${path}")
endforeach()
set(web_assets_cc ${CMAKE_CURRENT_BINARY_DIR}/generated/web/assets.cc)
list(JOIN web_assets "|" web_assets_arg)
add_custom_command(
  OUTPUT ${web_assets_cc}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${web_assets_cc} -DNAMESPACE=hilstand::web::assets
          -DHEADER=web/assets.h "-DFILES=${web_assets_arg}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${web_asset_paths} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the live view's JavaScript and CSS"
  VERBATIM)
target_sources(hilstand_web PRIVATE ${web_assets_cc})
