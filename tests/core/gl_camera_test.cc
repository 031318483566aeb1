#include "core/pose/gl_camera.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "core/shoe/canonical_keypoints.h"
#include "tests/core/pnp_fixture.h"

namespace vton::core::pose {
namespace {

TEST(GlCamera, GlFromCvFlipsYAndZ) {
  const Eigen::Vector4d p = GlFromCv() * Eigen::Vector4d(1, 2, 3, 1);
  EXPECT_EQ(p, Eigen::Vector4d(1, -2, -3, 1));
}

// The GL matrices put the 40 keypoints on the same pixels as cv::projectPoints.
TEST(GlCamera, MatchesCvProjectPointsWithin001Px) {
  auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  ASSERT_TRUE(kps.ok()) << kps.status();
  for (const geometry::Intrinsics& k :
       {testing::PhoneCamera(), geometry::Intrinsics{1450.0, 1460.0, 955.3, 530.8, 1920, 1080},
        geometry::Intrinsics{300.0, 300.0, 160.0, 90.0, 320, 180}}) {
    const auto views = testing::SphereViews(kps->positions, 60, 13);
    cv::Mat k_cv;
    cv::eigen2cv(k.K(), k_cv);
    const GlClipPlanes clip;
    const Eigen::Matrix4d proj = GlProjection(k, clip);
    for (const auto& v : views) {
      const Eigen::Matrix4d mv = GlModelview(v.cam_from_model);
      std::vector<cv::Point3d> obj;
      for (const auto& p : kps->positions) obj.emplace_back(p.x(), p.y(), p.z());
      const Eigen::Vector3d aa = geometry::AngleAxisFromQuaternion(v.cam_from_model.rotation);
      cv::Mat rvec = (cv::Mat_<double>(3, 1) << aa.x(), aa.y(), aa.z());
      cv::Mat tvec = (cv::Mat_<double>(3, 1) << v.cam_from_model.translation.x(),
                      v.cam_from_model.translation.y(), v.cam_from_model.translation.z());
      std::vector<cv::Point2d> cv_px;
      cv::projectPoints(obj, rvec, tvec, k_cv, cv::noArray(), cv_px);
      for (size_t i = 0; i < obj.size(); ++i) {
        const Eigen::Vector4d clip_pt = proj * mv * kps->positions[i].homogeneous();
        const Eigen::Vector3d win = GlWindowFromClip(clip_pt, k.width, k.height);
        const Eigen::Vector2d px = CvPixelFromGlWindow(win.head<2>(), k.height);
        EXPECT_NEAR(px.x(), cv_px[i].x, 0.01);
        EXPECT_NEAR(px.y(), cv_px[i].y, 0.01);
        EXPECT_GT(win.z(), 0.0);  // between near and far: inside the depth range
        EXPECT_LT(win.z(), 1.0);
      }
    }
  }
}

TEST(GlCamera, NearAndFarMapToDepthZeroAndOne) {
  const geometry::Intrinsics k = testing::PhoneCamera();
  const GlClipPlanes clip{0.1, 10.0};
  const Eigen::Matrix4d proj = GlProjection(k, clip);
  // OpenGL camera looks down -z: a point at distance d is at z = -d.
  EXPECT_NEAR(GlWindowFromClip(proj * Eigen::Vector4d(0, 0, -0.1, 1), 640, 480).z(), 0.0, 1e-9);
  EXPECT_NEAR(GlWindowFromClip(proj * Eigen::Vector4d(0, 0, -10.0, 1), 640, 480).z(), 1.0, 1e-9);
}

TEST(GlCamera, ImageRowsGrowDownWindowYGrowsUp) {
  const geometry::Intrinsics k = testing::PhoneCamera();
  const Eigen::Matrix4d proj = GlProjection(k, {});
  // Principal point pixel (cx, cy) is at window (cx + 0.5, H - cy - 0.5).
  const Eigen::Vector3d w = GlWindowFromClip(proj * Eigen::Vector4d(0, 0, -1, 1), 640, 480);
  EXPECT_NEAR(w.x(), k.cx + 0.5, 1e-9);
  EXPECT_NEAR(w.y(), 480 - k.cy - 0.5, 1e-9);
  // Pixel (0, 0) is the top-left pixel's centre: window (0.5, H - 0.5).
  const Eigen::Vector2d px = CvPixelFromGlWindow({0.5, 479.5}, 480);
  EXPECT_NEAR(px.norm(), 0.0, 1e-12);
}

TEST(GlCamera, ColumnMajor) {
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = i;  // row-major fill
  const auto c = ColumnMajor(m);
  EXPECT_EQ(c[1], 4.0f);  // column 0, row 1
  EXPECT_EQ(c[12], 3.0f);  // column 3, row 0: translation x of a modelview
}

}  // namespace
}  // namespace vton::core::pose
