cmake_minimum_required(VERSION 3.25)
project(vtonshoes VERSION 0.1.0 LANGUAGES CXX)

# VTONShoes: real-time virtual shoe try-on. Each module of DESIGN.md is one or more
# targets, and each target links only what the module table allows, so a forbidden
# dependency fails to build. The repository root is the only include root.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(VTON_BUILD_TESTS "Build the tests" ON)
option(VTON_BUILD_BENCH "Build the benchmarks" ON)
option(VTON_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(VTON_TSAN "Build with ThreadSanitizer (the tsan preset)" OFF)
option(VTON_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; the fuzz preset)" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc calib3d imgcodecs dnn videoio highgui)
find_package(absl CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
# Boost.Beast (header-only, libboost-dev) for the page and the WebSocket transport, with
# OpenSSL for HTTPS/WSS on the same port (server/web_endpoint.h; server/README.md says why).
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
# XNNPACK (Debian's libxnnpack-dev, with libpthreadpool-dev for its header) ships no CMake
# config: the default inference backend (core/inference/xnnpack_net.h).
find_path(XNNPACK_INCLUDE_DIR xnnpack.h REQUIRED)
find_path(PTHREADPOOL_INCLUDE_DIR pthreadpool.h REQUIRED)
find_library(XNNPACK_LIBRARY XNNPACK REQUIRED)
add_library(XNNPACK::XNNPACK UNKNOWN IMPORTED)
set_target_properties(XNNPACK::XNNPACK PROPERTIES IMPORTED_LOCATION "${XNNPACK_LIBRARY}"
  INTERFACE_INCLUDE_DIRECTORIES "${XNNPACK_INCLUDE_DIR};${PTHREADPOOL_INCLUDE_DIR}")

# Warnings as errors for project code only: vton_add_flags() is called per target.
add_library(vton_warnings INTERFACE)
if(VTON_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "VTON_FUZZ needs clang (cmake --preset fuzz)")
  endif()
  # clang warns of other things than the g++ that CI builds with: warnings, not errors.
  target_compile_options(vton_warnings INTERFACE -Wall -Wextra)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
else()
  target_compile_options(vton_warnings INTERFACE -Wall -Wextra -Werror)
endif()
if(VTON_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
if(VTON_TSAN)
  # -Wno-tsan: g++ warns that Boost.Asio's std::atomic_thread_fence is invisible to TSan;
  # Asio's handlers are ordered by its scheduler's mutex, which TSan does see.
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -Wno-tsan)
  add_link_options(-fsanitize=thread)
endif()

# Where the tools and tests find shipped data (assets/) when not told otherwise.
set(VTON_SOURCE_DIR "${PROJECT_SOURCE_DIR}")
# Where the try-on page is built (web/CMakeLists.txt) and vton-server serves it from.
set(VTON_WEB_DIR "${CMAKE_BINARY_DIR}/web/dist")

add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(render)
add_subdirectory(tools)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(loadtest)
add_subdirectory(web)

if(VTON_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VTON_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
if(VTON_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
