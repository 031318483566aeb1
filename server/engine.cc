#include "server/engine.h"

#include <thread>

#include "absl/strings/str_cat.h"
#include "core/shoe/canonical_keypoints.h"
#include "spdlog/spdlog.h"

namespace vton::server {
namespace {

using core::inference::CropRow;
using core::inference::Detection;
using core::inference::ShoeKeypoints;
using core::inference::SidePrediction;

// Batch metrics of one network: its size, the oldest request's wait, the forward pass.
std::function<void(const BatchStats&)> BatchMetrics(Metrics* m, const std::string& network) {
  const Metrics::Labels labels = {{"network", network}};
  auto* size = m->GetHistogram("vton_batch_size", "Rows per network call (frames for the detector, crops otherwise)",
                               {1, 2, 3, 4, 6, 8, 12, 16, 24, 32}, labels);
  auto* wait = m->GetHistogram("vton_batch_wait_seconds", "How long the oldest request of a batch waited",
                               Metrics::LatencyBuckets(), labels);
  auto* run = m->GetHistogram("vton_network_seconds", "Forward pass of one batch (crop preparation and decoding included)",
                              Metrics::LatencyBuckets(), labels);
  return [size, wait, run](const BatchStats& s) {
    size->Observe(s.size);
    wait->Observe(s.oldest_wait_us * 1e-6);
    run->Observe(s.run_us * 1e-6);
  };
}

}  // namespace

absl::Status EngineOptions::Validate() const {
  for (const auto* b : {&detector_batch, &classifier_batch, &keypointloc_batch}) {
    if (absl::Status s = b->Validate(); !s.ok()) return s;
  }
  if (workers < 0) return absl::InvalidArgumentError(absl::StrCat("workers = ", workers, ": must be >= 0 (0 = one per core)"));
  for (auto [name, n] : {std::pair{"keypointloc-instances", keypointloc_instances},
                         {"classifier-instances", classifier_instances}, {"detector-instances", detector_instances}}) {
    if (n < 0 || n > 64) return absl::InvalidArgumentError(absl::StrCat("--", name, " = ", n, ": must be 0..64 (0 = one per core)"));
  }
  if (absl::Status s = detector.Validate(); !s.ok()) return s;
  return keypointloc.Validate();
}

absl::StatusOr<std::unique_ptr<Engine>> Engine::Create(const EngineOptions& options, Metrics* metrics) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::unique_ptr<Engine> e(new Engine());
  e->options_ = options;
  auto keypoints = core::shoe::LoadCanonicalKeypoints(options.keypoints);
  if (!keypoints.ok()) return keypoints.status();
  if (static_cast<int>(keypoints->size()) != options.keypointloc.num_keypoints) {
    return absl::InvalidArgumentError(absl::StrCat(options.keypoints, ": ", keypoints->size(),
                                                   " keypoints, KeyPointLoc has ", options.keypointloc.num_keypoints));
  }
  e->model_points_ = std::make_shared<const core::pipeline::ShoeModelPoints>(*keypoints);
  auto catalog = render::LoadShoeCatalog(options.catalog);
  if (!catalog.ok()) return catalog.status();
  e->catalog_ = *catalog;

  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  auto count = [cores](int n) { return n > 0 ? n : cores; };
  std::vector<DynamicBatcher<cv::Mat, std::vector<Detection>>::RunFn> det_runs;
  for (int i = 0; i < count(options.detector_instances); ++i) {
    auto det = core::inference::ShoeDetector::Create({options.detector_model}, options.detector);
    if (!det.ok()) return det.status();
    auto* d = det->get();
    det_runs.push_back([d](std::vector<cv::Mat>& frames) { return d->Run(frames); });
    e->detectors_.push_back(std::move(*det));
  }
  std::vector<DynamicBatcher<CropRow, SidePrediction>::RunFn> cls_runs;
  for (int i = 0; i < count(options.classifier_instances); ++i) {
    auto cls = core::inference::SideClassifier::Create({options.classifier_model}, options.classifier);
    if (!cls.ok()) return cls.status();
    auto* c = cls->get();
    cls_runs.push_back([c](std::vector<CropRow>& rows) { return c->Run(rows); });
    e->classifiers_.push_back(std::move(*cls));
  }
  std::vector<DynamicBatcher<CropRow, ShoeKeypoints>::RunFn> kpl_runs;
  for (int i = 0; i < count(options.keypointloc_instances); ++i) {
    auto kpl = core::inference::KeyPointLoc::Create({options.keypointloc_model}, options.keypointloc);
    if (!kpl.ok()) return kpl.status();
    auto* k = kpl->get();
    kpl_runs.push_back([k](std::vector<CropRow>& rows) { return k->Run(rows); });
    e->keypointlocs_.push_back(std::move(*kpl));
  }
  auto db = DynamicBatcher<cv::Mat, std::vector<Detection>>::Create(options.detector_batch, std::move(det_runs),
                                                                    BatchMetrics(metrics, "detector"));
  if (!db.ok()) return db.status();
  e->detect_batcher_ = std::move(*db);
  auto cb = DynamicBatcher<CropRow, SidePrediction>::Create(options.classifier_batch, std::move(cls_runs),
                                                            BatchMetrics(metrics, "classifier"));
  if (!cb.ok()) return cb.status();
  e->classify_batcher_ = std::move(*cb);
  auto kb = DynamicBatcher<CropRow, ShoeKeypoints>::Create(options.keypointloc_batch, std::move(kpl_runs),
                                                           BatchMetrics(metrics, "keypointloc"));
  if (!kb.ok()) return kb.status();
  e->keypoint_batcher_ = std::move(*kb);

  if (options.render) {
    auto r = RenderThread::Create(e->catalog_);
    if (r.ok()) {
      e->render_ = std::move(*r);
    } else {
      e->render_error_ = std::string(r.status().message());
      spdlog::warn("no server-side rendering: {}", e->render_error_);
    }
  } else {
    e->render_error_ = "rendering is off (--render=false)";
  }
  const int threads = options.workers ? options.workers : cores;
  e->workers_ = std::make_unique<WorkerPool>(threads);
  return e;
}

Engine::~Engine() { Stop(); }

void Engine::Detect(cv::Mat frame, DetectDone done) { detect_batcher_->Submit(std::move(frame), std::move(done)); }

void Engine::Classify(CropRow row, std::function<void(absl::StatusOr<SidePrediction>)> done) {
  classify_batcher_->Submit(row, std::move(done));
}

void Engine::Keypoints(CropRow row, std::function<void(absl::StatusOr<ShoeKeypoints>)> done) {
  keypoint_batcher_->Submit(row, std::move(done));
}

void Engine::Render(RenderJob job, RenderThread::Callback done) {
  if (!render_) {
    done(absl::UnavailableError(absl::StrCat("no server-side rendering: ", render_error_)));
    return;
  }
  render_->Submit(std::move(job), std::move(done));
}

void Engine::Stop() {
  // Network and render threads first (their callbacks post to the workers), then the pool.
  if (detect_batcher_) detect_batcher_->Stop();
  if (classify_batcher_) classify_batcher_->Stop();
  if (keypoint_batcher_) keypoint_batcher_->Stop();
  if (render_) render_->Stop();
  if (workers_) workers_->Stop();
}

}  // namespace vton::server
