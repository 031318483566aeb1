#include "server/frame_processor.h"

#include <atomic>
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

struct PipelineProcessor::Job {
  v1::Frame frame;
  Clock::time_point received;
  std::optional<uint64_t> previous_sequence;  // set when this frame's sequence went backwards
  // The decoded frame; while decode_pending (a tracked frame, decoded only where its
  // crops read), allocated but not yet filled: PlanAndRun decodes the crops' union.
  cv::Mat image;
  bool decode_pending = false;
  int64_t decode_us = 0;  // the checks before a pending decode
  core::pipeline::FramePlan plan;
  // Round 2's rows as prepared on a worker, and the networks' raw answers (decoded on a
  // worker in FinishFrame).
  std::vector<core::inference::PreparedRow> classifier_in, keypoint_in;
  std::vector<cv::Mat> classifier_out, keypoint_out;
  std::atomic<int> pending{0};
  std::mutex mu;  // error, classify/keypoint times (batcher threads)
  absl::Status error;
  Clock::time_point round_start;
  int64_t classify_us = 0, keypoints_us = 0;
  v1::Result out;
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
  Step(job, [this, job] { Decode(job); });
}

// Every step of a frame runs on a worker through here: an exception (OpenCV's, say)
// becomes that frame's FRAME_INTERNAL_ERROR, so the session goes on.
// A step posted after the engine stopped is not run: the frame is answered here, on the
// caller's thread.
void PipelineProcessor::Step(std::shared_ptr<Job> job, std::function<void()> step) {
  const bool posted = engine_->Post([self = shared_from_this(), job, step = std::move(step)] {
    try {
      step();
    } catch (const std::exception& e) {
      self->Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("server error: ", e.what()));
    }
  });
  if (!posted) Fail(std::move(job), v1::FRAME_INTERNAL_ERROR, "the server is stopping");
}

void PipelineProcessor::Fail(std::shared_ptr<Job> job, v1::FrameStatusCode code, const std::string& message) {
  job->out.mutable_status()->set_code(code);
  job->out.mutable_status()->set_message(message);
  job->out.clear_shoes();
  job->out.clear_rendered_jpeg();
  Emit(std::move(job));
}

void PipelineProcessor::FailDecode(std::shared_ptr<Job> job, const absl::Status& status) {
  const std::string message = absl::StrCat(status.message(), " (", job->frame.jpeg().size(), " bytes)");
  Fail(std::move(job), v1::FRAME_DECODE_ERROR, message);
}

void PipelineProcessor::RecordDecode(Job* job, int64_t us) {
  job->out.mutable_timings()->set_decode_us(Clamp32(us));
  metrics_->decode->Observe(us * 1e-6);
}

void PipelineProcessor::Decode(std::shared_ptr<Job> job) {
  const auto t0 = Clock::now();
  job->out.set_sequence(job->frame.sequence());
  job->out.set_capture_time_us(job->frame.capture_time_us());
  job->out.mutable_timings()->set_queue_us(Clamp32(Us(job->received, t0)));
  metrics_->queue->Observe(Us(job->received, t0) * 1e-6);
  if (job->previous_sequence) {
    return Fail(job, v1::FRAME_OUT_OF_ORDER,
                absl::StrCat("frame.sequence = ", job->frame.sequence(), ": not greater than the previous frame's ",
                             *job->previous_sequence));
  }
  const std::string& jpeg = job->frame.jpeg();
  const int w = setup_.intrinsics.width, h = setup_.intrinsics.height;
  if (FrameCheck check = CheckFrameJpeg(jpeg, w, h, limits_); check.code != v1::FRAME_OK) {
    return Fail(job, check.code, check.message);
  }
  if (!shoe_.NeedsDetection() && engine_->decode_crops_only() && !setup_.effective.outputs().rendered_frame()) {
    // Tracking: the crops' places are known before the pixels; PlanAndRun decodes those.
    job->image.create(h, w, CV_8UC3);
    job->decode_pending = true;
    job->decode_us = Us(t0, Clock::now());
    return PlanAndRun(job, nullptr);
  }
  auto decoded = DecodeJpegBgr(jpeg);
  if (!decoded.ok()) return FailDecode(job, decoded.status());
  cv::Mat image = std::move(*decoded);
  if (image.cols != w || image.rows != h) {
    return Fail(job, v1::FRAME_SIZE_MISMATCH, absl::StrCat("frame.jpeg decodes to ", image.cols, "x", image.rows,
                                                            ": the session's config says ", w, "x", h));
  }
  job->image = image;
  const auto t1 = Clock::now();
  RecordDecode(job.get(), Us(t0, t1));
  if (!shoe_.NeedsDetection()) return PlanAndRun(job, nullptr);
  auto prepared = engine_->detector().Prepare(job->image);
  if (!prepared.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("detector: ", prepared.status().message()));
  cv::Mat input = prepared->input;
  engine_->Detect(input, [self = shared_from_this(), job, t1, prep = std::move(*prepared)](auto out) {
    self->Step(job, [self, job, t1, prep, out = std::move(out)]() {
      if (!out.ok()) {
        return self->Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("detector: ", out.status().message()));
      }
      const auto dets = self->engine_->detector().Decode(*out, prep);
      const int64_t us = Us(t1, Clock::now());  // preparation, queue, forward pass and decoding
      job->out.mutable_timings()->set_detect_us(Clamp32(us));
      self->metrics_->detect->Observe(us * 1e-6);
      self->PlanAndRun(job, &dets);
    });
  });
}

void PipelineProcessor::PlanAndRun(std::shared_ptr<Job> job, const std::vector<core::inference::Detection>* detections) {
  auto plan = shoe_.Plan(job->image, detections);
  if (!plan.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(plan.status().message()));
  job->plan = std::move(*plan);
  const size_t n_cls = job->plan.classifier_rows.size(), n_kpl = job->plan.keypoint_rows.size();
  if (job->decode_pending) {
    const auto t0 = Clock::now();
    const cv::Size size = job->image.size();
    cv::Rect region;
    for (const auto& row : job->plan.classifier_rows) region |= engine_->classifier().SourceRect(row, size);
    for (const auto& row : job->plan.keypoint_rows) region |= engine_->keypointloc().SourceRect(row, size);
    if (!region.empty()) {
      auto decoded = DecodeJpegBgrRegion(job->frame.jpeg(), region, &job->image);
      if (!decoded.ok()) return FailDecode(job, decoded.status());
    }
    job->decode_pending = false;
    RecordDecode(job.get(), job->decode_us + Us(t0, Clock::now()));
  }
  if (n_cls + n_kpl == 0) return FinishFrame(job);
  job->round_start = Clock::now();
  // The rows' const preparation (crops), here on the worker; the batchers only forward.
  for (const auto& row : job->plan.classifier_rows) {
    auto p = engine_->classifier().Prepare(row);
    if (!p.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("side classifier: ", p.status().message()));
    job->classifier_in.push_back(std::move(*p));
  }
  for (const auto& row : job->plan.keypoint_rows) {
    auto p = engine_->keypointloc().Prepare(row);
    if (!p.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("keypointloc: ", p.status().message()));
    job->keypoint_in.push_back(std::move(*p));
  }
  job->classifier_out.resize(n_cls);
  job->keypoint_out.resize(n_kpl);
  job->pending = static_cast<int>(n_cls + n_kpl);
  // The last callback of the round posts the rest of the frame to a worker.
  auto arrive = [self = shared_from_this(), job](const absl::Status& s, bool classifier) {
    {
      std::lock_guard<std::mutex> lock(job->mu);
      if (!s.ok() && job->error.ok()) job->error = s;
      const int64_t us = Us(job->round_start, Clock::now());
      (classifier ? job->classify_us : job->keypoints_us) = us;
    }
    if (--job->pending == 0) self->Step(job, [self, job] { self->FinishFrame(job); });
  };
  for (size_t i = 0; i < n_cls; ++i) {
    engine_->Classify(job->classifier_in[i].input, [job, i, arrive](auto out) {
      if (out.ok()) job->classifier_out[i] = std::move(*out);
      arrive(out.status(), true);
    });
  }
  for (size_t i = 0; i < n_kpl; ++i) {
    engine_->Keypoints(job->keypoint_in[i].input, [job, i, arrive](auto out) {
      if (out.ok()) job->keypoint_out[i] = std::move(*out);
      arrive(out.status(), false);
    });
  }
}

void PipelineProcessor::FinishFrame(std::shared_ptr<Job> job) {
  if (!job->error.ok()) {
    return Fail(job, v1::FRAME_INTERNAL_ERROR, absl::StrCat("network round: ", job->error.message()));
  }
  auto* timings = job->out.mutable_timings();
  // The round's answers decoded (const), here on the worker.
  const auto t_decode = Clock::now();
  std::vector<core::inference::SidePrediction> sides;
  for (const cv::Mat& o : job->classifier_out) sides.push_back(core::inference::SideClassifierCodec::Decode(o));
  const int64_t classify_decode_us = Us(t_decode, Clock::now());
  std::vector<core::inference::ShoeKeypoints> keypoints;
  for (size_t i = 0; i < job->keypoint_out.size(); ++i) {
    keypoints.push_back(engine_->keypointloc().Decode(job->keypoint_out[i], job->keypoint_in[i]));
  }
  const int64_t keypoints_decode_us = Us(t_decode, Clock::now()) - classify_decode_us;
  job->classifier_in.clear();
  job->classifier_out.clear();
  job->keypoint_in.clear();
  job->keypoint_out.clear();
  if (!job->plan.rois.empty()) {  // each: preparation, queue, forward pass and decoding
    timings->set_classify_us(Clamp32(job->classify_us + classify_decode_us));
    timings->set_keypoints_us(Clamp32(job->keypoints_us + keypoints_decode_us));
    metrics_->classify->Observe((job->classify_us + classify_decode_us) * 1e-6);
    metrics_->keypoints->Observe((job->keypoints_us + keypoints_decode_us) * 1e-6);
  }
  // The filters' clock: the client's capture time when it sends one, else the server's;
  // strictly increasing either way.
  double t = job->frame.capture_time_us() > 0 ? job->frame.capture_time_us() * 1e-6
                                              : std::chrono::duration<double>(job->received - started_).count();
  if (t <= last_time_s_) t = last_time_s_ + 1e-3;
  last_time_s_ = t;
  auto result = shoe_.Finish(job->plan, sides, std::move(keypoints), t);
  if (!result.ok()) return Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(result.status().message()));
  const std::vector<core::pipeline::PipelineShoe>& shoes = result->shoes;
  timings->set_pose_us(Clamp32(result->times.pose_us));
  metrics_->pose->Observe(result->times.pose_us * 1e-6);
  metrics_->pnp_from_prior->Add(result->pnp.from_prior);
  metrics_->pnp_searched->Add(result->pnp.solves - result->pnp.from_prior);
  metrics_->pnp_hypotheses->Add(result->pnp.ransac_iterations);

  const auto t0 = Clock::now();
  const v1::OutputOptions& outputs = setup_.effective.outputs();
  for (const auto& s : shoes) EncodeShoe(s, setup_.intrinsics, outputs, job->out.add_shoes());
  int64_t encode_us = Us(t0, Clock::now());
  timings->set_encode_us(Clamp32(encode_us));
  if (!outputs.rendered_frame()) return Emit(job);

  RenderJob r;
  r.frame_bgr = job->image;
  r.intrinsics = setup_.intrinsics;
  r.leg_mask = cv::Mat::zeros(job->image.size(), CV_8U);
  for (const auto& s : shoes) {
    if (s.cam_from_model) r.shoes.push_back({setup_.asset_id, setup_.variant, s.side.side, *s.cam_from_model});
    s.leg_mask.PasteInto(&r.leg_mask);
  }
  const auto t_render = Clock::now();
  engine_->Render(std::move(r), [self = shared_from_this(), job, t_render, encode_us](absl::StatusOr<cv::Mat> img) {
    const int64_t render_us = Us(t_render, Clock::now());
    self->Step(job, [self, job, render_us, encode_us, img = std::move(img)]() {
      job->out.mutable_timings()->set_render_us(Clamp32(render_us));
      self->metrics_->render->Observe(render_us * 1e-6);
      if (!img.ok()) return self->Fail(job, v1::FRAME_INTERNAL_ERROR, std::string(img.status().message()));
      const auto t0 = Clock::now();
      cv::Mat out = *img;
      if (out.cols != self->setup_.render_width || out.rows != self->setup_.render_height) {
        cv::resize(out, out, cv::Size(self->setup_.render_width, self->setup_.render_height), 0, 0, cv::INTER_AREA);
      }
      std::vector<uchar> jpeg;
      cv::imencode(".jpg", out, jpeg, {cv::IMWRITE_JPEG_QUALITY, self->setup_.jpeg_quality});
      job->out.set_rendered_jpeg(jpeg.data(), jpeg.size());
      job->out.mutable_timings()->set_encode_us(Clamp32(encode_us + Us(t0, Clock::now())));
      self->Emit(job);
    });
  });
}

void PipelineProcessor::Emit(std::shared_ptr<Job> job) {
  auto* timings = job->out.mutable_timings();
  metrics_->encode->Observe(timings->encode_us() * 1e-6);
  const int64_t total = Us(job->received, Clock::now());
  timings->set_total_us(Clamp32(total));
  metrics_->total->Observe(total * 1e-6);
  if (!job->out.has_status()) job->out.mutable_status()->set_code(v1::FRAME_OK);
  metrics_->FrameStatus(job->out.status().code())->Add();
  auto done = std::move(job->done);
  done(std::move(job->out));
}

}  // namespace vton::server
