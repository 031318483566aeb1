# core/: algorithms only. May use OpenCV, Eigen, spdlog and Abseil (statuses) -- no
# gRPC, no GL. One folder, one namespace (vton::core::<folder>), one target.

add_library(vton_core_geometry STATIC geometry/rigid3.cc geometry/camera.cc geometry/viewpoints.cc)
target_include_directories(vton_core_geometry PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(vton_core_geometry
  PUBLIC Eigen3::Eigen absl::status absl::statusor
  PRIVATE absl::strings vton_warnings)

add_library(vton_core_shoe STATIC
  shoe/shoe_model.cc shoe/keypoint_selection.cc shoe/canonical_keypoints.cc shoe/foot_motion.cc shoe/silhouette.cc)
target_link_libraries(vton_core_shoe
  PUBLIC vton_core_geometry opencv_core
  PRIVATE opencv_imgproc absl::strings absl::str_format vton_warnings)

add_library(vton_core_pose STATIC pose/solve_pnp.cc pose/gl_camera.cc)
target_link_libraries(vton_core_pose
  PUBLIC vton_core_geometry
  PRIVATE opencv_core opencv_calib3d absl::strings vton_warnings)

add_library(vton_core_temporal STATIC
  temporal/box_smoother.cc temporal/side_filter.cc temporal/one_euro.cc temporal/tracker.cc)
target_link_libraries(vton_core_temporal
  PUBLIC vton_core_geometry vton_core_shoe
  PRIVATE absl::strings vton_warnings)

add_library(vton_core_metrics STATIC metrics/metrics.cc)
target_link_libraries(vton_core_metrics
  PUBLIC vton_core_geometry opencv_core
  PRIVATE absl::strings vton_warnings)

# Everything in core/, for tools and the server.
add_library(vton_core INTERFACE)
target_link_libraries(vton_core INTERFACE
  vton_core_geometry vton_core_shoe vton_core_pose vton_core_temporal vton_core_metrics)

add_library(vton_core_dataset STATIC dataset/dataset.cc)
target_link_libraries(vton_core_dataset
  PUBLIC vton_core_geometry vton_core_shoe
  PRIVATE opencv_core absl::strings absl::str_format vton_warnings)
target_link_libraries(vton_core INTERFACE vton_core_dataset)

add_library(vton_core_inference STATIC
  inference/onnx_model.cc inference/onnx_graph.cc inference/xnnpack_net.cc inference/preprocess.cc
  inference/keypointloc.cc inference/detector.cc inference/side_classifier.cc inference/networks.cc)
target_link_libraries(vton_core_inference
  PUBLIC vton_core_geometry vton_core_shoe opencv_core absl::status absl::statusor
  PRIVATE opencv_dnn opencv_imgproc absl::strings XNNPACK::XNNPACK vton_warnings)
target_link_libraries(vton_core INTERFACE vton_core_inference)

add_library(vton_core_pipeline STATIC pipeline/frame_pipeline.cc pipeline/shoe_session.cc pipeline/plausibility.cc)
target_link_libraries(vton_core_pipeline
  PUBLIC vton_core_inference vton_core_pose vton_core_temporal vton_core_shoe
  PRIVATE absl::strings vton_warnings)
target_link_libraries(vton_core INTERFACE vton_core_pipeline)

add_library(vton_core_evaluation STATIC evaluation/evaluation.cc evaluation/cover.cc evaluation/pseudo_labels.cc)
target_link_libraries(vton_core_evaluation
  PUBLIC vton_core_pipeline vton_core_dataset
  PRIVATE vton_core_metrics opencv_imgcodecs opencv_imgproc absl::strings absl::str_format vton_warnings)
target_link_libraries(vton_core INTERFACE vton_core_evaluation)
