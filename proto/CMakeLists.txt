# vton_proto: the generated protobuf + gRPC code of proto/vton/v1/*.proto, its own
# library target. Include as "vton/v1/tryon.pb.h" / "vton/v1/tryon.grpc.pb.h".
add_library(vton_proto STATIC vton/v1/tryon.proto)
set(VTON_PROTO_OUT "${CMAKE_CURRENT_BINARY_DIR}/gen")
file(MAKE_DIRECTORY "${VTON_PROTO_OUT}")
protobuf_generate(TARGET vton_proto LANGUAGE cpp
  IMPORT_DIRS "${CMAKE_CURRENT_SOURCE_DIR}" PROTOC_OUT_DIR "${VTON_PROTO_OUT}")
protobuf_generate(TARGET vton_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS "${CMAKE_CURRENT_SOURCE_DIR}" PROTOC_OUT_DIR "${VTON_PROTO_OUT}")
target_include_directories(vton_proto PUBLIC "${VTON_PROTO_OUT}")
target_link_libraries(vton_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
