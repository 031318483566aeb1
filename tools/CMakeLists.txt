# Command-line tools for people: thin mains over core/ (and later render/), flags parsed
# with CLI11 (flags.h).
find_package(CLI11 CONFIG REQUIRED)
add_executable(vton-keypoints keypoints_main.cc)
target_link_libraries(vton-keypoints PRIVATE CLI11::CLI11 vton_core_shoe absl::str_format vton_warnings)

add_executable(vton-geometry-demo geometry_demo_main.cc)
target_link_libraries(vton-geometry-demo PRIVATE CLI11::CLI11 vton_core absl::str_format vton_warnings)
target_compile_definitions(vton-geometry-demo PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")
target_compile_definitions(vton-keypoints PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-pnp-accuracy pnp_accuracy_main.cc)
target_link_libraries(vton-pnp-accuracy PRIVATE CLI11::CLI11 vton_core absl::str_format vton_warnings)
target_compile_definitions(vton-pnp-accuracy PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-catalog catalog_main.cc)
target_link_libraries(vton-catalog PRIVATE CLI11::CLI11 vton_render vton_core_shoe absl::str_format vton_warnings)
target_compile_definitions(vton-catalog PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-render-preview render_preview_main.cc)
target_link_libraries(vton-render-preview PRIVATE CLI11::CLI11 vton_render opencv_imgcodecs opencv_imgproc absl::str_format
  vton_warnings)
target_compile_definitions(vton-render-preview PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-synth synth_main.cc)
target_link_libraries(vton-synth PRIVATE CLI11::CLI11 vton_render vton_core_dataset opencv_imgcodecs absl::str_format
  Threads::Threads vton_warnings)
target_compile_definitions(vton-synth PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-annotate-view annotate_view_main.cc)
target_link_libraries(vton-annotate-view PRIVATE CLI11::CLI11 vton_core vton_core_dataset opencv_imgcodecs opencv_imgproc
  absl::str_format vton_warnings)

add_executable(vton-eval eval_main.cc)
target_link_libraries(vton-eval PRIVATE CLI11::CLI11 vton_core vton_render opencv_imgcodecs absl::str_format nlohmann_json::nlohmann_json
  vton_warnings)
target_compile_definitions(vton-eval PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-infer infer_main.cc)
target_link_libraries(vton-infer PRIVATE CLI11::CLI11 vton_core vton_render opencv_imgcodecs opencv_imgproc opencv_videoio
  absl::str_format absl::strings nlohmann_json::nlohmann_json vton_warnings)
target_compile_definitions(vton-infer PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

add_executable(vton-pseudo-label pseudo_label_main.cc)
target_link_libraries(vton-pseudo-label PRIVATE CLI11::CLI11 vton_core vton_render absl::str_format vton_warnings)
target_compile_definitions(vton-pseudo-label PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")
