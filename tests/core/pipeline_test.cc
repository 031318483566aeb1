// FramePipeline end to end with the smoke-trained ONNX models (plumbing, not accuracy):
// detection, then tracking from keypoints, batched networks, PnP, filters, timings.
#include "core/pipeline/frame_pipeline.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "core/dataset/dataset.h"

namespace vton::core::pipeline {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

class PipelineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Env("VTON_TEST_DATASET").empty()) GTEST_SKIP() << "run through ctest (needs the smoke-trained models)";
    options_.detector_model.path = Env("VTON_TEST_DETECTOR_ONNX");
    options_.classifier_model.path = Env("VTON_TEST_CLASSIFIER_ONNX");
    options_.keypointloc_model.path = Env("VTON_TEST_KEYPOINTLOC_ONNX");
    options_.detector.score_threshold = 0.0f;  // barely trained models: take every peak
    auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
    ASSERT_TRUE(kps.ok());
    keypoints_ = *kps;
    auto ds = dataset::LoadDataset(Env("VTON_TEST_DATASET"));
    ASSERT_TRUE(ds.ok());
    dataset_ = *ds;
  }
  FramePipelineOptions options_;
  shoe::CanonicalKeypoints keypoints_;
  dataset::Dataset dataset_;
};

TEST_F(PipelineTest, DetectsThenTracksFromKeypoints) {
  options_.session.track_min_confidence = 0.0;  // trust any track so the tracking path runs
  options_.session.track_max_size_change = 0;   // (the smoke models' keypoint boxes jump in size)
  options_.session.redetect_on_rejection = false;  // (... and their poses fail the rules)
  options_.session.detect_every = 3;
  auto p = FramePipeline::Create(options_, keypoints_);
  ASSERT_TRUE(p.ok()) << p.status();
  ShoeSession session = (*p)->NewSession();
  const auto& im = dataset_.images[0];
  const cv::Mat frame = cv::imread(dataset_.root + "/" + im.file, cv::IMREAD_COLOR);
  std::vector<bool> ran;
  for (int f = 0; f < 6; ++f) {
    auto r = (*p)->Process(frame, im.intrinsics, f / 30.0, &session);
    ASSERT_TRUE(r.ok()) << r.status();
    ran.push_back(r->detector_ran);
    ASSERT_LE(r->shoes.size(), 2u);
    for (const auto& s : r->shoes) {
      EXPECT_EQ(s.keypoints.size(), 40u);
      EXPECT_EQ(s.leg_mask.InFrame(frame.size()).size(), frame.size());
    }
    if (r->detector_ran) {
      EXPECT_GT(r->times.detect_us, 0);
    }
    if (!r->shoes.empty()) {
      EXPECT_GT(r->times.keypoints_us, 0);
    }
  }
  // Frame 0 detects, then tracking, with a forced detection every 3 frames.
  EXPECT_TRUE(ran[0]);
  EXPECT_FALSE(ran[1]);
  EXPECT_FALSE(ran[2]);
  EXPECT_TRUE(ran[4]);
}

TEST_F(PipelineTest, DetectionEveryFrameWhenTrackingIsOff) {
  options_.session.track_skips_detection = false;
  auto p = FramePipeline::Create(options_, keypoints_);
  ASSERT_TRUE(p.ok());
  ShoeSession session = (*p)->NewSession();
  const auto& im = dataset_.images[1];
  const cv::Mat frame = cv::imread(dataset_.root + "/" + im.file, cv::IMREAD_COLOR);
  for (int f = 0; f < 3; ++f) {
    auto r = (*p)->Process(frame, im.intrinsics, f / 30.0, &session);
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r->detector_ran);
  }
}

TEST_F(PipelineTest, BadFramesAreClearErrorsAndTheSessionGoesOn) {
  auto p = FramePipeline::Create(options_, keypoints_);
  ASSERT_TRUE(p.ok());
  ShoeSession session = (*p)->NewSession();
  const auto& im = dataset_.images[0];
  auto bad = (*p)->Process(cv::Mat(10, 10, CV_8UC3), im.intrinsics, 0, &session);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("expected 8-bit BGR"), std::string::npos);
  const cv::Mat frame = cv::imread(dataset_.root + "/" + im.file, cv::IMREAD_COLOR);
  EXPECT_TRUE((*p)->Process(frame, im.intrinsics, 1 / 30.0, &session).ok());
  FramePipelineOptions o = options_;
  o.session.max_shoes = 9;
  EXPECT_NE(FramePipeline::Create(o, keypoints_).status().message().find("max_shoes = 9"), std::string::npos);
}

// What a server does: several sessions' frames through the two rounds together (one
// detector batch for the sessions that need it, then one classifier batch and one
// KeyPointLoc batch with every session's crops). It must give each session exactly what
// the synchronous driver gives it alone.
TEST_F(PipelineTest, SessionsBatchedTogetherGetTheDriversResults) {
  options_.session.track_min_confidence = 0.0;  // the smoke models: let tracking run
  options_.session.track_max_size_change = 0;   // (their keypoint boxes jump in size from frame to frame)
  options_.session.detect_every = 4;
  auto driver = FramePipeline::Create(options_, keypoints_);
  ASSERT_TRUE(driver.ok()) << driver.status();
  auto det = inference::ShoeDetector::Create(options_.detector_model, options_.detector);
  auto cls = inference::SideClassifier::Create(options_.classifier_model, options_.classifier);
  auto kpl = inference::KeyPointLoc::Create(options_.keypointloc_model, options_.keypointloc);
  ASSERT_TRUE(det.ok() && cls.ok() && kpl.ok());
  constexpr int kSessions = 3, kFrames = 9;
  // Each session films its own image, drifting a few pixels a frame.
  std::vector<std::vector<cv::Mat>> frames(kSessions);
  std::vector<geometry::Intrinsics> ks;
  for (int s = 0; s < kSessions; ++s) {
    const auto& im = dataset_.images[s % dataset_.images.size()];
    const cv::Mat base = cv::imread(dataset_.root + "/" + im.file, cv::IMREAD_COLOR);
    ASSERT_FALSE(base.empty());
    ks.push_back(im.intrinsics);
    for (int f = 0; f < kFrames; ++f) {
      cv::Mat shifted;
      const cv::Matx23d t(1, 0, 2.0 * f * (s + 1), 0, 1, -1.5 * f);
      cv::warpAffine(base, shifted, cv::Mat(t), base.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      frames[s].push_back(shifted);
    }
  }
  std::vector<ShoeSession> alone, together;
  for (int s = 0; s < kSessions; ++s) {
    alone.push_back((*driver)->NewSession());
    together.push_back((*driver)->NewSession());
    ASSERT_TRUE(together.back().SetIntrinsics(ks[s]).ok());
  }
  int detector_batches = 0, shoes_compared = 0;
  for (int f = 0; f < kFrames; ++f) {
    // Round 1: one detector batch for the sessions that need it.
    std::vector<cv::Mat> det_frames;
    std::vector<int> det_session;
    for (int s = 0; s < kSessions; ++s) {
      if (together[s].NeedsDetection()) det_frames.push_back(frames[s][f]), det_session.push_back(s);
    }
    std::vector<std::optional<std::vector<inference::Detection>>> dets(kSessions);
    if (!det_frames.empty()) {
      auto d = (*det)->Run(det_frames);
      ASSERT_TRUE(d.ok()) << d.status();
      for (size_t j = 0; j < det_session.size(); ++j) dets[det_session[j]] = (*d)[j];
      ++detector_batches;
    }
    std::vector<FramePlan> plans;
    std::vector<inference::CropRow> cls_rows, kp_rows;
    for (int s = 0; s < kSessions; ++s) {
      auto plan = together[s].Plan(frames[s][f], dets[s] ? &*dets[s] : nullptr);
      ASSERT_TRUE(plan.ok()) << plan.status();
      cls_rows.insert(cls_rows.end(), plan->classifier_rows.begin(), plan->classifier_rows.end());
      kp_rows.insert(kp_rows.end(), plan->keypoint_rows.begin(), plan->keypoint_rows.end());
      plans.push_back(std::move(*plan));
    }
    // Round 2: one classifier batch and one KeyPointLoc batch for all sessions.
    auto sides = (*cls)->Run(cls_rows);
    auto kps = (*kpl)->Run(kp_rows);
    ASSERT_TRUE(sides.ok() && kps.ok());
    size_t c0 = 0, k0 = 0;
    for (int s = 0; s < kSessions; ++s) {
      const FramePlan& plan = plans[s];
      std::vector<inference::SidePrediction> my_sides(sides->begin() + c0, sides->begin() + c0 + plan.classifier_rows.size());
      std::vector<inference::ShoeKeypoints> my_kps(kps->begin() + k0, kps->begin() + k0 + plan.keypoint_rows.size());
      c0 += plan.classifier_rows.size(), k0 += plan.keypoint_rows.size();
      auto batched = together[s].Finish(plan, my_sides, std::move(my_kps), f / 30.0);
      auto reference = (*driver)->Process(frames[s][f], ks[s], f / 30.0, &alone[s]);
      ASSERT_TRUE(batched.ok() && reference.ok());
      EXPECT_EQ(batched->detector_ran, reference->detector_ran) << "session " << s << " frame " << f;
      ASSERT_EQ(batched->shoes.size(), reference->shoes.size()) << "session " << s << " frame " << f;
      for (size_t i = 0; i < reference->shoes.size(); ++i) {
        const PipelineShoe &a = batched->shoes[i], &b = reference->shoes[i];
        EXPECT_EQ(a.track_id, b.track_id);
        EXPECT_EQ(a.side.side, b.side.side);
        EXPECT_EQ(a.display, b.display);
        ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
        for (size_t j = 0; j < a.keypoints.size(); ++j) {
          EXPECT_NEAR((a.keypoints[j].px - b.keypoints[j].px).norm(), 0.0, 1e-3) << "keypoint " << j;
          EXPECT_NEAR(a.keypoints[j].confidence, b.keypoints[j].confidence, 1e-6) << "keypoint " << j;
        }
        ASSERT_EQ(a.cam_from_model.has_value(), b.cam_from_model.has_value());
        if (a.cam_from_model) {
          EXPECT_NEAR((a.cam_from_model->translation - b.cam_from_model->translation).norm(), 0.0, 1e-6);
        }
        EXPECT_EQ(cv::countNonZero(a.leg_mask.InFrame(frames[s][f].size()) != b.leg_mask.InFrame(frames[s][f].size())),
                  0);
        ++shoes_compared;
      }
    }
  }
  EXPECT_GT(shoes_compared, 0);
  EXPECT_LT(detector_batches, kFrames) << "tracking should have skipped the detector on some frames";
}

TEST(CombineSide, PoseEvidenceOverrulesAnUnsureClassifier) {
  using inference::SidePrediction;
  const SidePrediction unsure_left{shoe::Side::kLeft, 0.6f};
  // The right model reprojects at 2 px, the left one at 8 px: right wins.
  SidePrediction s = CombineSide(unsure_left, 8.0, 2.0, 3.0);
  EXPECT_EQ(s.side, shoe::Side::kRight);
  EXPECT_GT(s.confidence, 0.9f);
  // Equal fits leave the classifier's answer and confidence.
  s = CombineSide(unsure_left, 3.0, 3.0, 3.0);
  EXPECT_EQ(s.side, shoe::Side::kLeft);
  EXPECT_NEAR(s.confidence, 0.6f, 1e-4);
  // A failed fit counts as a poor one; the evidence is bounded, so a sure classifier
  // is not overruled by one bad frame's geometry alone.
  s = CombineSide(SidePrediction{shoe::Side::kLeft, 0.9999f}, std::nullopt, 0.5, 3.0);
  EXPECT_EQ(s.side, shoe::Side::kLeft);
  s = CombineSide(unsure_left, std::nullopt, 2.0, 3.0);
  EXPECT_EQ(s.side, shoe::Side::kRight);
}

TEST(DecideSides, TwoFeetSideBySideAreOneLeftAndOneRight) {
  using inference::SidePrediction;
  // Seen from above, toes up the image: model x -> camera -y, model y (up) -> camera -z,
  // so the wearer's right (model +z) is image right (+x).
  Eigen::Matrix3d r;
  r.col(0) = Eigen::Vector3d(0, -1, 0);
  r.col(1) = Eigen::Vector3d(0, 0, -1);
  r.col(2) = r.col(0).cross(r.col(1));
  const geometry::Intrinsics k{500, 500, 320, 240, 640, 480};
  auto at = [&](double x) { return std::optional<geometry::Rigid3d>(geometry::Rigid3d(Eigen::Quaterniond(r), {x, 0, 1})); };
  const SidePrediction unsure_left{shoe::Side::kLeft, 0.55f}, unsure_right{shoe::Side::kRight, 0.55f};
  // The shoe at image right is the right foot, whatever an unsure classifier said.
  auto d = DecideSides({unsure_right, unsure_right}, {at(-0.1), at(0.1)}, k, 2.0, 0.6);
  EXPECT_EQ(d[0].side, shoe::Side::kLeft);
  EXPECT_EQ(d[1].side, shoe::Side::kRight);
  EXPECT_GT(d[0].confidence, 0.85f);
  EXPECT_EQ(d[0].confidence, d[1].confidence);
  // Turned around (toes down the image), the feet swap.
  Eigen::Matrix3d turn = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  auto turned = [&](double x) { return std::optional<geometry::Rigid3d>(geometry::Rigid3d(Eigen::Quaterniond(turn * r), {x, 0, 1})); };
  d = DecideSides({unsure_left, unsure_left}, {turned(-0.1), turned(0.1)}, k, 2.0, 0.6);
  EXPECT_EQ(d[0].side, shoe::Side::kRight);
  EXPECT_EQ(d[1].side, shoe::Side::kLeft);
  // Sure classifiers outvote the prior (crossed feet); off, apart, or without a pose,
  // each shoe keeps its own decision.
  const SidePrediction sure_left{shoe::Side::kLeft, 0.999f}, sure_right{shoe::Side::kRight, 0.999f};
  d = DecideSides({sure_right, sure_left}, {at(-0.1), at(0.1)}, k, 2.0, 0.6);
  EXPECT_EQ(d[0].side, shoe::Side::kRight);
  EXPECT_EQ(d[1].side, shoe::Side::kLeft);
  for (const auto& x : {DecideSides({unsure_right, unsure_right}, {at(-0.1), at(0.1)}, k, 0.0, 0.6),
                        DecideSides({unsure_right, unsure_right}, {at(-0.5), at(0.5)}, k, 2.0, 0.6),
                        DecideSides({unsure_right, unsure_right}, {std::nullopt, at(0.1)}, k, 2.0, 0.6)}) {
    EXPECT_EQ(x[0].side, shoe::Side::kRight);
    EXPECT_EQ(x[1].side, shoe::Side::kRight);
    EXPECT_NEAR(x[0].confidence, 0.55f, 1e-6);
  }
}

}  // namespace
}  // namespace vton::core::pipeline
