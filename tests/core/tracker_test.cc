#include "core/temporal/tracker.h"

#include <gtest/gtest.h>

#include <random>

namespace vton::core::temporal {
namespace {

ShoeObservation Obs(float x, float y, shoe::Side side) {
  ShoeObservation o;
  o.box_px = {x, y, 100, 60};
  o.side_raw = side;
  o.keypoints = {{{x + 10, y + 10}, 1.0}, {{x + 50, y + 30}, 0.9}};
  o.cam_from_model = geometry::Rigid3d(Eigen::Quaterniond::Identity(), {x / 1000.0, 0, 1});
  return o;
}

TEST(Tracker, KeepsIdsAcrossFramesForTwoShoes) {
  ShoeTracker tracker;
  std::vector<TrackedShoe> out;
  for (int f = 0; f < 20; ++f) {
    const float dx = 3.0f * f;
    // Order of observations swaps every frame: matching is by IoU, not by order.
    std::vector<ShoeObservation> obs = {Obs(100 + dx, 300, shoe::Side::kLeft),
                                        Obs(400 - dx, 300, shoe::Side::kRight)};
    if (f % 2) std::swap(obs[0], obs[1]);
    out = tracker.Update(obs, f / 30.0);
    ASSERT_EQ(out.size(), 2u);
  }
  EXPECT_EQ(out[0].track_id, 1u);
  EXPECT_EQ(out[1].track_id, 2u);
  EXPECT_EQ(out[0].side.side, shoe::Side::kLeft);
  EXPECT_EQ(out[1].side.side, shoe::Side::kRight);
  EXPECT_TRUE(out[0].observed && out[1].observed);
  EXPECT_EQ(out[0].age, 20);
  ASSERT_EQ(out[0].keypoints.size(), 2u);
  EXPECT_EQ(out[0].keypoints[1].confidence, 0.9);  // the confidences ride along with their points
  ASSERT_TRUE(out[0].cam_from_model.has_value());
}

TEST(Tracker, CoastsThenRetiresAndCreatesNewTracks) {
  TrackerOptions o;
  o.max_missed = 3;
  ShoeTracker tracker(o);
  tracker.Update({Obs(100, 100, shoe::Side::kLeft)}, 0.0);
  for (int f = 1; f <= 3; ++f) {
    auto out = tracker.Update({}, f / 30.0);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_FALSE(out[0].observed);
    EXPECT_EQ(out[0].missed, f);
  }
  EXPECT_TRUE(tracker.Update({}, 4 / 30.0).empty());  // retired after 3 missed frames
  auto out = tracker.Update({Obs(100, 100, shoe::Side::kLeft)}, 5 / 30.0);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].track_id, 2u);  // a new track, new id
}

TEST(Tracker, FarAwayObservationStartsANewTrack) {
  ShoeTracker tracker;
  tracker.Update({Obs(100, 100, shoe::Side::kLeft)}, 0.0);
  auto out = tracker.Update({Obs(500, 100, shoe::Side::kLeft)}, 1 / 30.0);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].track_id, 2u);  // observed first
  EXPECT_FALSE(out[1].observed);
}

TEST(Tracker, MaxTracksAndValidation) {
  TrackerOptions o;
  o.max_tracks = 2;
  ShoeTracker tracker(o);
  auto out = tracker.Update({Obs(0, 0, shoe::Side::kLeft), Obs(200, 0, shoe::Side::kLeft),
                             Obs(400, 0, shoe::Side::kLeft)},
                            0.0);
  EXPECT_EQ(out.size(), 2u);
  o.match_iou = 0;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_NE(o.Validate().message().find("match_iou"), std::string::npos);
}

TEST(Tracker, SmoothingReducesJitterOfStillShoe) {
  TrackerOptions no_smoothing;
  no_smoothing.smoothing = false;
  ShoeTracker smooth, raw(no_smoothing);
  std::mt19937 rng(9);
  std::normal_distribution<float> n(0, 3);
  double jitter_smooth = 0, jitter_raw = 0;
  float prev_s = 0, prev_r = 0;
  for (int f = 0; f < 90; ++f) {
    ShoeObservation o = Obs(200 + n(rng), 200 + n(rng), shoe::Side::kLeft);
    const float xs = smooth.Update({o}, f / 30.0)[0].box_px.x;
    const float xr = raw.Update({o}, f / 30.0)[0].box_px.x;
    if (f > 10) {
      jitter_smooth += std::abs(xs - prev_s);
      jitter_raw += std::abs(xr - prev_r);
    }
    prev_s = xs;
    prev_r = xr;
  }
  EXPECT_LT(jitter_smooth, 0.7 * jitter_raw);
}

}  // namespace
}  // namespace vton::core::temporal
