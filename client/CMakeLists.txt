# client/: the C++ client library of the TryOn service (TryOnClient, TryOnStream; TryOnSession,
# a session that reconnects) and the leg-mask decoding a client that renders itself needs.
add_library(vton_client STATIC tryon_client.cc tryon_session.cc leg_mask.cc)
target_include_directories(vton_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_client
  PUBLIC vton_proto gRPC::grpc++ absl::status absl::statusor opencv_core
  PRIVATE opencv_imgcodecs absl::strings vton_warnings)

# vton-client: video, image folder or camera in; try-on videos out (drawn here and/or by the server).
add_executable(vton-client client_main.cc)
target_link_libraries(vton-client PRIVATE vton_client vton_render CLI11::CLI11 opencv_videoio opencv_highgui opencv_imgcodecs
  opencv_imgproc vton_warnings)
target_compile_definitions(vton-client PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")
