# server/: the gRPC try-on service (DESIGN.md "Serving shape"). Libraries, so that the
# tests link what they test; vton-server is a thin main over them.
add_library(vton_server_batcher INTERFACE)
target_include_directories(vton_server_batcher INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_server_batcher INTERFACE absl::status absl::statusor absl::strings Threads::Threads)

find_package(yaml-cpp CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
find_package(JPEG REQUIRED)  # libjpeg-turbo: frames decode straight to BGR (jpeg_decode.h)


add_library(vton_server STATIC
  metrics.cc logging.cc session_config.cc jpeg_decode.cc result_encoder.cc render_thread.cc engine.cc
  server_metrics.cc frame_flow.cc frame_processor.cc session.cc session_manager.cc service.cc web_endpoint.cc
  http_endpoint.cc config.cc)
target_include_directories(vton_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_server
  PUBLIC vton_server_batcher vton_core vton_render vton_proto gRPC::grpc++ absl::status absl::statusor
  PRIVATE CLI11::CLI11 yaml-cpp PkgConfig::HTTPLIB JPEG::JPEG spdlog::spdlog opencv_imgcodecs opencv_imgproc absl::strings
          Boost::headers OpenSSL::SSL OpenSSL::Crypto protobuf::libprotobuf vton_warnings)
target_compile_definitions(vton_server PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}" VTON_WEB_DIR="${VTON_WEB_DIR}")

add_executable(vton-server main.cc)
target_link_libraries(vton-server PRIVATE vton_server gRPC::grpc++_reflection spdlog::spdlog opencv_core vton_warnings)
