#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/geometry/rigid3.h"
#include "core/temporal/box_smoother.h"
#include "core/temporal/one_euro.h"
#include "core/temporal/side_filter.h"

namespace vton::core::temporal {
namespace {

using geometry::Box2f;
using shoe::Side;

TEST(BoxSmoother, HandComputedEq1) {
  BoxSmoother s({/*window=*/8});
  // One box: itself.
  Box2f out = s.Update({10, 20, 30, 40});
  EXPECT_FLOAT_EQ(out.x, 10);
  // Two boxes, x = 10 then 20: (10 e^-1 + 20 e^0) / (e^-1 + 1) = 17.310586.
  out = s.Update({20, 20, 30, 40});
  EXPECT_NEAR(out.x, (10 * std::exp(-1.0) + 20) / (std::exp(-1.0) + 1), 1e-4);
  EXPECT_NEAR(out.x, 17.310586, 1e-4);
  EXPECT_FLOAT_EQ(out.width, 30);
  // Three boxes 10, 20, 40: (10 e^-2 + 20 e^-1 + 40) / (e^-2 + e^-1 + 1) = 32.4045...
  out = s.Update({40, 20, 30, 40});
  EXPECT_NEAR(out.x, 32.4045, 1e-3);
}

TEST(BoxSmoother, WindowOfTKeepsOnlyTheLastTBoxes) {
  BoxSmoother s({/*window=*/8});
  for (int i = 0; i < 8; ++i) s.Update({1000, 0, 10, 10});  // pushed out below
  Box2f out;
  for (int i = 0; i < 8; ++i) out = s.Update({static_cast<float>(i), 0, 10, 10});
  // x_i = i for i = 0..7, weight e^{-(7 - i)}.
  double num = 0, den = 0;
  for (int i = 0; i < 8; ++i) {
    num += i * std::exp(-(7 - i));
    den += std::exp(-(7 - i));
  }
  EXPECT_NEAR(out.x, num / den, 1e-4);
  EXPECT_NEAR(out.x, 6.4207, 1e-3);
  EXPECT_EQ(s.size(), 8);
}

TEST(BoxSmoother, OptionsValidate) {
  EXPECT_FALSE(BoxSmootherOptions{0}.Validate().ok());
  EXPECT_TRUE(BoxSmootherOptions{8}.Validate().ok());
}

// A sequence whose true side changes a few times, with 10 % random flips of the raw
// classifier output: the emitted side changes only when (shortly after) the true side does.
TEST(SideFilter, IgnoresTenPercentFlipsAndFollowsRealChanges) {
  std::mt19937 rng(2024);
  std::bernoulli_distribution flip(0.10);
  const int n = 3000;
  std::vector<Side> truth(n);
  for (int i = 0; i < n; ++i) truth[i] = (i / 600) % 2 ? Side::kRight : Side::kLeft;
  SideFilterOptions o;  // window 12, threshold 5
  SideFilter f(o);
  int emitted_changes = 0, raw_changes = 0;
  Side prev_emitted = Side::kLeft, prev_raw = Side::kLeft;
  int last_true_change = 0;
  for (int i = 0; i < n; ++i) {
    if (i > 0 && truth[i] != truth[i - 1]) last_true_change = i;
    const Side raw = flip(rng) ? (truth[i] == Side::kLeft ? Side::kRight : Side::kLeft) : truth[i];
    const SideEstimate e = f.Update(raw);
    if (i >= 30) {
      EXPECT_TRUE(e.settled);
      if (e.side != prev_emitted) {
        ++emitted_changes;
        // A change only right after a true change, and only toward the true side.
        EXPECT_LE(i - last_true_change, 2 * o.threshold) << "frame " << i;
        EXPECT_EQ(e.side, truth[i]) << "frame " << i;
      }
      if (raw != prev_raw) ++raw_changes;
      // Away from the transitions the emitted side is the true side.
      if (i - last_true_change > 2 * o.threshold) {
        EXPECT_EQ(e.side, truth[i]) << "frame " << i;
      }
    }
    prev_emitted = e.side;
    prev_raw = raw;
  }
  EXPECT_EQ(emitted_changes, 4);  // true changes at 600, 1200, 1800, 2400
  EXPECT_GT(raw_changes, 400);    // the raw signal really was noisy
}

TEST(SideFilter, UnsettledUntilARunReachesTheThreshold) {
  SideFilter f({/*window=*/6, /*threshold=*/3});
  EXPECT_FALSE(f.Update(Side::kRight).settled);
  EXPECT_FALSE(f.Update(Side::kLeft).settled);
  EXPECT_FALSE(f.Update(Side::kLeft).settled);
  const SideEstimate e = f.Update(Side::kLeft);
  EXPECT_TRUE(e.settled);
  EXPECT_EQ(e.side, Side::kLeft);
  EXPECT_NEAR(e.agreement, 0.75, 1e-6);
  EXPECT_FALSE(SideFilterOptions({3, 5}).Validate().ok());  // window < threshold
}

TEST(SideFilter, UnsureGuessesAreNoEvidence) {
  SideFilter f;  // window 12, threshold 5, min confidence 0.6
  EXPECT_EQ(f.Update(Side::kRight, 0.52f).side, Side::kRight);  // nothing better yet: passed through
  for (int i = 0; i < 5; ++i) f.Update(Side::kLeft, 0.9f);
  ASSERT_TRUE(f.Update(Side::kLeft, 0.9f).settled);
  // The other foot out of view: the classifier alone, coin flips near 0.5, for 8 frames.
  for (int i = 0; i < 8; ++i) {
    const SideEstimate e = f.Update(Side::kRight, 0.53f);
    EXPECT_EQ(e.side, Side::kLeft) << i;
  }
  // Sure evidence still changes it.
  SideEstimate e;
  for (int i = 0; i < 7; ++i) e = f.Update(Side::kRight, 0.9f);
  EXPECT_EQ(e.side, Side::kRight);
  EXPECT_FALSE(SideFilterOptions({12, 5, 1.5f}).Validate().ok());
}

TEST(OneEuro, AlphaAndFirstSample) {
  // tau = 1 / (2 pi fc); alpha = 1 / (1 + tau / dt).
  EXPECT_NEAR(OneEuroAlpha(1.0, 1.0 / 30), 1.0 / (1.0 + 30.0 / (2 * M_PI)), 1e-12);
  OneEuroFilter f({1.0, 0.0, 1.0});
  EXPECT_EQ(f.Filter(5.0, 0.0), 5.0);
  // beta = 0: a plain exponential filter with alpha(min_cutoff).
  const double a = OneEuroAlpha(1.0, 0.1);
  EXPECT_NEAR(f.Filter(6.0, 0.1), 5.0 + a * 1.0, 1e-12);
  EXPECT_EQ(f.Filter(100.0, 0.1), 5.0 + a * 1.0);  // repeated timestamp: unchanged
}

TEST(OneEuro, SmoothsJitterAndFollowsFastMotion) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0, 1.0);
  OneEuroFilter slow({1.0, 0.05, 1.0});
  double raw_err = 0, filt_err = 0;
  for (int i = 0; i < 300; ++i) {
    const double t = i / 30.0, truth = 100.0;
    const double z = truth + noise(rng);
    raw_err += std::abs(z - truth);
    const double filtered = slow.Filter(z, t);
    if (i > 30) filt_err += std::abs(filtered - truth);
  }
  EXPECT_LT(filt_err, 0.5 * raw_err);  // jitter at rest is more than halved
  // A fast ramp (300 px/s): lag stays small with beta, large without.
  OneEuroFilter with_beta({1.0, 0.05, 1.0}), without_beta({1.0, 0.0, 1.0});
  double lag_beta = 0, lag_plain = 0;
  for (int i = 0; i < 60; ++i) {
    const double t = i / 30.0, x = 300.0 * t;
    lag_beta = x - with_beta.Filter(x, t);
    lag_plain = x - without_beta.Filter(x, t);
  }
  EXPECT_LT(lag_beta, 0.3 * lag_plain);
}

TEST(PoseFilter, RotationStaysOnTheManifoldAndConverges) {
  PoseFilter f;
  const geometry::Rigid3d a(Eigen::Quaterniond::Identity(), {0, 0, 1});
  const geometry::Rigid3d b(geometry::QuaternionFromAngleAxis({0, 0.5, 0}), {0.1, 0, 1});
  f.Filter(a, 0.0);
  geometry::Rigid3d out;
  double prev_err = 1e9;
  for (int i = 1; i < 120; ++i) {
    out = f.Filter(b, i / 30.0);
    EXPECT_NEAR(out.rotation.norm(), 1.0, 1e-12);
    const double err = geometry::RotationErrorDeg(out.rotation, b.rotation);
    EXPECT_LE(err, prev_err + 1e-9);  // monotone toward the target, no overshoot
    prev_err = err;
  }
  EXPECT_LT(prev_err, 0.1);
  EXPECT_LT((out.translation - b.translation).norm(), 1e-3);
  // q and -q are the same rotation: no spin the long way round.
  PoseFilter g;
  g.Filter(b, 0.0);
  geometry::Rigid3d flipped = b;
  flipped.rotation.coeffs() = -b.rotation.coeffs();
  EXPECT_LT(geometry::RotationErrorDeg(g.Filter(flipped, 1.0 / 30).rotation, b.rotation), 1e-9);
}

// A shoe moving steadily (0.3 m/s sideways, turning at 1 rad/s about the camera's y):
// the filter's velocity converges to the motion, in the camera frame, so that a client
// extrapolating with it lands where the shoe will be; a still shoe has none; Reset()
// forgets it.
TEST(PoseFilter, VelocityConvergesToASteadyMotionAndExtrapolates) {
  PoseFilter f;
  const Eigen::Vector3d v(0.3, 0, 0), w(0, 1.0, 0);
  const Eigen::Quaterniond r0 = geometry::QuaternionFromAngleAxis({0.2, 0, 0});
  auto pose_at = [&](double t) {
    return geometry::Rigid3d(geometry::QuaternionFromAngleAxis(w * t) * r0, Eigen::Vector3d(0, 0, 1) + v * t);
  };
  EXPECT_EQ(f.Filter(pose_at(0), 0).translation, pose_at(0).translation);
  EXPECT_EQ(f.velocity().linear_mps, Eigen::Vector3d::Zero());
  geometry::Rigid3d out;
  const double dt = 1.0 / 30;
  for (int i = 1; i <= 90; ++i) out = f.Filter(pose_at(i * dt), i * dt);
  EXPECT_NEAR((f.velocity().linear_mps - v).norm(), 0.0, 0.02) << f.velocity().linear_mps.transpose();
  EXPECT_NEAR((f.velocity().angular_radps - w).norm(), 0.0, 0.05) << f.velocity().angular_radps.transpose();
  // 50 ms ahead with the velocity: as far from the filter's output then as the filter's
  // own lag, within a few millimetres and a fraction of a degree.
  const double ahead = 0.05;
  const geometry::Rigid3d predicted(geometry::QuaternionFromAngleAxis(f.velocity().angular_radps * ahead) * out.rotation,
                                    out.translation + f.velocity().linear_mps * ahead);
  const geometry::Rigid3d next = f.Filter(pose_at(90 * dt + ahead), 90 * dt + ahead);
  EXPECT_LT((predicted.translation - next.translation).norm(), 0.005);
  EXPECT_LT(geometry::RotationErrorDeg(predicted.rotation, next.rotation), 0.5);
  // Still: the velocity decays to nothing.
  const geometry::Rigid3d still = pose_at(3.0);
  for (int i = 0; i < 150; ++i) f.Filter(still, 3.1 + i * dt);
  EXPECT_LT(f.velocity().linear_mps.norm(), 0.005);
  EXPECT_LT(f.velocity().angular_radps.norm(), 0.02);
  f.Reset();
  EXPECT_EQ(f.velocity().angular_radps, Eigen::Vector3d::Zero());
}

}  // namespace
}  // namespace vton::core::temporal
