add_executable(vton-bench-core core_bench.cc)
target_link_libraries(vton-bench-core PRIVATE vton_core benchmark::benchmark vton_warnings)
target_compile_definitions(vton-bench-core PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

# Smoke test: the benchmarks run (timings are reported by running it by hand, not tested).
if(VTON_BUILD_TESTS)
  add_test(NAME bench.core_smoke COMMAND vton-bench-core --benchmark_min_time=0.001
    --benchmark_filter=Filter|Smoother|Tracker|dlt_paper)
  # The real-photo serving clip (bench/make_real_clip.py), made small.
  add_test(NAME bench.make_real_clip COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/make_real_clip_test.py)
endif()

add_executable(vton-bench-render render_bench.cc)
target_link_libraries(vton-bench-render PRIVATE vton_render opencv_imgproc benchmark::benchmark vton_warnings)
target_compile_definitions(vton-bench-render PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")

# KeyPointLoc's convolutions on XNNPACK in float and in int8 (issue 28's step 3).
add_executable(vton-bench-int8 int8_bench.cc)
target_link_libraries(vton-bench-int8 PRIVATE XNNPACK::XNNPACK benchmark::benchmark vton_warnings)
