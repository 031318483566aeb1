# client/: the C++ client library of the TryOn service (TryOnClient, TryOnStream) and
# the leg-mask decoding a client that renders itself needs.
add_library(vton_client STATIC tryon_client.cc leg_mask.cc)
target_include_directories(vton_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vton_client
  PUBLIC vton_proto gRPC::grpc++ absl::status absl::statusor opencv_core
  PRIVATE opencv_imgcodecs absl::strings vton_warnings)
