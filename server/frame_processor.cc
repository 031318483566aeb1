#include "server/frame_processor.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "server/jpeg_decode.h"
#include "server/result_encoder.h"

namespace vton::server {
namespace {

using Clock = std::chrono::steady_clock;

int64_t Us(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration_cast<std::chrono::microseconds>(b - a).count();
}

uint32_t Clamp32(int64_t us) { return static_cast<uint32_t>(std::clamp<int64_t>(us, 0, UINT32_MAX)); }

}  // namespace

// One frame's state on its way through the stages. The stages run one after another (a
// Post orders each hand-over), so each field has one writer at a time: the stage named
// beside it, or a batcher's answer filling only its own slot before it resumes the job.
struct PipelineProcessor::Job {
  v1::Frame frame;
  Clock::time_point received;
  std::optional<uint64_t> previous_sequence;  // set when this frame's sequence went backwards
  Clock::time_point started;  // kCheck's start: the end of the queue, the decode's clock
  Clock::time_point decoded;  // kDecode's end: the detector round's clock
  // The decoded frame; while decode_pending (a tracked frame, decoded only where its
  // crops read), allocated but not yet filled: kPlan decodes the crops' union.
  cv::Mat image;
  bool decode_pending = false;
  int64_t decode_us = 0;  // the checks before a pending decode
  // The detector round, when the tracker asks for it: the prepared frame, the raw answer
  // (decoded on a worker in kDetections) and the boxes.
  core::inference::PreparedRow detector_in;
  absl::StatusOr<cv::Mat> detector_out = cv::Mat();
  std::optional<std::vector<core::inference::Detection>> detections;
  core::pipeline::FramePlan plan;  // kPlan
  // The network round's rows as prepared on a worker, and the networks' raw answers
  // (decoded on a worker in kFit).
  std::vector<core::inference::PreparedRow> classifier_in, keypoint_in;
  std::vector<cv::Mat> classifier_out, keypoint_out;
  std::atomic<int> pending{0};
  std::mutex mu;  // error, classify/keypoint times (batcher threads)
  absl::Status error;
  Clock::time_point round_start;
  int64_t classify_us = 0, keypoints_us = 0;
  std::vector<core::pipeline::PipelineShoe> shoes;  // kFit, for kRender
  int64_t encode_us = 0;                             // kFit's encoding, for kEncodeRendered
  absl::StatusOr<cv::Mat> rendered = cv::Mat();      // the render thread's answer
  v1::Result out;                                    // every stage; kEmit sends it
  FrameProcessor::Done done;
};

PipelineProcessor::PipelineProcessor(FrameEngine* engine, ServerMetrics* metrics, SessionSetup setup, FrameLimits limits)
    : engine_(engine),
      metrics_(metrics),
      setup_(std::move(setup)),
      limits_(limits),
      shoe_(setup_.policy, engine->model_points()) {
  (void)shoe_.SetIntrinsics(setup_.intrinsics);  // validated by ValidateSessionConfig
}

void PipelineProcessor::Process(FrameInput input, Done done) {
  auto job = std::make_shared<Job>();
  job->frame = std::move(input.frame);
  job->received = input.received;
  job->previous_sequence = input.previous_sequence;
  job->done = std::move(done);
  Resume(std::move(job), Stage::kCheck);
}

// The stage order, top to bottom. A stage returns the next one to run now; kAwait when
// it has handed the frame to a batcher or the render thread, whose answer resumes it on a
// worker at the stage after; kEmit when the frame is answered (a failure included).
void PipelineProcessor::Run(const std::shared_ptr<Job>& job, Stage stage) {
  for (;;) {
    switch (stage) {
      case Stage::kCheck: stage = Check(*job); break;        // order, then the JPEG's header and size
      case Stage::kDecode: stage = Decode(*job); break;      // all of it, or (tracked) only later
      case Stage::kDetect: stage = Detect(job); break;       // the detector round, when the tracker asks
      case Stage::kDetections: stage = Detections(*job); break;
      case Stage::kPlan: stage = Plan(*job); break;          // the crops (a tracked frame decodes these)
      case Stage::kNetworks: stage = Networks(job); break;   // classifier and KeyPointLoc rows together
      case Stage::kFit: stage = Fit(*job); break;            // the answers decoded, PnP, filters, encoding
      case Stage::kRender: stage = Render(job); break;       // kiosks: the render round
      case Stage::kEncodeRendered: stage = EncodeRendered(*job); break;
      case Stage::kEmit: return Emit(*job);
      case Stage::kAwait: return;
    }
  }
}

// Every stage of a frame runs on a worker through here: an exception (OpenCV's, say)
// becomes that frame's FRAME_INTERNAL_ERROR, so the session goes on.
// A frame resumed after the engine stopped is not run: it is answered here, on the
// caller's thread.
void PipelineProcessor::Resume(std::shared_ptr<Job> job, Stage stage) {
  const bool posted = engine_->Post([self = shared_from_this(), job, stage] {
    try {
      self->Run(job, stage);
    } catch (const std::exception& e) {
      self->Fail(*job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("server error: ", e.what()));
      self->Emit(*job);
    }
  });
  if (!posted) {
    Fail(*job, v1::FRAME_INTERNAL_ERROR, "the server is stopping");
    Emit(*job);
  }
}

PipelineProcessor::Stage PipelineProcessor::Fail(Job& job, v1::FrameStatusCode code, const std::string& message) {
  job.out.mutable_status()->set_code(code);
  job.out.mutable_status()->set_message(message);
  job.out.clear_shoes();
  job.out.clear_rendered_jpeg();
  return Stage::kEmit;
}

PipelineProcessor::Stage PipelineProcessor::FailDecode(Job& job, const absl::Status& status) {
  const std::string message = absl::StrCat(status.message(), " (", job.frame.jpeg().size(), " bytes)");
  return Fail(job, v1::FRAME_DECODE_ERROR, message);
}

void PipelineProcessor::RecordDecode(Job& job, int64_t us) {
  job.out.mutable_timings()->set_decode_us(Clamp32(us));
  metrics_->decode->Observe(us * 1e-6);
}

PipelineProcessor::Stage PipelineProcessor::Check(Job& job) {
  job.started = Clock::now();
  job.out.set_sequence(job.frame.sequence());
  job.out.set_capture_time_us(job.frame.capture_time_us());
  job.out.mutable_timings()->set_queue_us(Clamp32(Us(job.received, job.started)));
  metrics_->queue->Observe(Us(job.received, job.started) * 1e-6);
  if (job.previous_sequence) {
    return Fail(job, v1::FRAME_OUT_OF_ORDER,
                absl::StrCat("frame.sequence = ", job.frame.sequence(), ": not greater than the previous frame's ",
                             *job.previous_sequence));
  }
  const FrameCheck check = CheckFrameJpeg(job.frame.jpeg(), setup_.intrinsics.width, setup_.intrinsics.height, limits_);
  if (check.code != v1::FRAME_OK) return Fail(job, check.code, check.message);
  return Stage::kDecode;
}

PipelineProcessor::Stage PipelineProcessor::Decode(Job& job) {
  const int w = setup_.intrinsics.width, h = setup_.intrinsics.height;
  if (!shoe_.NeedsDetection() && engine_->decode_crops_only() && !setup_.effective.outputs().rendered_frame()) {
    // Tracking: the crops' places are known before the pixels; kPlan decodes those.
    job.image.create(h, w, CV_8UC3);
    job.decode_pending = true;
    job.decode_us = Us(job.started, Clock::now());
    return Stage::kPlan;
  }
  auto decoded = DecodeJpegBgr(job.frame.jpeg());
  if (!decoded.ok()) return FailDecode(job, decoded.status());
  job.image = std::move(*decoded);
  if (job.image.cols != w || job.image.rows != h) {
    return Fail(job, v1::FRAME_SIZE_MISMATCH, absl::StrCat("frame.jpeg decodes to ", job.image.cols, "x",
                                                            job.image.rows, ": the session's config says ", w, "x", h));
  }
  job.decoded = Clock::now();
  RecordDecode(job, Us(job.started, job.decoded));
  return shoe_.NeedsDetection() ? Stage::kDetect : Stage::kPlan;
}

PipelineProcessor::Stage PipelineProcessor::Detect(const std::shared_ptr<Job>& job) {
  auto prepared = engine_->detector().Prepare(job->image);
  if (!prepared.ok()) return Fail(*job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("detector: ", prepared.status().message()));
  job->detector_in = std::move(*prepared);
  engine_->Detect(job->detector_in.input, [self = shared_from_this(), job](absl::StatusOr<cv::Mat> out) {
    job->detector_out = std::move(out);
    self->Resume(job, Stage::kDetections);
  });
  return Stage::kAwait;
}

PipelineProcessor::Stage PipelineProcessor::Detections(Job& job) {
  if (!job.detector_out.ok()) {
    return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("detector: ", job.detector_out.status().message()));
  }
  job.detections = engine_->detector().Decode(*job.detector_out, job.detector_in);
  job.detector_in = {};
  job.detector_out = cv::Mat();
  const int64_t us = Us(job.decoded, Clock::now());  // preparation, queue, forward pass and decoding
  job.out.mutable_timings()->set_detect_us(Clamp32(us));
  metrics_->detect->Observe(us * 1e-6);
  return Stage::kPlan;
}

PipelineProcessor::Stage PipelineProcessor::Plan(Job& job) {
  auto plan = shoe_.Plan(job.image, job.detections ? &*job.detections : nullptr);
  if (!plan.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(plan.status().message()));
  job.plan = std::move(*plan);
  if (job.decode_pending) {
    const auto t0 = Clock::now();
    const cv::Size size = job.image.size();
    cv::Rect region;
    for (const auto& row : job.plan.classifier_rows) region |= engine_->classifier().SourceRect(row, size);
    for (const auto& row : job.plan.keypoint_rows) region |= engine_->keypointloc().SourceRect(row, size);
    if (!region.empty()) {
      auto decoded = DecodeJpegBgrRegion(job.frame.jpeg(), region, &job.image);
      if (!decoded.ok()) return FailDecode(job, decoded.status());
    }
    job.decode_pending = false;
    RecordDecode(job, job.decode_us + Us(t0, Clock::now()));
  }
  return job.plan.classifier_rows.empty() && job.plan.keypoint_rows.empty() ? Stage::kFit : Stage::kNetworks;
}

PipelineProcessor::Stage PipelineProcessor::Networks(const std::shared_ptr<Job>& job) {
  const size_t n_cls = job->plan.classifier_rows.size(), n_kpl = job->plan.keypoint_rows.size();
  job->round_start = Clock::now();
  // The rows' const preparation (crops), here on the worker; the batchers only forward.
  for (const auto& row : job->plan.classifier_rows) {
    auto p = engine_->classifier().Prepare(row);
    if (!p.ok()) return Fail(*job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("side classifier: ", p.status().message()));
    job->classifier_in.push_back(std::move(*p));
  }
  for (const auto& row : job->plan.keypoint_rows) {
    auto p = engine_->keypointloc().Prepare(row);
    if (!p.ok()) return Fail(*job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("keypointloc: ", p.status().message()));
    job->keypoint_in.push_back(std::move(*p));
  }
  job->classifier_out.resize(n_cls);
  job->keypoint_out.resize(n_kpl);
  job->pending = static_cast<int>(n_cls + n_kpl);
  // The last answer of the round resumes the frame on a worker.
  auto arrive = [self = shared_from_this(), job](const absl::Status& s, bool classifier) {
    {
      std::lock_guard<std::mutex> lock(job->mu);
      if (!s.ok() && job->error.ok()) job->error = s;
      const int64_t us = Us(job->round_start, Clock::now());
      (classifier ? job->classify_us : job->keypoints_us) = us;
    }
    if (--job->pending == 0) self->Resume(job, Stage::kFit);
  };
  for (size_t i = 0; i < n_cls; ++i) {
    engine_->Classify(job->classifier_in[i].input, [job, i, arrive](absl::StatusOr<cv::Mat> out) {
      if (out.ok()) job->classifier_out[i] = std::move(*out);
      arrive(out.status(), true);
    });
  }
  for (size_t i = 0; i < n_kpl; ++i) {
    engine_->Keypoints(job->keypoint_in[i].input, [job, i, arrive](absl::StatusOr<cv::Mat> out) {
      if (out.ok()) job->keypoint_out[i] = std::move(*out);
      arrive(out.status(), false);
    });
  }
  return Stage::kAwait;
}

PipelineProcessor::Stage PipelineProcessor::Fit(Job& job) {
  if (!job.error.ok()) {
    return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("network round: ", job.error.message()));
  }
  auto* timings = job.out.mutable_timings();
  // The round's answers decoded (const), here on the worker.
  const auto t_decode = Clock::now();
  std::vector<core::inference::SidePrediction> sides;
  for (const cv::Mat& o : job.classifier_out) sides.push_back(core::inference::SideClassifierCodec::Decode(o));
  const int64_t classify_decode_us = Us(t_decode, Clock::now());
  std::vector<core::inference::ShoeKeypoints> keypoints;
  for (size_t i = 0; i < job.keypoint_out.size(); ++i) {
    keypoints.push_back(engine_->keypointloc().Decode(job.keypoint_out[i], job.keypoint_in[i]));
  }
  const int64_t keypoints_decode_us = Us(t_decode, Clock::now()) - classify_decode_us;
  job.classifier_in.clear();
  job.classifier_out.clear();
  job.keypoint_in.clear();
  job.keypoint_out.clear();
  if (!job.plan.rois.empty()) {  // each: preparation, queue, forward pass and decoding
    timings->set_classify_us(Clamp32(job.classify_us + classify_decode_us));
    timings->set_keypoints_us(Clamp32(job.keypoints_us + keypoints_decode_us));
    metrics_->classify->Observe((job.classify_us + classify_decode_us) * 1e-6);
    metrics_->keypoints->Observe((job.keypoints_us + keypoints_decode_us) * 1e-6);
  }
  // The filters' clock: the client's capture time when it sends one, else the server's;
  // strictly increasing either way.
  double t = job.frame.capture_time_us() > 0 ? job.frame.capture_time_us() * 1e-6
                                             : std::chrono::duration<double>(job.received - started_).count();
  if (t <= last_time_s_) t = last_time_s_ + 1e-3;
  last_time_s_ = t;
  auto result = shoe_.Finish(job.plan, sides, std::move(keypoints), t);
  if (!result.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(result.status().message()));
  job.shoes = std::move(result->shoes);
  timings->set_pose_us(Clamp32(result->times.pose_us));
  metrics_->pose->Observe(result->times.pose_us * 1e-6);
  metrics_->pnp_from_prior->Add(result->pnp.from_prior);
  metrics_->pnp_searched->Add(result->pnp.solves - result->pnp.from_prior);
  metrics_->pnp_hypotheses->Add(result->pnp.ransac_iterations);

  const auto t0 = Clock::now();
  const v1::OutputOptions& outputs = setup_.effective.outputs();
  for (const auto& s : job.shoes) EncodeShoe(s, setup_.intrinsics, outputs, job.out.add_shoes());
  job.encode_us = Us(t0, Clock::now());
  timings->set_encode_us(Clamp32(job.encode_us));
  return outputs.rendered_frame() ? Stage::kRender : Stage::kEmit;
}

PipelineProcessor::Stage PipelineProcessor::Render(const std::shared_ptr<Job>& job) {
  RenderJob r;
  r.frame_bgr = job->image;
  r.intrinsics = setup_.intrinsics;
  r.leg_mask = cv::Mat::zeros(job->image.size(), CV_8U);
  for (const auto& s : job->shoes) {
    if (s.cam_from_model) r.shoes.push_back({setup_.asset_id, setup_.variant, s.side.side, *s.cam_from_model});
    s.leg_mask.PasteInto(&r.leg_mask);
  }
  const auto t_render = Clock::now();
  engine_->Render(std::move(r), [self = shared_from_this(), job, t_render](absl::StatusOr<cv::Mat> img) {
    const int64_t render_us = Us(t_render, Clock::now());
    job->out.mutable_timings()->set_render_us(Clamp32(render_us));
    self->metrics_->render->Observe(render_us * 1e-6);
    job->rendered = std::move(img);
    self->Resume(job, Stage::kEncodeRendered);
  });
  return Stage::kAwait;
}

PipelineProcessor::Stage PipelineProcessor::EncodeRendered(Job& job) {
  if (!job.rendered.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(job.rendered.status().message()));
  const auto t0 = Clock::now();
  cv::Mat out = *job.rendered;
  if (out.cols != setup_.render_width || out.rows != setup_.render_height) {
    cv::resize(out, out, cv::Size(setup_.render_width, setup_.render_height), 0, 0, cv::INTER_AREA);
  }
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", out, jpeg, {cv::IMWRITE_JPEG_QUALITY, setup_.jpeg_quality});
  job.out.set_rendered_jpeg(jpeg.data(), jpeg.size());
  job.out.mutable_timings()->set_encode_us(Clamp32(job.encode_us + Us(t0, Clock::now())));
  return Stage::kEmit;
}

void PipelineProcessor::Emit(Job& job) {
  if (!job.done) return;  // already answered (an exception after Emit)
  auto* timings = job.out.mutable_timings();
  metrics_->encode->Observe(timings->encode_us() * 1e-6);
  const int64_t total = Us(job.received, Clock::now());
  timings->set_total_us(Clamp32(total));
  metrics_->total->Observe(total * 1e-6);
  if (!job.out.has_status()) job.out.mutable_status()->set_code(v1::FRAME_OK);
  metrics_->FrameStatus(job.out.status().code())->Add();
  auto done = std::move(job.done);
  job.done = nullptr;
  done(std::move(job.out));
}

}  // namespace vton::server
