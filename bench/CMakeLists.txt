add_executable(vton-bench-core core_bench.cc)
target_link_libraries(vton-bench-core PRIVATE vton_core benchmark::benchmark vton_warnings)
target_compile_definitions(vton-bench-core PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")
