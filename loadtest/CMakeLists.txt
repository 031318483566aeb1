# loadtest/: vton-loadtest, over the client library (DESIGN.md: client library, proto).
# Chart.js (vendor/chart.js, MIT) is compiled in, so each HTML report is standalone.
set(VTON_CHART_JS "${CMAKE_CURRENT_SOURCE_DIR}/vendor/chart.js/chart.min.js")
file(READ "${VTON_CHART_JS}" VTON_CHART_JS_TEXT)
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/chart_js.cc" CONTENT
  "namespace vton::loadtest { extern const char kChartJs[] = R\"vtonjs(@VTON_CHART_JS_TEXT@)vtonjs\"; }\n" @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${VTON_CHART_JS}")

add_library(vton_loadtest STATIC load_run.cc html_report.cc "${CMAKE_CURRENT_BINARY_DIR}/chart_js.cc")
target_include_directories(vton_loadtest PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_loadtest PUBLIC vton_client
  PRIVATE opencv_imgcodecs absl::strings absl::str_format nlohmann_json::nlohmann_json vton_warnings)

add_executable(vton-loadtest loadtest_main.cc)
target_link_libraries(vton-loadtest PRIVATE vton_loadtest CLI11::CLI11 nlohmann_json::nlohmann_json vton_warnings)
