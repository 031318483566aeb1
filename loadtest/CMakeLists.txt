# loadtest/: vton-loadtest, over the client library (DESIGN.md: client library, proto).
add_library(vton_loadtest STATIC load_run.cc)
target_include_directories(vton_loadtest PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_loadtest PUBLIC vton_client PRIVATE opencv_imgcodecs absl::strings vton_warnings)

add_executable(vton-loadtest loadtest_main.cc)
target_link_libraries(vton-loadtest PRIVATE vton_loadtest CLI11::CLI11 nlohmann_json::nlohmann_json vton_warnings)
