include(GoogleTest)
# vton_add_test(<module> <name> LIBS...): tests/<module>/<name>_test.cc registered with
# CTest as <module>.<name>.
function(vton_add_test module name)
  set(target test_${module}_${name})
  add_executable(${target} ${module}/${name}_test.cc)
  target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main vton_warnings)
  target_compile_definitions(${target} PRIVATE VTON_SOURCE_DIR="${VTON_SOURCE_DIR}")
  add_test(NAME ${module}.${name} COMMAND ${target})
endfunction()

vton_add_test(core geometry vton_core_geometry)
vton_add_test(core shoe_model vton_core_shoe)
vton_add_test(core keypoint_selection vton_core_shoe)
vton_add_test(core solve_pnp vton_core_pose vton_core_shoe opencv_calib3d)
vton_add_test(core gl_camera vton_core_pose vton_core_shoe opencv_calib3d)
vton_add_test(core temporal vton_core_temporal)
vton_add_test(core tracker vton_core_temporal)
vton_add_test(core metrics vton_core_metrics)
# The drawn shoe's silhouette and the cover figures (cover IoU, its ceiling, drawn-on-shoe).
vton_add_test(core cover vton_core_evaluation vton_core_shoe opencv_imgcodecs opencv_imgproc)
vton_add_test(proto round_trip vton_proto)
vton_add_test(render offscreen vton_render ${VTON_GLESV2})
vton_add_test(render compositor vton_render ${VTON_GLESV2} opencv_imgcodecs opencv_imgproc)
vton_add_test(render shoe_asset vton_render)
vton_add_test(render synth vton_render vton_core_dataset opencv_imgproc)
# The one thread-and-queue primitive under the worker pool, the batchers and the render thread.
vton_add_test(server work_queue vton_server_batcher)
vton_add_test(server batcher vton_server_batcher)
# The flow policy (one frame in flight, one queued, the newest wins) with a fake processor.
vton_add_test(server frame_flow vton_server)
# A session's frames through the real flow and processor, a fake engine in the networks' place.
vton_add_test(server frame_processor vton_server opencv_imgcodecs opencv_imgproc)
vton_add_test(server session vton_server)
vton_add_test(server render_thread vton_server)
vton_add_test(server encoding vton_server opencv_imgcodecs opencv_imgproc)
vton_add_test(server logging vton_server spdlog::spdlog nlohmann_json::nlohmann_json)
vton_add_test(client leg_mask vton_client)

# The module rule of DESIGN.md on #include lines, when the shared checker is present.
set(VTON_LAYERING_TOOL "${PROJECT_SOURCE_DIR}/../shared/tools/check-layering")
if(EXISTS "${VTON_LAYERING_TOOL}")
  add_test(NAME layering.includes COMMAND bash "${VTON_LAYERING_TOOL}" "${PROJECT_SOURCE_DIR}")
endif()

# The command-line tools run end to end and say what they must.
add_test(NAME tools.geometry_demo COMMAND vton-geometry-demo --seconds 3)
set_tests_properties(tools.geometry_demo PROPERTIES
  PASS_REGULAR_EXPRESSION "Smoothing lowers Accel by [0-9.]+x .* and does not worsen the pose error")
add_test(NAME tools.keypoints_table COMMAND vton-keypoints)
set_tests_properties(tools.keypoints_table PROPERTIES
  PASS_REGULAR_EXPRESSION "cube +8 +3\\.000 +8\\.485 +5\\.657 +2\\.828")

# vton-synth writes a small dataset (images, clip) and vton-annotate-view draws it.
set(VTON_TEST_DS "${CMAKE_CURRENT_BINARY_DIR}/synth_small")
add_test(NAME tools.synth_small COMMAND vton-synth --out "${VTON_TEST_DS}" --split test --count 12
  --clips 1 --clip-frames 8 --width 320 --height 240 --seed 3)
set_tests_properties(tools.synth_small PROPERTIES PASS_REGULAR_EXPRESSION "wrote 20 images with [0-9]+ annotated shoes"
  FIXTURES_SETUP synth_small)
add_test(NAME tools.annotate_view COMMAND vton-annotate-view --index "${VTON_TEST_DS}/test/index.json"
  --sheet "${VTON_TEST_DS}/sheet.png" --count 8)
set_tests_properties(tools.annotate_view PROPERTIES FIXTURES_REQUIRED synth_small
  PASS_REGULAR_EXPRESSION "wrote contact sheet .* \\(8 images\\)")

# Training (Debian's /usr/bin/python3 with python3-torch): a smoke run on the small dataset.
add_test(NAME training.smoke COMMAND /usr/bin/python3
  "${PROJECT_SOURCE_DIR}/tests/training/train_smoke_test.py" "${VTON_TEST_DS}/test/index.json"
  "${CMAKE_CURRENT_BINARY_DIR}/keypointloc_smoke")
set_tests_properties(training.smoke PROPERTIES FIXTURES_REQUIRED synth_small TIMEOUT 900
  FIXTURES_SETUP keypointloc_model)

# Real data (assets/real/ccp_eval) in the training code, and shipped ONNX -> PyTorch.
add_test(NAME training.real_data COMMAND /usr/bin/python3
  "${PROJECT_SOURCE_DIR}/tests/training/real_data_test.py" "${CMAKE_CURRENT_BINARY_DIR}/real_data")
set_tests_properties(training.real_data PROPERTIES TIMEOUT 300)

# The exact ONNX rewrite for OpenCV's fast depthwise path, on fresh exports and the shipped models.
add_test(NAME training.fast_depthwise COMMAND /usr/bin/python3
  "${PROJECT_SOURCE_DIR}/tests/training/fast_depthwise_test.py" "${CMAKE_CURRENT_BINARY_DIR}/fast_depthwise")
set_tests_properties(training.fast_depthwise PROPERTIES TIMEOUT 300)

# The slim, lite and trim KeyPointLoc (cheaper networks for the server's CPU; not shipped): export, the cut
# from a base network, the warm start through it.
add_test(NAME training.slim_keypointloc COMMAND /usr/bin/python3
  "${PROJECT_SOURCE_DIR}/tests/training/slim_keypointloc_test.py" "${CMAKE_CURRENT_BINARY_DIR}/slim_keypointloc")
set_tests_properties(training.slim_keypointloc PROPERTIES TIMEOUT 300)

# The networks in C++ over OpenCV DNN, with the models the smoke training exported.
vton_add_test(core inference vton_core_inference vton_core_dataset opencv_imgcodecs opencv_imgproc)
set(VTON_SMOKE "${CMAKE_CURRENT_BINARY_DIR}/keypointloc_smoke")
set_tests_properties(core.inference PROPERTIES FIXTURES_REQUIRED "synth_small;keypointloc_model"
  ENVIRONMENT "VTON_TEST_KEYPOINTLOC_ONNX=${VTON_SMOKE}/keypointloc.onnx;VTON_TEST_DETECTOR_ONNX=${VTON_SMOKE}_detector/detector.onnx;VTON_TEST_CLASSIFIER_ONNX=${VTON_SMOKE}_classifier/classifier.onnx;VTON_TEST_DATASET=${VTON_TEST_DS}/test/index.json")

# The XNNPACK backend against OpenCV DNN: the shipped models and the smoke-trained ones.
vton_add_test(core xnnpack vton_core_inference opencv_dnn)
set_tests_properties(core.xnnpack PROPERTIES FIXTURES_REQUIRED "keypointloc_model"
  ENVIRONMENT "VTON_TEST_KEYPOINTLOC_ONNX=${VTON_SMOKE}/keypointloc.onnx;VTON_TEST_DETECTOR_ONNX=${VTON_SMOKE}_detector/detector.onnx;VTON_TEST_CLASSIFIER_ONNX=${VTON_SMOKE}_classifier/classifier.onnx")

vton_add_test(core pipeline vton_core_pipeline vton_core_dataset opencv_imgcodecs)
set_tests_properties(core.pipeline PROPERTIES FIXTURES_REQUIRED "synth_small;keypointloc_model"
  ENVIRONMENT "VTON_TEST_KEYPOINTLOC_ONNX=${VTON_SMOKE}/keypointloc.onnx;VTON_TEST_DETECTOR_ONNX=${VTON_SMOKE}_detector/detector.onnx;VTON_TEST_CLASSIFIER_ONNX=${VTON_SMOKE}_classifier/classifier.onnx;VTON_TEST_DATASET=${VTON_TEST_DS}/test/index.json")

# The plausibility rules, and the pipeline on real photos (assets/real/ccp_eval) with the
# shipped models.
vton_add_test(core plausibility vton_core_pipeline vton_core_dataset opencv_imgcodecs)

# A small fixed evaluation set (640x480, the training assets and floors, one clip): the
# shipped models' regression guard, vton-eval and vton-infer end to end.
set(VTON_EVAL_DS "${CMAKE_CURRENT_BINARY_DIR}/synth_eval")
add_test(NAME tools.synth_eval COMMAND vton-synth --out "${VTON_EVAL_DS}" --split test --count 60
  --clips 1 --clip-frames 30 --seed 21 --assets canonical,court_hightop,loafer,chelsea_boot,pump,materials_variants_shoe
  --floors wood,tile,concrete,photo)
set_tests_properties(tools.synth_eval PROPERTIES PASS_REGULAR_EXPRESSION "wrote 90 images with [0-9]+ annotated shoes"
  FIXTURES_SETUP synth_eval)
vton_add_test(core evaluation vton_core_evaluation vton_core_inference vton_core_dataset)
set_tests_properties(core.evaluation PROPERTIES FIXTURES_REQUIRED synth_eval
  ENVIRONMENT "VTON_EVAL_DATASET=${VTON_EVAL_DS}/test/index.json")
add_test(NAME tools.eval COMMAND vton-eval --data "${VTON_EVAL_DS}/test/index.json" --max-images 20
  --json "${VTON_EVAL_DS}/eval.json")
set_tests_properties(tools.eval PROPERTIES FIXTURES_REQUIRED synth_eval
  PASS_REGULAR_EXPRESSION "detection AP50 .*single frames: drawn-on-shoe rate.*tracking skips detection: drawn-on-shoe rate.*Table 3.*Table 4 on 1 clips.*keypointloc \\| 8 \\|")
# Pseudo-labels from shoe masks, on renders where the truth is known: the summary gives the
# labels' keypoint error beside KeyPointLoc's own.
add_test(NAME tools.pseudo_label COMMAND vton-pseudo-label --data "${VTON_EVAL_DS}/test/index.json"
  --out "${VTON_EVAL_DS}/test/pseudo.json" --max-images 12)
set_tests_properties(tools.pseudo_label PROPERTIES FIXTURES_REQUIRED synth_eval
  PASS_REGULAR_EXPRESSION "12 images, [0-9]+ shoes: [1-9][0-9]* labelled.*fitted 0\\.[5-9].*the labels 1?[0-9]\\.[0-9]+; label side right.*wrote ")
add_test(NAME tools.infer COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/tools/infer_test.py"
  $<TARGET_FILE:vton-infer> "${VTON_TEST_DS}/test" "${CMAKE_CURRENT_BINARY_DIR}/infer_out")
set_tests_properties(tools.infer PROPERTIES FIXTURES_REQUIRED synth_small PASS_REGULAR_EXPRESSION "vton-infer: ok")

# The server end to end: the real vton-server process on loopback and the real client
# library, with the shipped models on tools.synth_eval's clip.
vton_add_test(server server_e2e vton_client vton_core_pipeline vton_core_evaluation vton_core_dataset
  opencv_imgcodecs opencv_imgproc PkgConfig::HTTPLIB)
target_compile_definitions(test_server_server_e2e PRIVATE VTON_SERVER_BINARY="$<TARGET_FILE:vton-server>")
add_dependencies(test_server_server_e2e vton-server)
set_tests_properties(server.server_e2e PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 600
  ENVIRONMENT "VTON_EVAL_DATASET=${VTON_EVAL_DS}/test/index.json")
# The WebSocket transport: a real WebSocket client (Boost.Beast) beside the gRPC client
# library against the real server; the page's files (built by vton_web) are served.
vton_add_test(server websocket_e2e vton_client vton_core_evaluation vton_core_dataset opencv_imgcodecs
  opencv_imgproc Boost::headers)
target_compile_definitions(test_server_websocket_e2e PRIVATE VTON_SERVER_BINARY="$<TARGET_FILE:vton-server>")
add_dependencies(test_server_websocket_e2e vton-server vton_web)
set_tests_properties(server.websocket_e2e PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 300
  ENVIRONMENT "VTON_EVAL_DATASET=${VTON_EVAL_DS}/test/index.json")
# The wire contract from Python (python3-grpcio, code generated from the proto alone).
add_test(NAME server.wire_python COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/server/wire_test.py"
  $<TARGET_FILE:vton-server> "${PROJECT_SOURCE_DIR}/proto" "${VTON_EVAL_DS}/test/index.json"
  "${CMAKE_CURRENT_BINARY_DIR}/wire_python")
set_tests_properties(server.wire_python PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 120
  PASS_REGULAR_EXPRESSION "wire contract: ok")

# The try-on page: its pure modules (Node's test runner), and the page in headless
# Chromium with a fake camera playing the synthetic clip, against the real server.
add_test(NAME web.unit COMMAND node --test "${PROJECT_SOURCE_DIR}/web/test/unit.test.mjs")
set_tests_properties(web.unit PROPERTIES PASS_REGULAR_EXPRESSION "# fail 0")
add_test(NAME web.page_e2e COMMAND node "${PROJECT_SOURCE_DIR}/tests/web/page_e2e.mjs" $<TARGET_FILE:vton-server>
  "${VTON_EVAL_DS}/test/clips/clip_000/images" "${CMAKE_CURRENT_BINARY_DIR}/page_e2e")
set_tests_properties(web.page_e2e PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 600
  PASS_REGULAR_EXPRESSION "page e2e: ok")

# Every command-line tool's flags (CLI11): --help, and a bad value or an unknown flag is an
# error naming it, exit status 2.
add_test(NAME tools.flags COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/tools/flags_test.py"
  "${CMAKE_CURRENT_BINARY_DIR}/flags_test" $<TARGET_FILE:vton-annotate-view> $<TARGET_FILE:vton-catalog>
  $<TARGET_FILE:vton-eval> $<TARGET_FILE:vton-geometry-demo> $<TARGET_FILE:vton-infer>
  $<TARGET_FILE:vton-keypoints> $<TARGET_FILE:vton-pnp-accuracy> $<TARGET_FILE:vton-pseudo-label>
  $<TARGET_FILE:vton-render-preview> $<TARGET_FILE:vton-synth>)
set_tests_properties(tools.flags PROPERTIES PASS_REGULAR_EXPRESSION "flags: ok \\(10 tools\\)")

# vton-loadtest end to end against the real server: report vs /metrics, HTML in Chromium.
add_test(NAME loadtest.end_to_end COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/loadtest/loadtest_test.py"
  $<TARGET_FILE:vton-server> $<TARGET_FILE:vton-loadtest> "${VTON_EVAL_DS}/test/clips/clip_000/images"
  "${CMAKE_CURRENT_BINARY_DIR}/loadtest_e2e")
set_tests_properties(loadtest.end_to_end PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 300
  PASS_REGULAR_EXPRESSION "loadtest: ok")

# vton-client end to end: both output modes, and reconnecting after a server restart.
add_test(NAME client.end_to_end COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/client/client_test.py"
  $<TARGET_FILE:vton-server> $<TARGET_FILE:vton-client> "${VTON_EVAL_DS}/test/clips/clip_000/images"
  "${CMAKE_CURRENT_BINARY_DIR}/client_e2e")
set_tests_properties(client.end_to_end PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 300
  PASS_REGULAR_EXPRESSION "client: ok")

# Scale-out: three replicas behind nginx (deploy/nginx, TLS), vton-loadtest through it, one
# replica killed mid-run; every affected session reconnects, no other is disturbed.
add_test(NAME deploy.failover COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/deploy/failover_test.py"
  $<TARGET_FILE:vton-server> $<TARGET_FILE:vton-loadtest> "${VTON_EVAL_DS}/test/clips/clip_000/images"
  "${CMAKE_CURRENT_BINARY_DIR}/failover")
set_tests_properties(deploy.failover PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 240
  PASS_REGULAR_EXPRESSION "failover: ok")
# The deployment files: the container's steps as scripts, manifests and Envoy config parsed.
add_test(NAME deploy.files COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/tests/deploy/deploy_files_test.py"
  "${CMAKE_BINARY_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/deploy_files")
set_tests_properties(deploy.files PROPERTIES TIMEOUT 120 PASS_REGULAR_EXPRESSION "deploy files: ok")
# A short soak (three rounds of 8 sessions): memory, threads and descriptors back to rest
# between rounds, no session left. loadtest/soak.py --minutes N for the long run.
# Under ASan the process's RSS also holds ASan's quarantine (freed blocks kept back, up to
# 256 MB by default, to catch use after free), which fills over the first rounds: there
# the RSS allowance is the quarantine's size, and LeakSanitizer at exit judges leaks.
set(VTON_SOAK_RSS_ALLOWANCE 24)
if(VTON_SANITIZE)
  set(VTON_SOAK_RSS_ALLOWANCE 320)
endif()
add_test(NAME loadtest.soak COMMAND /usr/bin/python3 "${PROJECT_SOURCE_DIR}/loadtest/soak.py"
  --server $<TARGET_FILE:vton-server> --loadtest $<TARGET_FILE:vton-loadtest>
  --clip "${VTON_EVAL_DS}/test/clips/clip_000/images" --rounds 3 --round-s 4 --sessions 8 --fps 15
  --rss-allowance-mb ${VTON_SOAK_RSS_ALLOWANCE})
set_tests_properties(loadtest.soak PROPERTIES FIXTURES_REQUIRED synth_eval TIMEOUT 180 PASS_REGULAR_EXPRESSION "soak: ok")
