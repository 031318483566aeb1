# server/: the gRPC try-on service (DESIGN.md). So far: the dynamic batcher (header-only).
add_library(vton_server_batcher INTERFACE)
target_include_directories(vton_server_batcher INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_server_batcher INTERFACE absl::status absl::statusor absl::strings Threads::Threads)
