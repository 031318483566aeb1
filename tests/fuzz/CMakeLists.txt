# libFuzzer targets (clang; the `fuzz` preset: cmake --preset fuzz && cmake --build
# --preset fuzz && ctest --preset fuzz). Each runs in CTest for a few seconds from its
# seed corpus in corpus/<name>/ (a copy: what it finds stays in the build folder), with
# ASan and UBSan; tests/fuzz/README.md has the longer runs and what they found.
set(VTON_FUZZ_SECONDS 8 CACHE STRING "seconds each fuzz target runs in CTest")
add_custom_target(vton_fuzz)
function(vton_add_fuzzer name)
  add_executable(fuzz_${name} ${name}_fuzz.cc)
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
  target_compile_definitions(fuzz_${name} PRIVATE VTON_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(vton_fuzz fuzz_${name})
  set(work "${CMAKE_CURRENT_BINARY_DIR}/${name}")
  add_test(NAME fuzz.${name} COMMAND bash -c
    "rm -rf '${work}' && mkdir -p '${work}/corpus' '${work}/crashes' && cp -r '${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}/.' '${work}/corpus/' && \
     '$<TARGET_FILE:fuzz_${name}>' -seed=1 -max_total_time=${VTON_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10 \
       -print_final_stats=1 -artifact_prefix='${work}/crashes/' '${work}/corpus' '${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name}'")
  set_tests_properties(fuzz.${name} PROPERTIES TIMEOUT 120)
endfunction()

vton_add_fuzzer(jpeg vton_server)
vton_add_fuzzer(session_config vton_server)
vton_add_fuzzer(leg_mask vton_server vton_client)
vton_add_fuzzer(onnx vton_core)
vton_add_fuzzer(catalog vton_render)
vton_add_fuzzer(websocket vton_server)
