#pragma once

#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/side_classifier.h"
#include "core/pipeline/shoe_session.h"
#include "render/catalog.h"
#include "server/batcher.h"
#include "server/metrics.h"
#include "server/render_thread.h"
#include "server/worker_pool.h"

namespace vton::server {

// What is shared by every session of a server: the three networks, each behind its
// dynamic batcher (one thread per network owns it), the worker pool that runs the
// sessions' CPU work, the render thread, the catalog and the canonical model points.
// Sessions hand work in and get callbacks; nothing here blocks the caller.
struct EngineOptions {
  std::string detector_model, classifier_model, keypointloc_model;  // .onnx paths
  // The engine that runs all three (XNNPACK, about twice OpenCV DNN's speed here).
  core::inference::Backend backend = core::inference::Backend::kXnnpack;
  std::string keypoints;  // assets/keypoints/canonical_keypoints.json
  std::string catalog;    // assets/shoes/catalog.json
  core::inference::DetectorOptions detector;
  core::inference::SideClassifierOptions classifier;
  core::inference::KeyPointLocOptions keypointloc;
  // Small batches on the CPU: neither engine gains per row from larger ones (KeyPointLoc,
  // one thread, OpenCV DNN: 3.09 ms per crop at batch 1, 3.31 at 4, 3.53 at 16; XNNPACK:
  // 1.02 at 1, 1.16 at 8, vton-eval 2026-12-17), and a long batch
  // leaves the workers idle while it runs (8 sessions at 15 fps: batch 16 served 59 frames/s,
  // batch 2-4 83-90). A GPU backend would want larger ones.
  BatcherOptions detector_batch{"detector", 4, 1000};
  BatcherOptions classifier_batch{"classifier", 8, 500};
  // KeyPointLoc: batches of 2 and no wait. On the CPU a row costs about the same in any
  // batch, so waiting for a batch only lines a frame's crops up on one instance while the
  // other idles; with no wait they spread over the instances (one per core), and batches
  // still form on their own when requests queue (5 sessions x 15 fps here, three
  // alternated runs: p50 17 ms against 23 ms with batches of 4 and a 500 us wait).
  // Its threads run at nice 5 (BatcherOptions::nice): 6 sessions x 15 fps here, three
  // alternated runs, p99 35 / 92 / 39 ms against 43 / 133 / 150 at nice 0.
  BatcherOptions keypointloc_batch{"keypointloc", 2, 0, 5};
  // Model instances (each its own thread and network) per stage: KeyPointLoc is the
  // heaviest stage, and one instance can use one core only. 0 = one per hardware thread.
  int keypointloc_instances = 0;
  int classifier_instances = 1;
  int detector_instances = 1;
  int workers = 0;      // 0 = one per hardware thread
  bool render = true;   // start the render thread (EGL); false: rendered_frame is refused
  // A tracked frame (no detector) of a session that wants no rendered frame is decoded
  // only where its crops read (DecodeJpegBgrRegion), after the session planned them.
  bool decode_crops_only = true;
  absl::Status Validate() const;
};

class Engine {
 public:
  static absl::StatusOr<std::unique_ptr<Engine>> Create(const EngineOptions& options, Metrics* metrics);
  ~Engine();

  // CPU work of a session, on the worker pool.
  void Post(std::function<void()> task) { workers_->Post(std::move(task)); }
  // The networks' const halves, for the sessions' workers (DESIGN.md "Serving shape"):
  // a worker prepares its rows (crops, letterbox) and decodes the answers; only the
  // forward passes run on the batchers' threads.
  const core::inference::ShoeDetector& detector() const { return *detectors_.front(); }
  const core::inference::SideClassifier& classifier() const { return *classifiers_.front(); }
  const core::inference::KeyPointLoc& keypointloc() const { return *keypointlocs_.front(); }
  // Batched forward passes of prepared rows (PreparedRow::input); the answer is the raw
  // output row. The callbacks run on the batcher's thread and should only Post() the
  // continuation.
  using ForwardDone = std::function<void(absl::StatusOr<cv::Mat>)>;
  void Detect(cv::Mat input, ForwardDone done);
  void Classify(cv::Mat input, ForwardDone done);
  void Keypoints(cv::Mat input, ForwardDone done);
  // Server-side rendering (kiosks); UNAVAILABLE when the server has no renderer.
  void Render(RenderJob job, RenderThread::Callback done);
  bool render_available() const { return render_ != nullptr; }
  const std::string& render_error() const { return render_error_; }

  const std::vector<render::CatalogEntry>& catalog() const { return catalog_; }
  std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points() const { return model_points_; }
  const EngineOptions& options() const { return options_; }
  int workers() const { return workers_->size(); }

  // Finishes every queued network call and render, then stops the threads.
  void Stop();

 private:
  Engine() = default;
  EngineOptions options_;
  std::vector<render::CatalogEntry> catalog_;
  std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points_;
  std::vector<std::unique_ptr<core::inference::ShoeDetector>> detectors_;
  std::vector<std::unique_ptr<core::inference::SideClassifier>> classifiers_;
  std::vector<std::unique_ptr<core::inference::KeyPointLoc>> keypointlocs_;
  std::unique_ptr<DynamicBatcher<cv::Mat, cv::Mat>> detect_batcher_, classify_batcher_, keypoint_batcher_;
  std::unique_ptr<RenderThread> render_;
  std::string render_error_;
  std::unique_ptr<WorkerPool> workers_;
};

}  // namespace vton::server
