# render/: headless EGL + OpenGL ES 3. May use core/, EGL/GLES and tinygltf (no gRPC).
find_package(OpenGL REQUIRED COMPONENTS EGL)
find_package(TinyGLTF CONFIG REQUIRED)
find_library(VTON_GLESV2 GLESv2 REQUIRED)

add_library(vton_render STATIC
  egl_context.cc offscreen_target.cc shoe_asset.cc shoe_renderer.cc catalog.cc compositor.cc
  synth_scene.cc)
target_include_directories(vton_render PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(vton_render
  PUBLIC vton_core_shoe vton_core_pose vton_core_dataset absl::status absl::statusor opencv_core
  PRIVATE OpenGL::EGL ${VTON_GLESV2} TinyGLTF::TinyGLTF opencv_imgproc opencv_imgcodecs
          spdlog::spdlog absl::strings absl::str_format vton_warnings)
