// A session's frames through the real FrameFlow and PipelineProcessor with a fake engine
// in the networks' place (server/engine.h's FrameEngine): the real codecs, JPEG decode,
// tracker, PnP and encoding, but forward passes the test answers (and holds, or fails)
// itself. It shows the stage order (the detector when there is no track, then the
// classifier and KeyPointLoc together, the render round when asked), the flow policy
// while a frame is in the networks (the newest frame wins, drops counted, results in
// order), and that a bad frame, a failed network or a stopped engine answers that frame
// and no other.
#include "server/frame_processor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/shoe/canonical_keypoints.h"
#include "server/frame_flow.h"
#include "server/worker_pool.h"

namespace vton::server {
namespace {

using namespace std::chrono_literals;
using core::inference::DetectorCodec;
using core::inference::KeyPointLocCodec;
using core::inference::SideClassifierCodec;

constexpr int kWidth = 320, kHeight = 240;

template <typename T>
T Ok(absl::StatusOr<T> v) {
  EXPECT_TRUE(v.ok()) << v.status();
  return std::move(*v);
}

// The networks' raw answers, shaped as the shipped models' (a 144-px detector with a 36 x 36
// grid, a 96-px classifier, a 128-px KeyPointLoc with 40 heatmaps of 32 x 32 and the leg
// logits): one confident shoe in the middle of the frame, said to be a right shoe, with
// keypoints spread over its crop.
cv::Mat DetectorAnswer() {
  const int g = 36, shape[] = {1, 5, g, g};
  cv::Mat out(4, shape, CV_32F, cv::Scalar(0));
  cv::Mat heat(g, g, CV_32F, out.ptr<float>(0, 0));
  heat.setTo(-20);
  // The frame (320 x 240) is letterboxed at 144 / 320 = 0.45: its centre is input (72, 54),
  // cell (18, 13) with offsets 0; a 60 x 40-px box in the input is 133 x 89 frame pixels.
  heat.at<float>(13, 18) = 5;
  cv::Mat(g, g, CV_32F, out.ptr<float>(0, 3)).setTo(std::log(60.0f / 16));
  cv::Mat(g, g, CV_32F, out.ptr<float>(0, 4)).setTo(std::log(40.0f / 16));
  return out;
}

cv::Mat ClassifierAnswer() { return (cv::Mat_<float>(1, 2) << -2.0f, 2.0f); }  // right, p = 0.98

cv::Mat KeypointAnswer() {
  const int k = 40, hm = 32, shape[] = {1, k + 1, hm, hm};
  cv::Mat out(4, shape, CV_32F, cv::Scalar(0));
  for (int i = 0; i < k; ++i) {
    cv::Mat(hm, hm, CV_32F, out.ptr<float>(0, i)).at<float>(8 + (i / 8) * 4, 4 + (i % 8) * 3) = 0.9f;
  }
  cv::Mat(hm, hm, CV_32F, out.ptr<float>(0, k)).setTo(-5);  // no leg
  return out;
}

// The fake engine: the real codecs and worker pool; forward passes answered with the
// canned rows above, at once or when the test releases them.
class FakeEngine : public FrameEngine {
 public:
  FakeEngine()
      : detector_(Ok(DetectorCodec::Create({.input_size = 144}))),
        classifier_(Ok(SideClassifierCodec::Create({}))),
        keypointloc_(Ok(KeyPointLocCodec::Create({.input_size = 128}))),
        models_(std::make_shared<const core::pipeline::ShoeModelPoints>(Ok(core::shoe::LoadCanonicalKeypoints(
            VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json")))),
        pool_(2) {}

  bool Post(std::function<void()> task) override { return pool_.Post(std::move(task)); }
  const DetectorCodec& detector() const override { return detector_; }
  const SideClassifierCodec& classifier() const override { return classifier_; }
  const KeyPointLocCodec& keypointloc() const override { return keypointloc_; }
  void Detect(cv::Mat input, ForwardDone done) override { Call("detect", input, std::move(done), DetectorAnswer()); }
  void Classify(cv::Mat input, ForwardDone done) override {
    Call("classify", input, std::move(done), ClassifierAnswer());
  }
  void Keypoints(cv::Mat input, ForwardDone done) override {
    if (fail_keypoints_.exchange(false)) {
      Log("keypoints");
      return done(absl::InternalError("fake keypointloc failed"));
    }
    Call("keypoints", input, std::move(done), KeypointAnswer());
  }
  void Render(RenderJob job, RenderThread::Callback done) override {
    Log("render");
    EXPECT_EQ(job.frame_bgr.size(), cv::Size(kWidth, kHeight));
    cv::Mat out = job.frame_bgr.clone();
    cv::rectangle(out, {10, 10, 50, 50}, cv::Scalar(0, 0, 255), cv::FILLED);
    done(out);
  }
  std::shared_ptr<const core::pipeline::ShoeModelPoints> model_points() const override { return models_; }
  bool decode_crops_only() const override { return false; }

  // Forward passes are held from now until Release() (Hold(false) stops holding).
  void Hold(bool hold) {
    std::lock_guard<std::mutex> lock(mu_);
    hold_ = hold;
  }
  // Answers every held pass, in the order they came.
  void Release() {
    std::deque<std::function<void()>> held;
    {
      std::lock_guard<std::mutex> lock(mu_);
      held.swap(held_);
    }
    for (auto& answer : held) answer();
  }
  // Waits until `n` passes are held.
  void WaitHeld(size_t n) {
    std::unique_lock<std::mutex> lock(mu_);
    ASSERT_TRUE(cv_.wait_for(lock, 10s, [&] { return held_.size() >= n; })) << held_.size() << " held, not " << n;
  }
  void FailNextKeypoints() { fail_keypoints_ = true; }
  std::vector<std::string> calls() {
    std::lock_guard<std::mutex> lock(mu_);
    return calls_;
  }
  void ClearCalls() {
    std::lock_guard<std::mutex> lock(mu_);
    calls_.clear();
  }
  void StopWorkers() { pool_.Stop(); }

 private:
  void Log(const std::string& what) {
    std::lock_guard<std::mutex> lock(mu_);
    calls_.push_back(what);
  }
  void Call(const std::string& what, const cv::Mat& input, ForwardDone done, cv::Mat answer) {
    EXPECT_EQ(input.dims, 4) << what << ": a prepared row is 1 x 3 x S x S";
    std::function<void()> reply = [done = std::move(done), answer] { done(answer); };
    {
      std::lock_guard<std::mutex> lock(mu_);
      calls_.push_back(what);
      if (hold_) {
        held_.push_back(std::move(reply));
        cv_.notify_all();
        return;
      }
    }
    reply();
  }

  const DetectorCodec detector_;
  const SideClassifierCodec classifier_;
  const KeyPointLocCodec keypointloc_;
  const std::shared_ptr<const core::pipeline::ShoeModelPoints> models_;
  std::atomic<bool> fail_keypoints_{false};
  std::mutex mu_;
  std::condition_variable cv_;
  bool hold_ = false;
  std::deque<std::function<void()>> held_;
  std::vector<std::string> calls_;
  WorkerPool pool_;  // last: its tasks use the members above
};

std::string FrameJpeg() {
  cv::Mat frame(kHeight, kWidth, CV_8UC3, cv::Scalar(90, 120, 150));
  cv::ellipse(frame, {160, 120}, {60, 35}, 0, 0, 360, cv::Scalar(240, 240, 240), cv::FILLED);
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", frame, jpeg);
  return std::string(jpeg.begin(), jpeg.end());
}

SessionSetup Setup(bool rendered_frame) {
  SessionSetup s;
  s.intrinsics = Ok(core::geometry::Intrinsics::FromHorizontalFov(60, kWidth, kHeight));
  s.effective.mutable_outputs()->set_pose(true);
  s.effective.mutable_outputs()->set_keypoints(true);
  s.effective.mutable_outputs()->set_rendered_frame(rendered_frame);
  s.render_width = kWidth / 2;
  s.render_height = kHeight / 2;
  s.asset_id = "canonical";
  s.variant = "white";
  return s;
}

// One session: the real flow over the real processor over the fake engine; results
// collected as they are written.
class OneSession {
 public:
  explicit OneSession(FakeEngine* engine, bool rendered_frame = false)
      : metrics_(&registry_),
        processor_(std::make_shared<PipelineProcessor>(engine, &metrics_, Setup(rendered_frame), FrameLimits{})),
        flow_(std::make_shared<FrameFlow>(processor_, [this](v1::Result r) {
          std::lock_guard<std::mutex> lock(mu_);
          results_.push_back(std::move(r));
          cv_.notify_all();
          return false;  // written at once
        })) {}
  void Send(uint64_t sequence, std::string jpeg = FrameJpeg()) {
    v1::Frame f;
    f.set_sequence(sequence);
    f.set_jpeg(std::move(jpeg));
    flow_->OnFrame(std::move(f));
  }
  // Waits for `n` results in all and returns them.
  std::vector<v1::Result> WaitResults(size_t n) {
    std::unique_lock<std::mutex> lock(mu_);
    EXPECT_TRUE(cv_.wait_for(lock, 20s, [&] { return results_.size() >= n; }))
        << results_.size() << " results, not " << n;
    return results_;
  }
  // Whether the flow becomes idle (nothing in flight or queued) within 10 s.
  bool WaitIdle() {
    auto idle = std::make_shared<std::promise<void>>();
    flow_->NotifyWhenIdle([idle] { idle->set_value(); });
    return idle->get_future().wait_for(10s) == std::future_status::ready;
  }

 private:
  Metrics registry_;
  ServerMetrics metrics_;
  std::shared_ptr<PipelineProcessor> processor_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<v1::Result> results_;
  std::shared_ptr<FrameFlow> flow_;
};

TEST(PipelineProcessor, ANewShoeGoesThroughTheDetectorThenTheClassifierAndKeyPointLocTogether) {
  FakeEngine engine;
  OneSession session(&engine);
  engine.Hold(true);
  session.Send(1);
  engine.WaitHeld(1);
  EXPECT_EQ(engine.calls(), std::vector<std::string>{"detect"});
  engine.ClearCalls();
  engine.Release();
  // Round 2: the classifier's row and KeyPointLoc's two (an untracked shoe is cropped as a
  // left and as a right shoe) are all handed in before any of them is answered.
  engine.WaitHeld(3);
  std::vector<std::string> round2 = engine.calls();
  std::sort(round2.begin(), round2.end());
  EXPECT_EQ(round2, (std::vector<std::string>{"classify", "keypoints", "keypoints"}));
  engine.Hold(false);
  engine.Release();
  const v1::Result r = session.WaitResults(1).back();
  EXPECT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
  EXPECT_EQ(r.sequence(), 1u);
  ASSERT_EQ(r.shoes_size(), 1);
  EXPECT_EQ(r.shoes(0).keypoints_size(), 40);
  EXPECT_GT(r.timings().total_us(), 0u);

  // The next frame follows the track: no detector, one crop as the track's side.
  engine.ClearCalls();
  session.Send(2);
  EXPECT_EQ(session.WaitResults(2).back().status().code(), v1::FRAME_OK);
  std::vector<std::string> tracked = engine.calls();
  std::sort(tracked.begin(), tracked.end());
  EXPECT_EQ(tracked, (std::vector<std::string>{"classify", "keypoints"}));
}

TEST(PipelineProcessor, WhileAFrameIsInTheNetworksTheNewestFrameWinsAndDropsAreCounted) {
  FakeEngine engine;
  OneSession session(&engine);
  engine.Hold(true);
  session.Send(1);
  engine.WaitHeld(1);  // frame 1 waits in the detector
  for (uint64_t s = 2; s <= 5; ++s) session.Send(s);
  engine.Hold(false);
  engine.Release();
  const auto results = session.WaitResults(2);
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].sequence(), 1u);
  EXPECT_EQ(results[1].sequence(), 5u);  // 2, 3 and 4 were replaced while queued
  EXPECT_EQ(results[1].frames_received(), 5u);
  EXPECT_EQ(results[1].frames_dropped(), 3u);
  for (const auto& r : results) EXPECT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
  EXPECT_TRUE(session.WaitIdle());
}

TEST(PipelineProcessor, ACorruptFrameOrAFailedNetworkAnswersThatFrameAndTheNextIsServed) {
  FakeEngine engine;
  OneSession session(&engine);
  std::string corrupt = FrameJpeg();
  corrupt.resize(corrupt.size() / 2);  // truncated upload
  session.Send(1, corrupt);
  auto results = session.WaitResults(1);
  EXPECT_EQ(results[0].status().code(), v1::FRAME_DECODE_ERROR);
  EXPECT_NE(results[0].status().message().find("frame.jpeg"), std::string::npos) << results[0].status().message();
  EXPECT_TRUE(engine.calls().empty()) << "a frame that does not decode reaches no network";

  engine.FailNextKeypoints();
  session.Send(2);
  results = session.WaitResults(2);
  EXPECT_EQ(results[1].status().code(), v1::FRAME_INTERNAL_ERROR);
  EXPECT_NE(results[1].status().message().find("fake keypointloc failed"), std::string::npos)
      << results[1].status().message();
  EXPECT_EQ(results[1].shoes_size(), 0);

  session.Send(3);
  results = session.WaitResults(3);
  EXPECT_EQ(results[2].status().code(), v1::FRAME_OK) << results[2].status().message();
  EXPECT_EQ(results[2].shoes_size(), 1);
}

TEST(PipelineProcessor, AKioskFrameTakesTheRenderRoundAndComesBackAsAJpegOfTheRenderSize) {
  FakeEngine engine;
  OneSession session(&engine, /*rendered_frame=*/true);
  session.Send(1);
  const v1::Result r = session.WaitResults(1).back();
  ASSERT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
  EXPECT_EQ(engine.calls().back(), "render");
  const std::vector<uchar> bytes(r.rendered_jpeg().begin(), r.rendered_jpeg().end());
  const cv::Mat shown = cv::imdecode(bytes, cv::IMREAD_COLOR);
  ASSERT_FALSE(shown.empty());
  EXPECT_EQ(shown.size(), cv::Size(kWidth / 2, kHeight / 2));
  // The fake renderer's red square, at half size.
  const cv::Vec3b red = shown.at<cv::Vec3b>(15, 15);
  EXPECT_GT(red[2], 200);
  EXPECT_LT(red[0], 60);
}

TEST(PipelineProcessor, AFrameAfterTheEngineStoppedIsAnsweredNotLost) {
  FakeEngine engine;
  OneSession session(&engine);
  engine.StopWorkers();
  session.Send(1);
  const v1::Result r = session.WaitResults(1).back();
  EXPECT_EQ(r.status().code(), v1::FRAME_INTERNAL_ERROR);
  EXPECT_EQ(r.status().message(), "the server is stopping");
  EXPECT_TRUE(session.WaitIdle());
}

}  // namespace
}  // namespace vton::server
