#include "core/metrics/metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

namespace vton::core::metrics {
namespace {

TEST(Metrics, Accuracy) {
  EXPECT_DOUBLE_EQ(*Accuracy({0, 1, 1, 0}, {0, 1, 0, 0}), 0.75);
  EXPECT_FALSE(Accuracy({0}, {0, 1}).ok());
  EXPECT_FALSE(Accuracy({}, {}).ok());
}

TEST(Metrics, AveragePrecisionHandMadeCase) {
  // Image 0 has two shoes, image 1 one. Detections by falling score:
  // TP (gt a), FP, TP (gt b), FP (duplicate of a); gt c is never found.
  const std::vector<ScoredBox> gt = {{0, {0, 0, 10, 10}}, {0, {50, 50, 10, 10}}, {1, {0, 0, 10, 10}}};
  const std::vector<ScoredBox> det = {{0, {0, 0, 10, 10}, 0.9f},
                                      {0, {100, 100, 10, 10}, 0.8f},
                                      {0, {51, 50, 10, 10}, 0.7f},
                                      {0, {1, 0, 10, 10}, 0.6f}};
  // precision 1, 1/2, 2/3, 1/2 at recall 1/3, 1/3, 2/3, 2/3; interpolated 1, 2/3, 2/3, 1/2
  // AP = 1/3 * 1 + 1/3 * 2/3 = 5/9.
  EXPECT_NEAR(*AveragePrecision(det, gt, 0.5), 5.0 / 9.0, 1e-12);
  // IoU of the third detection with gt b is 9*10/(2*100-90) = 0.818: at 0.85 it misses.
  EXPECT_NEAR(*AveragePrecision(det, gt, 0.85), 1.0 / 3.0, 1e-12);
}

TEST(Metrics, AveragePrecisionEdges) {
  const std::vector<ScoredBox> gt = {{0, {0, 0, 10, 10}}, {1, {5, 5, 10, 10}}};
  EXPECT_DOUBLE_EQ(*AveragePrecision({{0, {0, 0, 10, 10}, 0.5f}, {1, {5, 5, 10, 10}, 0.4f}}, gt), 1.0);
  EXPECT_DOUBLE_EQ(*AveragePrecision({}, gt), 0.0);
  // A detection in the wrong image is a false positive.
  EXPECT_DOUBLE_EQ(*AveragePrecision({{1, {0, 0, 10, 10}, 0.9f}}, {{0, {0, 0, 10, 10}}}), 0.0);
  EXPECT_FALSE(AveragePrecision({}, {}).ok());
}

TEST(Metrics, MaskIoU) {
  cv::Mat pred = cv::Mat::zeros(4, 4, CV_32F), truth = cv::Mat::zeros(4, 4, CV_8U);
  pred.colRange(0, 2).setTo(0.6f);   // left half, above the 0.5 threshold
  truth.rowRange(0, 2).setTo(1);     // top half
  EXPECT_NEAR(*MaskIoU(pred, truth), 4.0 / 12.0, 1e-12);
  pred.colRange(0, 2).setTo(0.4f);   // below threshold: empty prediction
  EXPECT_NEAR(*MaskIoU(pred, truth), 0.0, 1e-12);
  cv::Mat pred8 = cv::Mat::zeros(4, 4, CV_8U);
  pred8.rowRange(0, 2).setTo(255);
  EXPECT_NEAR(*MaskIoU(pred8, truth), 1.0, 1e-12);
  EXPECT_NEAR(*MaskIoU(cv::Mat::zeros(4, 4, CV_8U), cv::Mat::zeros(4, 4, CV_8U)), 1.0, 1e-12);
  EXPECT_NEAR(*MeanIoU({pred, pred8}, {truth, truth}), 0.5, 1e-12);
  EXPECT_FALSE(MaskIoU(cv::Mat::zeros(3, 4, CV_32F), truth).ok());
  EXPECT_NEAR(*MaskIoU(cv::Mat(), cv::Mat()), 1.0, 1e-12);  // no pixels at all
}

TEST(Metrics, Mpjpe) {
  EXPECT_DOUBLE_EQ(*MpjpePx({{0, 0}, {3, 4}}, {{0, 0}, {0, 0}}), 2.5);
  EXPECT_DOUBLE_EQ(*MpjpePx({{0, 0}, {3, 4}}, {{0, 0}, {0, 0}}, {1, 0}), 0.0);
  EXPECT_FALSE(MpjpePx({{0, 0}}, {{0, 0}}, {0}).ok());  // nothing visible
  const geometry::Rigid3d truth(Eigen::Quaterniond::Identity(), {0, 0, 1});
  const geometry::Rigid3d est(Eigen::Quaterniond::Identity(), {0.01, 0, 1});
  EXPECT_NEAR(MpjpeMm({{0.1, 0, 0}, {-0.1, 0.05, 0}}, est, truth), 10.0, 1e-9);
}

TEST(Metrics, OpaIsTheToeHeelAxisAngle) {
  const geometry::Rigid3d truth;
  const geometry::Rigid3d yaw30(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitY())),
                                {0, 0, 0});
  EXPECT_NEAR(OpaDeg(yaw30, truth), 30.0, 1e-9);
  // Rolling about the toe-heel axis itself does not change it.
  const geometry::Rigid3d roll(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitX())),
                               {0, 0, 0});
  EXPECT_NEAR(OpaDeg(roll, truth), 0.0, 1e-9);
  const geometry::Rigid3d flip(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ())),
                               {0, 0, 0});
  EXPECT_NEAR(OpaDeg(flip, truth), 180.0, 1e-9);
}

TEST(Metrics, Accel) {
  // x = t^2 in frames at 10 fps: second difference 2 px per frame^2 = 200 px/s^2.
  std::vector<std::vector<Eigen::Vector2d>> tracks;
  for (int t = 0; t < 6; ++t) tracks.push_back({{t * t, 0.0}, {3.0 * t, 1.0}});
  // Keypoint 0 accelerates (200), keypoint 1 moves at constant speed (0): mean 100.
  EXPECT_NEAR(*Accel(tracks, 10.0), 100.0, 1e-9);
  std::vector<std::vector<Eigen::Vector3d>> still(5, {{0.1, 0.2, 1.0}});
  EXPECT_NEAR(*Accel(still, 30.0), 0.0, 1e-12);
  EXPECT_FALSE(Accel(std::vector<std::vector<Eigen::Vector2d>>(2, {{0, 0}}), 30).ok());
  tracks[3].pop_back();
  EXPECT_FALSE(Accel(tracks, 10.0).ok());
}

}  // namespace
}  // namespace vton::core::metrics
