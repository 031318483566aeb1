#pragma once

#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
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

// What one frame's trip needs of the engine (PipelineProcessor, frame_processor.h): the
// networks' const codecs (prepare rows, decode answers, on the session's worker), their
// batched forward passes, the render round and the worker pool. Engine is the real one;
// tests put a fake in its place (tests/server/frame_processor_test.cc).
class FrameEngine {
 public:
  virtual ~FrameEngine() = default;
  // CPU work of a session, on the worker pool; false once the engine is stopped (the
  // task is not run: the caller answers what it was for).
  [[nodiscard]] virtual bool Post(std::function<void()> task) = 0;
  // The networks' const halves (DESIGN.md "Serving shape"): immutable, shared by every
  // worker. Only the batchers' threads hold the networks themselves.
  virtual const core::inference::DetectorCodec& detector() const = 0;
  virtual const core::inference::SideClassifierCodec& classifier() const = 0;
  virtual const core::inference::KeyPointLocCodec& keypointloc() const = 0;
  // Batched forward passes of prepared rows (PreparedRow::input); the answer is the raw
  // output row, or the batch's error. The callbacks run on a batcher's thread and should
  // only Post() the continuation.
  using ForwardDone = std::function<void(absl::StatusOr<cv::Mat>)>;
  virtual void Detect(cv::Mat input, ForwardDone done) = 0;
  virtual void Classify(cv::Mat input, ForwardDone done) = 0;
  virtual void Keypoints(cv::Mat input, ForwardDone done) = 0;
  // Server-side rendering (kiosks); UNAVAILABLE when the server has no renderer. The
  // callback runs on the render thread.
  virtual void Render(RenderJob job, RenderThread::Callback done) = 0;
  virtual std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points() const = 0;
  // EngineOptions::decode_crops_only.
  virtual bool decode_crops_only() const = 0;
};

class Engine final : public FrameEngine {
 public:
  static absl::StatusOr<std::unique_ptr<Engine>> Create(const EngineOptions& options, Metrics* metrics);
  ~Engine() override;

  bool Post(std::function<void()> task) override { return workers_->Post(std::move(task)); }
  const core::inference::DetectorCodec& detector() const override { return *detector_codec_; }
  const core::inference::SideClassifierCodec& classifier() const override { return *classifier_codec_; }
  const core::inference::KeyPointLocCodec& keypointloc() const override { return *keypointloc_codec_; }
  void Detect(cv::Mat input, ForwardDone done) override;
  void Classify(cv::Mat input, ForwardDone done) override;
  void Keypoints(cv::Mat input, ForwardDone done) override;
  void Render(RenderJob job, RenderThread::Callback done) override;
  std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points() const override { return model_points_; }
  bool decode_crops_only() const override { return options_.decode_crops_only; }

  bool render_available() const { return render_ != nullptr; }
  const std::string& render_error() const { return render_error_; }
  const std::vector<render::CatalogEntry>& catalog() const { return catalog_; }
  const EngineOptions& options() const { return options_; }
  int workers() const { return workers_->size(); }

  // Finishes every queued network call and render, then stops the threads.
  void Stop();

 private:
  Engine() = default;
  EngineOptions options_;
  std::vector<render::CatalogEntry> catalog_;
  std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points_;
  // The codecs of the networks (copies of the first instance's; every instance has the
  // same). The networks themselves are owned by their batchers' run functions, so that
  // nothing but a batcher thread can reach a non-const Forward.
  std::optional<const core::inference::DetectorCodec> detector_codec_;
  std::optional<const core::inference::SideClassifierCodec> classifier_codec_;
  std::optional<const core::inference::KeyPointLocCodec> keypointloc_codec_;
  std::unique_ptr<DynamicBatcher<cv::Mat, cv::Mat>> detect_batcher_, classify_batcher_, keypoint_batcher_;
  std::unique_ptr<RenderThread> render_;
  std::string render_error_;
  std::unique_ptr<WorkerPool> workers_;
};

}  // namespace vton::server
