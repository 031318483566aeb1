#include <gtest/gtest.h>

#include <cmath>

#include "core/geometry/box.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"

namespace vton::core::geometry {
namespace {

TEST(Rigid3d, InverseAndCompose) {
  const Rigid3d a(QuaternionFromAngleAxis({0.3, -0.2, 0.9}), {0.1, -0.4, 1.2});
  const Eigen::Vector3d p(0.05, 0.02, -0.03);
  EXPECT_LT(((a.Inverse() * a) * p - p).norm(), 1e-12);
  EXPECT_LT((a.Inverse() * (a * p) - p).norm(), 1e-12);
  EXPECT_LT(((a.ToMatrix4() * p.homogeneous()).head<3>() - a * p).norm(), 1e-12);
}

TEST(Rigid3d, AngleAxisRoundTrip) {
  for (const Eigen::Vector3d& aa : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-9, 0, 0),
                                   Eigen::Vector3d(0.5, -1.0, 2.0), Eigen::Vector3d(0, 3.1, 0)}) {
    EXPECT_LT((AngleAxisFromQuaternion(QuaternionFromAngleAxis(aa)) - aa).norm(), 1e-9) << aa;
  }
}

TEST(Rigid3d, RotationErrorIsAccurateForTinyAngles) {
  const Eigen::Quaterniond a = QuaternionFromAngleAxis({0.2, 0.1, 0.3});
  const Eigen::Quaterniond b = QuaternionFromAngleAxis({1e-7, 0, 0}) * a;
  EXPECT_NEAR(RotationErrorDeg(a, b), 1e-7 * 180 / M_PI, 1e-10);
  EXPECT_NEAR(RotationErrorDeg(a, Eigen::Quaterniond(-a.coeffs())), 0.0, 1e-9);  // q ~ -q
}

TEST(Rigid3d, LookAtPutsTargetOnTheOpticalAxis) {
  const Rigid3d cam_from_world = LookAt({0.3, 0.8, -0.5}, {0, 0, 0}, Eigen::Vector3d::UnitY());
  const Eigen::Vector3d target_cam = cam_from_world * Eigen::Vector3d::Zero();
  EXPECT_NEAR(target_cam.x(), 0, 1e-12);
  EXPECT_NEAR(target_cam.y(), 0, 1e-12);
  EXPECT_GT(target_cam.z(), 0);
  // World up appears upward in the image (negative image y).
  EXPECT_LT((cam_from_world * Eigen::Vector3d(0, 0.1, 0)).y(), target_cam.y());
}

TEST(Intrinsics, ValidateNamesTheField) {
  Intrinsics k{500, 500, 320, 240, 640, 480};
  EXPECT_TRUE(k.Validate().ok());
  k.fx = std::nan("");
  EXPECT_NE(k.Validate().message().find("intrinsics.fx"), std::string::npos);
  k.fx = 500;
  k.height = 0;
  EXPECT_NE(k.Validate().message().find("intrinsics.height = 0"), std::string::npos);
}

TEST(Intrinsics, FromHorizontalFov) {
  auto k = Intrinsics::FromHorizontalFov(90, 640, 480);
  ASSERT_TRUE(k.ok());
  EXPECT_NEAR(k->fx, 320, 1e-9);
  EXPECT_NEAR(k->cx, 319.5, 1e-12);
  EXPECT_FALSE(Intrinsics::FromHorizontalFov(180, 640, 480).ok());
  EXPECT_FALSE(Intrinsics::FromHorizontalFov(-1, 640, 480).ok());
}

TEST(Box, IoU) {
  EXPECT_FLOAT_EQ(IoU({0, 0, 10, 10}, {0, 0, 10, 10}), 1.0f);
  EXPECT_FLOAT_EQ(IoU({0, 0, 10, 10}, {5, 0, 10, 10}), 50.0f / 150.0f);
  EXPECT_FLOAT_EQ(IoU({0, 0, 10, 10}, {20, 20, 5, 5}), 0.0f);
  EXPECT_FLOAT_EQ(IoU({0, 0, 0, 0}, {0, 0, 0, 0}), 0.0f);
}

TEST(Box, CoveredShareIsOfTheSmallerBox) {
  EXPECT_FLOAT_EQ(CoveredShare({0, 0, 100, 100}, {10, 10, 40, 40}), 1.0f);  // nested: IoU 0.16
  EXPECT_FLOAT_EQ(CoveredShare({10, 10, 40, 40}, {0, 0, 100, 100}), 1.0f);  // either order
  EXPECT_FLOAT_EQ(CoveredShare({0, 0, 10, 10}, {5, 0, 10, 10}), 0.5f);
  EXPECT_FLOAT_EQ(CoveredShare({0, 0, 10, 10}, {20, 20, 5, 5}), 0.0f);
  EXPECT_FLOAT_EQ(CoveredShare({0, 0, 10, 10}, {0, 0, 0, 0}), 0.0f);
}

TEST(Box, ClippedBoxKeepsThePartInsideTheFrame) {
  const Box2f b = ClippedBox(-10, 20, 50, 500, 640, 480);
  EXPECT_FLOAT_EQ(b.x, 0);
  EXPECT_FLOAT_EQ(b.y, 20);
  EXPECT_FLOAT_EQ(b.width, 50);
  EXPECT_FLOAT_EQ(b.height, 460);
  EXPECT_FLOAT_EQ(ClippedBox(700, 10, 800, 50, 640, 480).Area(), 0.0f);  // wholly outside
}

TEST(Box, NmsDropsANestedBoxOnlyWhenAskedTo) {
  const std::vector<Box2f> boxes = {{0, 0, 100, 60}, {20, 10, 45, 40}, {150, 0, 80, 50}, {195, 20, 40, 40}};
  const std::vector<float> scores = {0.9f, 0.8f, 0.7f, 0.6f};
  // IoU alone keeps the box inside the first (IoU 0.3) and the one half over the third
  // (IoU 0.23, 1050 of its 1600 px^2 inside: a share of 0.66).
  EXPECT_EQ(GreedyNms(boxes, scores, 0.5f), (std::vector<size_t>{0, 1, 2, 3}));
  // Covered share: the nested box goes at 0.8; the half-covered one stays, and goes at 0.6.
  EXPECT_EQ(GreedyNms(boxes, scores, 0.5f, 10, 0.8f), (std::vector<size_t>{0, 2, 3}));
  EXPECT_EQ(GreedyNms(boxes, scores, 0.5f, 10, 0.6f), (std::vector<size_t>{0, 2}));
}

}  // namespace
}  // namespace vton::core::geometry
