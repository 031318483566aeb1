// The plausibility rules (core/pipeline/plausibility.h): each rule on synthesized poses,
// and the pipeline on real photos (assets/real/ccp_eval) with the shipped models, where
// without the rules implausible poses reach the screen and with them none does.
#include "core/pipeline/plausibility.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "core/dataset/dataset.h"
#include "core/pipeline/frame_pipeline.h"
#include "core/pipeline/shoe_session.h"
#include "core/shoe/canonical_keypoints.h"

namespace vton::core::pipeline {
namespace {

class PlausibilityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
    ASSERT_TRUE(kps.ok()) << kps.status();
    model_ = kps->PositionsFor(shoe::Side::kRight);
    models_ = std::make_shared<const ShoeModelPoints>(*kps);
    auto k = geometry::Intrinsics::FromHorizontalFov(60, 640, 480);
    ASSERT_TRUE(k.ok());
    k_ = *k;
  }
  // A shoe seen side-on from above at `depth_m`, and the box of its projection.
  geometry::Rigid3d PoseAt(double depth_m) const {
    const Eigen::Matrix3d r = Eigen::AngleAxisd(-1.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
    return geometry::Rigid3d::FromRotationMatrix(r, Eigen::Vector3d(0.02, 0.05, depth_m));
  }
  geometry::Box2f BoxOf(const geometry::Rigid3d& cam_from_model) const {
    float x0 = 1e9f, y0 = 1e9f, x1 = -1e9f, y1 = -1e9f;
    for (const auto& p : model_) {
      const Eigen::Vector2d u = geometry::Project(k_, cam_from_model * p);
      x0 = std::min<float>(x0, u.x()), y0 = std::min<float>(y0, u.y());
      x1 = std::max<float>(x1, u.x()), y1 = std::max<float>(y1, u.y());
    }
    return {x0, y0, x1 - x0, y1 - y0};
  }
  // KeyPointLoc's output for a right shoe at cam_from_model: its 40 keypoints projected,
  // each with confidence 0.9.
  inference::ShoeKeypoints KeypointsAt(const geometry::Rigid3d& cam_from_model) const {
    inference::ShoeKeypoints kp;
    for (const auto& p : models_->right) kp.keypoints.push_back({geometry::Project(k_, cam_from_model * p), 0.9});
    return kp;
  }
  // Round 2 of a planned frame: the classifier says "right, 0.9" on every row and
  // KeyPointLoc answers `kp` for every crop.
  static absl::StatusOr<FrameResult> FinishAs(ShoeSession& session, const FramePlan& plan,
                                              const inference::ShoeKeypoints& kp, double time_s) {
    std::vector<inference::SidePrediction> sides(plan.classifier_rows.size(), {shoe::Side::kRight, 0.9f});
    std::vector<inference::ShoeKeypoints> keypoints(plan.keypoint_rows.size(), kp);
    return session.Finish(plan, sides, keypoints, time_s);
  }
  // A whole frame: planned on `detections` (nullptr: tracking), then finished as FinishAs.
  static absl::StatusOr<FrameResult> PlanAndFinish(ShoeSession& session, const cv::Mat& frame,
                                                   const std::vector<inference::Detection>* detections,
                                                   const inference::ShoeKeypoints& kp, double time_s) {
    auto plan = session.Plan(frame, detections);
    if (!plan.ok()) return plan.status();
    return FinishAs(session, *plan, kp, time_s);
  }
  PoseEvidence Evidence(const geometry::Box2f& box, double rms = 2.0, double conf = 0.8) const {
    return {box, std::vector<double>(40, conf), rms};
  }
  std::vector<Eigen::Vector3d> model_;
  std::shared_ptr<const ShoeModelPoints> models_;
  geometry::Intrinsics k_;
  PlausibilityOptions o_;
};

TEST_F(PlausibilityTest, AFairPoseAtEveryUsualDepthPasses) {
  for (double z : {0.3, 0.6, 1.0, 1.5, 2.5}) {
    const auto pose = PoseAt(z);
    const auto v = CheckPose(pose, Evidence(BoxOf(pose)), model_, k_, o_);
    EXPECT_TRUE(v.ok()) << "depth " << z << ": " << PoseRejectionName(v.rejection) << " " << v.detail;
  }
}

// Two tracks on one shoe (two boxes on it, as when two tracks drift together): only the
// more confident is carried to the next frame, so one sneaker is drawn there and the
// detector looks for the other shoe; with the suppression off (IoU 1) both are carried.
TEST_F(PlausibilityTest, TwoTracksOnOneShoeAreNotCarriedOn) {
  const auto pose = PoseAt(0.7);
  const geometry::Box2f box = BoxOf(pose);
  const inference::ShoeKeypoints kp = KeypointsAt(pose);
  const cv::Mat frame(k_.height, k_.width, CV_8UC3, cv::Scalar::all(90));
  for (float iou_off : {0.5f, 1.0f}) {
    SessionPolicy policy;
    policy.track_duplicate_iou = iou_off;
    ShoeSession session(policy, models_);
    ASSERT_TRUE(session.SetIntrinsics(k_).ok());
    const geometry::Box2f shifted{box.x + 3, box.y + 2, box.width, box.height};
    const std::vector<inference::Detection> dets{{box, 0.9f}, {shifted, 0.8f}};
    auto plan = session.Plan(frame, &dets);
    ASSERT_TRUE(plan.ok()) << plan.status();
    ASSERT_EQ(plan->rois.size(), 2u);
    auto r = FinishAs(session, *plan, kp, 0.0);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_FALSE(session.NeedsDetection());
    auto next = session.Plan(frame, nullptr);
    ASSERT_TRUE(next.ok()) << next.status();
    EXPECT_EQ(next->rois.size(), iou_off < 1 ? 1u : 2u) << "track_duplicate_iou " << iou_off;
  }
  SessionPolicy bad;
  bad.track_duplicate_iou = 0;
  EXPECT_NE(bad.Validate().message().find("track_duplicate_iou"), std::string::npos);
}

// A shown track's next ROI is its model's box at the drawn pose (roi_from_pose): three
// confident stray keypoints up the leg (a crop that has begun to drift) stretch the
// keypoints' box upwards, but PnP (RANSAC, Huber) leaves them out, so the model's box stays
// on the shoe. With the option off the ROI is the stretched keypoints' box.
TEST_F(PlausibilityTest, AShownTracksNextRoiIsItsModelNotItsStrayKeypoints) {
  const auto pose = PoseAt(0.8);
  const geometry::Box2f box = BoxOf(pose);
  const cv::Mat frame(k_.height, k_.width, CV_8UC3, cv::Scalar::all(90));
  inference::ShoeKeypoints stray = KeypointsAt(pose);
  for (int j : {3, 17, 29}) stray.keypoints[j].px.y() -= 2.5 * box.height;
  for (bool from_pose : {true, false}) {
    SCOPED_TRACE(testing::Message() << "roi_from_pose " << from_pose);
    SessionPolicy policy;
    policy.max_shoes = 1;
    policy.roi_from_pose = from_pose;
    ShoeSession session(policy, models_);
    ASSERT_TRUE(session.SetIntrinsics(k_).ok());
    const std::vector<inference::Detection> dets{{box, 0.9f}};
    auto r = PlanAndFinish(session, frame, &dets, stray, 0.0);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->shoes.size(), 1u);
    ASSERT_EQ(r->shoes[0].display, PoseDisplay::kShown) << r->shoes[0].rejection_detail;
    ASSERT_FALSE(session.NeedsDetection());
    auto next = session.Plan(frame, nullptr);
    ASSERT_TRUE(next.ok()) << next.status();
    ASSERT_EQ(next->rois.size(), 1u);
    const geometry::Box2f roi = next->rois[0].box_px;
    if (from_pose) {
      EXPECT_GT(geometry::IoU(roi, box), 0.9f) << "the model's box at the pose is the shoe's";
    } else {
      EXPECT_LT(roi.y, box.y - box.height) << "the keypoints' box reaches the stray points up the leg";
      EXPECT_LT(geometry::IoU(roi, box), 0.5f);
    }
  }
}

// A close shoe (a box of ~300 px) whose keypoints are all 8 px off in x and y: KeyPointLoc's
// error grows with the crop. PnP's fixed 6 px threshold then refuses the track's prior
// and finds no consensus; scaled with the box (pnp_threshold_box_fraction) it takes the
// prior, with no RANSAC. Either way the rules judge by the 6 px measure, so the verdict
// does not change with the search.
TEST_F(PlausibilityTest, ACloseShoesTrackedPriorIsTakenWhenPnpsThresholdScalesWithItsBox) {
  const auto pose = PoseAt(0.35);
  const geometry::Box2f box = BoxOf(pose);
  ASSERT_GT(std::max(box.width, box.height), 250.f);
  const cv::Mat frame(k_.height, k_.width, CV_8UC3, cv::Scalar::all(90));
  inference::ShoeKeypoints noisy = KeypointsAt(pose);
  for (size_t j = 0; j < noisy.keypoints.size(); ++j) {
    noisy.keypoints[j].px += Eigen::Vector2d(j % 2 ? 8 : -8, (j / 2) % 2 ? 8 : -8);
  }
  std::map<double, PoseDisplay> shown;
  for (double fraction : {0.0, 0.06}) {
    SCOPED_TRACE(testing::Message() << "pnp_threshold_box_fraction " << fraction);
    SessionPolicy policy;
    policy.max_shoes = 1;
    policy.pnp_threshold_box_fraction = fraction;
    ShoeSession session(policy, models_);
    ASSERT_TRUE(session.SetIntrinsics(k_).ok());
    const std::vector<inference::Detection> dets{{box, 0.9f}};
    auto first = PlanAndFinish(session, frame, &dets, noisy, 0.0);
    ASSERT_TRUE(first.ok()) << first.status();
    ASSERT_FALSE(session.NeedsDetection());
    auto second = PlanAndFinish(session, frame, nullptr, noisy, 1 / 30.0);
    ASSERT_TRUE(second.ok()) << second.status();
    ASSERT_EQ(second->pnp.solves, 1);
    EXPECT_EQ(second->pnp.from_prior, fraction > 0 ? 1 : 0);
    if (fraction == 0) {
      EXPECT_GT(second->pnp.ransac_iterations, 0);
    }
    shown[fraction] = second->shoes[0].display;
  }
  EXPECT_EQ(shown[0.0], shown[0.06]) << "the rules' verdict does not depend on the search";
}

// Keypoints that collapse onto part of a shoe (or spread beyond it) give a box much smaller
// (larger) than the keypoint box of the frame the track was detected on: that track is not
// carried on, the detector runs on the next frame, and the detection on that shoe keeps
// the track's side; the other shoe's track goes on. With the rule off (0) both are carried.
TEST_F(PlausibilityTest, ATrackResizedFarFromItsDetectionIsRedetected) {
  const auto pose = PoseAt(1.4);  // small enough for two shoes side by side in the frame
  const geometry::Box2f box = BoxOf(pose);
  const cv::Mat frame(k_.height, k_.width, CV_8UC3, cv::Scalar::all(90));
  auto shoe_at = [&](double dx, double scale) {  // the shoe's keypoints moved dx px, scaled about keypoint 0
    inference::ShoeKeypoints kp = KeypointsAt(pose);
    const Eigen::Vector2d anchor = kp.keypoints[0].px;
    for (auto& k : kp.keypoints) k.px = anchor + (k.px - anchor) * scale + Eigen::Vector2d(dx, 0);
    return kp;
  };
  const float gap = 1.3f * box.width;  // the second shoe, to the right of the first
  const geometry::Box2f box2{box.x + gap, box.y, box.width, box.height};
  for (double rule : {1.5, 0.0}) {
    for (double scale : {1.0 / 3.0, 2.0, 1.0}) {
      SCOPED_TRACE(testing::Message() << "rule " << rule << ", second shoe's keypoints x " << scale);
      SessionPolicy policy;
      policy.track_max_size_change = rule;
      policy.redetect_on_rejection = false;  // this rule alone (shrunk keypoints fail the plausibility rules too)
      ShoeSession session(policy, models_);
      ASSERT_TRUE(session.SetIntrinsics(k_).ok());
      // Frame 0: both shoes detected, their keypoints as large as the shoes.
      const std::vector<inference::Detection> dets{{box, 0.9f}, {box2, 0.9f}};
      auto plan = session.Plan(frame, &dets);
      ASSERT_TRUE(plan.ok()) << plan.status();
      ASSERT_EQ(plan->rois.size(), 2u);
      auto finish = [&](const FramePlan& p, double second_scale, double t) {
        std::vector<inference::SidePrediction> sides(p.classifier_rows.size(), {shoe::Side::kRight, 0.9f});
        std::vector<inference::ShoeKeypoints> keypoints;
        for (const auto& row : p.keypoint_rows) {
          keypoints.push_back(row.box_px.x < box.x + 0.75f * gap ? shoe_at(0, 1) : shoe_at(gap, second_scale));
        }
        return session.Finish(p, sides, keypoints, t);
      };
      ASSERT_TRUE(finish(*plan, 1.0, 0.0).ok());
      ASSERT_FALSE(session.NeedsDetection());
      // Frame 1, tracked: the second shoe's keypoints shrink to a third, grow 2x, or stay.
      auto tracked = session.Plan(frame, nullptr);
      ASSERT_TRUE(tracked.ok()) << tracked.status();
      ASSERT_EQ(tracked->rois.size(), 2u);
      ASSERT_LE(tracked->rois[1].box_px.x + tracked->rois[1].box_px.width, k_.width) << "both shoes in the frame";
      ASSERT_TRUE(finish(*tracked, scale, 1 / 30.0).ok());
      const bool dropped = rule > 0 && scale != 1.0;
      // Two shoes were tracked; with one dropped the rule alone asks for the detector.
      EXPECT_EQ(session.NeedsDetection(), dropped);
      if (!dropped) continue;
      // Frame 2: the detector finds both again; the dropped track's side carries over.
      auto again = session.Plan(frame, &dets);
      ASSERT_TRUE(again.ok()) << again.status();
      ASSERT_EQ(again->rois.size(), 2u);
      for (const Roi& r : again->rois) EXPECT_TRUE(r.side.has_value()) << "a detection on a tracked shoe keeps its side";
      ASSERT_TRUE(finish(*again, 1.0, 2 / 30.0).ok());
      EXPECT_FALSE(session.NeedsDetection()) << "the detection answered the rule";
    }
  }
  SessionPolicy bad;
  bad.track_max_size_change = 0.8;
  EXPECT_NE(bad.Validate().message().find("track_max_size_change = 0.8"), std::string::npos) << bad.Validate();
}

// A tracked box that left its shoe (issue 27: a box that rode up onto the sock): the
// keypoints found there no longer fit a rigid shoe, the pose fails the rules, and the
// next frame runs the detector, whose detection on that shoe keeps the track's side. With
// redetect_on_rejection off the track is carried on, its pose held or hidden.
TEST_F(PlausibilityTest, ATrackWhosePoseFailsTheRulesIsRedetected) {
  const auto pose = PoseAt(0.8);
  const geometry::Box2f box = BoxOf(pose);
  const cv::Mat frame(k_.height, k_.width, CV_8UC3, cv::Scalar::all(90));
  auto keypoints = [&](bool scrambled) {  // the shoe's keypoints, or the same points shuffled
    inference::ShoeKeypoints kp = KeypointsAt(pose);
    if (scrambled) std::reverse(kp.keypoints.begin(), kp.keypoints.end());
    return kp;
  };
  for (bool rule : {true, false}) {
    SCOPED_TRACE(testing::Message() << "redetect_on_rejection " << rule);
    SessionPolicy policy;
    policy.max_shoes = 1;
    policy.redetect_on_rejection = rule;
    ShoeSession session(policy, models_);
    ASSERT_TRUE(session.SetIntrinsics(k_).ok());
    auto finish = [&](const FramePlan& p, bool scrambled, double t) { return FinishAs(session, p, keypoints(scrambled), t); };
    const std::vector<inference::Detection> dets{{box, 0.9f}};
    auto first = PlanAndFinish(session, frame, &dets, keypoints(false), 0.0);
    ASSERT_TRUE(first.ok()) << first.status();
    ASSERT_EQ(first->shoes.size(), 1u);
    ASSERT_EQ(first->shoes[0].display, PoseDisplay::kShown) << first->shoes[0].rejection_detail;
    ASSERT_FALSE(session.NeedsDetection());
    // Frame 1, tracked: keypoints that fit no rigid shoe (the same box, points shuffled).
    auto tracked = session.Plan(frame, nullptr);
    ASSERT_TRUE(tracked.ok()) << tracked.status();
    ASSERT_EQ(tracked->rois.size(), 1u);
    auto bad = finish(*tracked, true, 1 / 30.0);
    ASSERT_TRUE(bad.ok()) << bad.status();
    ASSERT_EQ(bad->shoes.size(), 1u);
    EXPECT_NE(bad->shoes[0].display, PoseDisplay::kShown);
    EXPECT_EQ(session.NeedsDetection(), rule);
    if (!rule) continue;
    // Frame 2: the detector finds the shoe again; the detection keeps the track's side.
    auto again = session.Plan(frame, &dets);
    ASSERT_TRUE(again.ok()) << again.status();
    ASSERT_EQ(again->rois.size(), 1u);
    EXPECT_TRUE(again->rois[0].side.has_value()) << "a detection on a tracked shoe keeps its side";
    auto good = finish(*again, false, 2 / 30.0);
    ASSERT_TRUE(good.ok()) << good.status();
    EXPECT_EQ(good->shoes[0].display, PoseDisplay::kShown);
    EXPECT_FALSE(session.NeedsDetection()) << "the detection answered the rule";
  }
  SessionPolicy bad;
  bad.track_max_leg_share = 0;
  EXPECT_NE(bad.Validate().message().find("track_max_leg_share = 0"), std::string::npos) << bad.Validate();
}

TEST_F(PlausibilityTest, EachRuleRejectsWhatItShould) {
  const auto pose = PoseAt(0.8);
  const auto box = BoxOf(pose);
  // A pose 10 cm from the lens (the "shoe larger than the picture" failure).
  EXPECT_EQ(CheckPose(PoseAt(0.1), Evidence(box), model_, k_, o_).rejection, PoseRejection::kTooClose);
  EXPECT_EQ(CheckPose(PoseAt(6.0), Evidence(box), model_, k_, o_).rejection, PoseRejection::kTooFar);
  // The right depth for a box 4x larger is the wrong one for this box.
  EXPECT_EQ(CheckPose(PoseAt(3.2), Evidence(box), model_, k_, o_).rejection, PoseRejection::kDepthMismatch);
  // A nearer pose than the box allows: drawn larger than 1.5x the box.
  const auto near = PoseAt(0.45);
  const auto v = CheckPose(near, Evidence(box), model_, k_, o_);
  EXPECT_EQ(v.rejection, PoseRejection::kTooLarge) << PoseRejectionName(v.rejection) << " " << v.detail;
  EXPECT_EQ(CheckPose(pose, Evidence(box, 40.0), model_, k_, o_).rejection, PoseRejection::kReprojection);
  // The right size, beside its box (a false box next to a shoe, a shoe standing up in it).
  const geometry::Box2f beside{box.x + 1.2f * box.width, box.y, box.width, box.height};
  const auto misplaced = CheckPose(pose, Evidence(beside), model_, k_, o_);
  EXPECT_EQ(misplaced.rejection, PoseRejection::kMisplaced) << PoseRejectionName(misplaced.rejection) << " " << misplaced.detail;
  EXPECT_NE(misplaced.detail.find("IoU 0.00 < 0.40"), std::string::npos) << misplaced.detail;
  PlausibilityOptions off = o_;
  off.min_render_box_iou = 0;
  EXPECT_TRUE(CheckPose(pose, Evidence(beside), model_, k_, off).ok());
  EXPECT_EQ(CheckPose(pose, Evidence(box, 2.0, 0.1), model_, k_, o_).rejection, PoseRejection::kTooFewKeypoints);
  EXPECT_FALSE(CheckPose(pose, Evidence(box, std::nan("")), model_, k_, o_).ok());
}

TEST_F(PlausibilityTest, ABoxCutByTheBorderOnlyBoundsDepthFromAbove) {
  const auto pose = PoseAt(0.5);
  geometry::Box2f box = BoxOf(pose);
  // Cut to its left third at the frame's left edge: the box says "far", the pose is near.
  box = {0.0f, box.y, box.width / 3, box.height};
  EXPECT_NE(CheckPoseGeometry(pose, box, model_, k_, o_).rejection, PoseRejection::kDepthMismatch);
}

TEST_F(PlausibilityTest, OptionsAreValidated) {
  EXPECT_TRUE(o_.Validate().ok());
  PlausibilityOptions bad = o_;
  bad.min_depth_m = 5;
  EXPECT_FALSE(bad.Validate().ok());
  bad = o_;
  bad.max_render_to_box = 0.5;
  EXPECT_NE(bad.Validate().message().find("max_render_to_box"), std::string::npos);
  bad = o_;
  bad.min_render_box_iou = 1.5;
  EXPECT_NE(bad.Validate().message().find("min_render_box_iou = 1.5"), std::string::npos) << bad.Validate();
}

// Real photos that used to fail: CCP street photos framed as phone views of feet. With
// the shipped models and the rules off, some poses shown break the rules (a shoe metres
// away or centimetres from the lens, drawn far larger than its box); with the rules on,
// every pose shown or held passes them and the rest are hidden with a reason.
class RealFramesTest : public PlausibilityTest {
 protected:
  struct Count {
    int shoes = 0, shown = 0, held = 0, hidden = 0, shown_breaking_rules = 0;
  };
  Count Run(bool rules) {
    FramePipelineOptions po;
    po.detector_model.path = VTON_SOURCE_DIR "/assets/models/detector.onnx";
    po.classifier_model.path = VTON_SOURCE_DIR "/assets/models/classifier.onnx";
    po.keypointloc_model.path = VTON_SOURCE_DIR "/assets/models/keypointloc.onnx";
    po.session.plausibility.enabled = rules;
    auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
    auto p = FramePipeline::Create(po, *kps);
    EXPECT_TRUE(p.ok()) << p.status();
    auto ds = dataset::LoadDataset(VTON_SOURCE_DIR "/assets/real/ccp_eval/index.json");
    EXPECT_TRUE(ds.ok()) << ds.status();
    Count c;
    if (!p.ok() || !ds.ok()) return c;
    const PlausibilityOptions rules_on;
    for (size_t i = 0; i < ds->images.size(); i += 2) {  // every other photo: ~100
      const auto& im = ds->images[i];
      const cv::Mat frame = cv::imread(ds->root + "/" + im.file, cv::IMREAD_COLOR);
      ShoeSession session = (*p)->NewSession();
      auto r = (*p)->Process(frame, im.intrinsics, 0.0, &session);
      EXPECT_TRUE(r.ok()) << im.file << ": " << r.status();
      if (!r.ok()) continue;
      for (const auto& s : r->shoes) {
        ++c.shoes;
        if (s.display == PoseDisplay::kHidden) {
          ++c.hidden;
          EXPECT_FALSE(s.cam_from_model.has_value()) << im.file;
          EXPECT_NE(s.rejection, PoseRejection::kNone) << im.file;
          continue;
        }
        (s.display == PoseDisplay::kShown ? c.shown : c.held)++;
        EXPECT_TRUE(s.cam_from_model.has_value()) << im.file;
        if (!s.cam_from_model) continue;
        const auto& model = (*p)->ModelPoints(s.side.side);
        const bool ok = s.display == PoseDisplay::kShown
                            ? CheckPose(*s.cam_from_model, {s.box_px, geometry::Confidences(s.keypoints), s.reprojection_error_px},
                                        model, im.intrinsics, rules_on)
                                  .ok()
                            : CheckPoseGeometry(*s.cam_from_model, s.box_px, model, im.intrinsics, rules_on).ok();
        c.shown_breaking_rules += !ok;
      }
    }
    return c;
  }
};

TEST_F(RealFramesTest, NoImplausiblePoseReachesTheScreen) {
  const Count off = Run(false);
  const Count on = Run(true);
  // The same frames, the same shoes.
  EXPECT_EQ(off.shoes, on.shoes);
  ASSERT_GT(on.shoes, 100);
  // Without the rules, real frames do put implausible poses on screen (what users saw).
  EXPECT_GT(off.shown_breaking_rules, 10) << "the rules would not be tested by these frames";
  // With them, none, and the others are still drawn.
  EXPECT_EQ(on.shown_breaking_rules, 0);
  EXPECT_GT(on.shown, on.shoes / 4);
  EXPECT_EQ(on.shown + on.held + on.hidden, on.shoes);
  std::printf("real frames: %d shoes; rules off: %d of %d shown poses break them; rules on: %d shown, %d hidden\n",
              on.shoes, off.shown_breaking_rules, off.shown, on.shown, on.hidden);
}

}  // namespace
}  // namespace vton::core::pipeline
