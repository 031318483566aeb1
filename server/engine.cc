#include "server/engine.h"

#include <thread>

#include "absl/strings/str_cat.h"
#include "core/shoe/canonical_keypoints.h"
#include "spdlog/spdlog.h"

namespace vton::server {
namespace {


// Batch metrics of one network: its size, the oldest request's wait, the forward pass.
std::function<void(const BatchStats&)> BatchMetrics(Metrics* m, const std::string& network) {
  const Metrics::Labels labels = {{"network", network}};
  auto* size = m->GetHistogram("vton_batch_size", "Rows per network call (frames for the detector, crops otherwise)",
                               {1, 2, 3, 4, 6, 8, 12, 16, 24, 32}, labels);
  auto* wait = m->GetHistogram("vton_batch_wait_seconds", "How long the oldest request of a batch waited",
                               Metrics::LatencyBuckets(), labels);
  auto* run = m->GetHistogram("vton_network_seconds", "Forward pass of one batch (the rows come prepared; decoding is the workers')",
                              Metrics::LatencyBuckets(), labels);
  auto* cpu = m->GetCounter("vton_network_cpu_seconds_total",
                            "CPU time of the network's forward passes (its batcher threads; the workers prepare the "
                            "rows and decode the answers)",
                            labels);
  auto* rows = m->GetCounter("vton_network_rows_total", "Rows the network ran (frames for the detector, crops otherwise)",
                             labels);
  return [size, wait, run, cpu, rows](const BatchStats& s) {
    size->Observe(s.size);
    wait->Observe(s.oldest_wait_us * 1e-6);
    run->Observe(s.run_us * 1e-6);
    cpu->Add(s.cpu_us * 1e-6);
    rows->Add(s.size);
  };
}

using Batcher = DynamicBatcher<cv::Mat, cv::Mat>;  // prepared rows in, raw output rows out

// Loads `n` instances of one network with create(), runs each once on a prepared example
// row (example(codec)) at every batch size it may be given, and starts the batcher, whose
// thread i owns instance i (its run function holds the only reference). OpenCV DNN sets
// a network up on its first forward pass (tens to hundreds of ms), and XNNPACK compiles
// each batch size on its first call (about 2 ms for KeyPointLoc): better here than in a
// session's frame; a model that cannot run fails here, at start. `codec` gets the first
// instance's codec.
template <typename Codec, typename CreateFn, typename ExampleFn>
absl::StatusOr<std::unique_ptr<Batcher>> StartStage(int n, const BatcherOptions& batch, Metrics* metrics,
                                                    std::optional<const Codec>* codec, CreateFn create,
                                                    ExampleFn example) {
  std::vector<Batcher::RunFn> runs;
  for (int i = 0; i < n; ++i) {
    auto net = create();
    if (!net.ok()) return net.status();
    std::shared_ptr instance(std::move(*net));  // the run function below holds the only reference
    if (i == 0) codec->emplace(instance->codec());
    absl::StatusOr<core::inference::PreparedRow> ex = example(instance->codec());
    if (!ex.ok()) return ex.status();
    for (int rows = batch.max_batch_size; rows >= 1; --rows) {
      auto warm = instance->Forward(std::vector<cv::Mat>(static_cast<size_t>(rows), ex->input));
      if (!warm.ok()) return absl::Status(warm.status().code(), absl::StrCat(batch.name, " warm-up: ", warm.status().message()));
    }
    runs.push_back([instance](std::vector<cv::Mat>& rows) { return instance->Forward(rows); });
  }
  return Batcher::Create(batch, std::move(runs), BatchMetrics(metrics, batch.name));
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
  // Example rows for the warm-up: a grey frame, a box in it.
  const cv::Mat grey(480, 640, CV_8UC3, cv::Scalar(114, 114, 114));
  const core::inference::CropRow row{grey, {200, 150, 160, 120}, core::shoe::Side::kRight};
  using core::inference::DetectorCodec, core::inference::SideClassifierCodec, core::inference::KeyPointLocCodec;
  auto det = StartStage(
      count(options.detector_instances), options.detector_batch, metrics, &e->detector_codec_,
      [&] { return core::inference::ShoeDetector::Create({options.detector_model, options.backend}, options.detector); },
      [&](const DetectorCodec& d) { return d.Prepare(grey); });
  if (!det.ok()) return det.status();
  e->detect_batcher_ = std::move(*det);
  auto cls = StartStage(
      count(options.classifier_instances), options.classifier_batch, metrics, &e->classifier_codec_,
      [&] { return core::inference::SideClassifier::Create({options.classifier_model, options.backend}, options.classifier); },
      [&](const SideClassifierCodec& c) { return c.Prepare(row); });
  if (!cls.ok()) return cls.status();
  e->classify_batcher_ = std::move(*cls);
  auto kpl = StartStage(
      count(options.keypointloc_instances), options.keypointloc_batch, metrics, &e->keypointloc_codec_,
      [&] { return core::inference::KeyPointLoc::Create({options.keypointloc_model, options.backend}, options.keypointloc); },
      [&](const KeyPointLocCodec& k) { return k.Prepare(row); });
  if (!kpl.ok()) return kpl.status();
  e->keypoint_batcher_ = std::move(*kpl);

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

void Engine::Detect(cv::Mat input, ForwardDone done) { detect_batcher_->Submit(std::move(input), std::move(done)); }

void Engine::Classify(cv::Mat input, ForwardDone done) { classify_batcher_->Submit(std::move(input), std::move(done)); }

void Engine::Keypoints(cv::Mat input, ForwardDone done) { keypoint_batcher_->Submit(std::move(input), std::move(done)); }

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
