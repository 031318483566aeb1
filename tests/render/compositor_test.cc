// The try-on compositor through real EGL (llvmpipe here): golden images with explicit
// tolerances, keypoint markers against core's projection, and leg-mask occlusion.
#include "render/compositor.h"

#include <GLES3/gl3.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/geometry/viewpoints.h"
#include "core/pose/gl_camera.h"
#include "core/shoe/canonical_keypoints.h"
#include "render/egl_context.h"

namespace vton::render {
namespace {

const std::string kCatalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json";
const std::string kGoldenDir = VTON_SOURCE_DIR "/tests/render/golden";
const core::geometry::Intrinsics kCam{300, 300, 159.5, 119.5, 320, 240};

class CompositorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto ctx = EglContext::Create();
    ASSERT_TRUE(ctx.ok()) << ctx.status();
    context_ = ctx->release();
    auto catalog = LoadShoeCatalog(kCatalog);
    ASSERT_TRUE(catalog.ok()) << catalog.status();
    auto comp = TryOnCompositor::Create(*catalog);
    ASSERT_TRUE(comp.ok()) << comp.status();
    compositor_ = comp->release();
  }
  static void TearDownTestSuite() {
    delete compositor_;
    delete context_;
  }
  static cv::Mat Background() {
    cv::Mat bg(kCam.height, kCam.width, CV_8UC3);
    for (int r = 0; r < bg.rows; ++r) bg.row(r).setTo(cv::Scalar(90 + r / 4, 110, 130));
    return bg;
  }
  static ShoeToDraw Shoe(const std::string& id, core::shoe::Side side) {
    return {id, "", side, core::geometry::LookAt({0.35, 0.35, -0.45}, {0, 0.04, 0}, Eigen::Vector3d::UnitY())};
  }
  static EglContext* context_;
  static TryOnCompositor* compositor_;
};
EglContext* CompositorTest::context_ = nullptr;
TryOnCompositor* CompositorTest::compositor_ = nullptr;

// Compares with tests/render/golden/<name>.png: mean absolute difference <= 1.5 grey
// levels and at most 0.5 % of pixels off by more than 40. Writes <name>.actual.png and
// <name>.diff.png next to the test binary on failure. VTON_UPDATE_GOLDEN=1 rewrites it.
void ExpectMatchesGolden(const cv::Mat& img, const std::string& name) {
  const std::string golden_path = kGoldenDir + "/" + name + ".png";
  if (std::getenv("VTON_UPDATE_GOLDEN")) {
    cv::imwrite(golden_path, img);
    GTEST_SKIP() << "rewrote " << golden_path;
  }
  const cv::Mat golden = cv::imread(golden_path, cv::IMREAD_COLOR);
  ASSERT_FALSE(golden.empty()) << "missing golden " << golden_path << " (VTON_UPDATE_GOLDEN=1 writes it)";
  ASSERT_EQ(golden.size(), img.size());
  cv::Mat diff;
  cv::absdiff(img, golden, diff);
  const double mean = cv::mean(diff.reshape(1))[0];
  cv::Mat grey;
  cv::cvtColor(diff, grey, cv::COLOR_BGR2GRAY);
  const double bad_fraction = cv::countNonZero(grey > 40) / static_cast<double>(grey.total());
  if (mean > 1.5 || bad_fraction > 0.005) {
    cv::imwrite(name + ".actual.png", img);
    cv::imwrite(name + ".diff.png", diff * 4);
  }
  EXPECT_LE(mean, 1.5) << name << ": see " << name << ".diff.png";
  EXPECT_LE(bad_fraction, 0.005) << name << ": see " << name << ".diff.png";
}

TEST_F(CompositorTest, GoldenProceduralLeft) {
  auto img = compositor_->Composite(Background(), kCam, {Shoe("canonical", core::shoe::Side::kLeft)}, {});
  ASSERT_TRUE(img.ok()) << img.status();
  ExpectMatchesGolden(*img, "canonical_left");
}

TEST_F(CompositorTest, GoldenThirdPartyRightWithVariant) {
  ShoeToDraw s = Shoe("materials_variants_shoe", core::shoe::Side::kRight);
  s.variant = "beach";
  auto img = compositor_->Composite(Background(), kCam, {s}, {});
  ASSERT_TRUE(img.ok()) << img.status();
  ExpectMatchesGolden(*img, "materials_variants_shoe_beach_right");
}

TEST_F(CompositorTest, VariantsChangeTheColours) {
  ShoeToDraw a = Shoe("materials_variants_shoe", core::shoe::Side::kLeft), b = a;
  a.variant = "midnight";
  b.variant = "street";
  auto ia = compositor_->Composite(Background(), kCam, {a}, {});
  auto ib = compositor_->Composite(Background(), kCam, {b}, {});
  ASSERT_TRUE(ia.ok() && ib.ok());
  cv::Mat d;
  cv::absdiff(*ia, *ib, d);
  EXPECT_GT(cv::mean(d.reshape(1))[0], 2.0);
}

// A marker rendered at each keypoint lands within 0.5 px of core's projection: one
// camera-facing square per keypoint through the GL matrices, 4x MSAA so that each pixel
// holds its coverage, and the coverage-weighted centroid of the marker.
TEST_F(CompositorTest, KeypointMarkersLandOnCoreProjection) {
  auto kps = core::shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  ASSERT_TRUE(kps.ok());
  auto target = OffscreenTarget::Create(kCam.width, kCam.height, 4);
  ASSERT_TRUE(target.ok());
  core::geometry::SphereViewpointOptions vo;
  vo.count = 6;
  vo.min_distance_m = 0.5;
  vo.max_distance_m = 0.7;
  const Eigen::Matrix4d proj = core::pose::GlProjection(kCam, {});
  double worst = 0;
  for (const auto& cam_from_model : core::geometry::SphereViewpoints(vo)) {
    for (int i = 0; i < kps->size(); ++i) {
      (*target)->Bind();
      glClearColor(0, 0, 0, 1);
      glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
      const Eigen::Vector3f c = (cam_from_model * kps->positions[i]).cast<float>();
      const float r = 0.006f * c.z() / 0.6f;  // ~3 px half-size
      const std::vector<Eigen::Vector3f> quad = {c + Eigen::Vector3f(-r, -r, 0), c + Eigen::Vector3f(r, -r, 0),
                                                 c + Eigen::Vector3f(r, r, 0),   c + Eigen::Vector3f(-r, -r, 0),
                                                 c + Eigen::Vector3f(r, r, 0),   c + Eigen::Vector3f(-r, r, 0)};
      // Points are in the OpenCV camera frame: modelview = gl_from_cv.
      compositor_->renderer().DrawTrianglesFlat(quad, core::pose::GlFromCv(), proj, {1, 1, 1, 1});
      auto img = (*target)->ReadBgr();
      ASSERT_TRUE(img.ok());
      cv::Mat grey;
      cv::cvtColor(*img, grey, cv::COLOR_BGR2GRAY);
      const cv::Moments m = cv::moments(grey, false);
      ASSERT_GT(m.m00, 4 * 255) << "marker " << i << " not drawn";
      const Eigen::Vector2d centroid(m.m10 / m.m00, m.m01 / m.m00);
      const Eigen::Vector2d expected = core::geometry::Project(kCam, c.cast<double>());
      worst = std::max(worst, (centroid - expected).norm());
    }
  }
  std::printf("keypoint markers: worst offset %.3f px over %d views x 40 keypoints\n", worst, vo.count + 6);
  EXPECT_LT(worst, 0.5);
}

TEST_F(CompositorTest, LegMaskHidesTheShoe) {
  const cv::Mat bg = Background();
  const ShoeToDraw s = Shoe("canonical", core::shoe::Side::kLeft);
  auto plain = compositor_->Composite(bg, kCam, {s}, {});
  ASSERT_TRUE(plain.ok());
  // The shoe changed pixels somewhere.
  cv::Mat d;
  cv::absdiff(*plain, bg, d);
  cv::cvtColor(d, d, cv::COLOR_BGR2GRAY);
  const cv::Mat shoe_px = d > 30;
  ASSERT_GT(cv::countNonZero(shoe_px), 500);
  // A leg covering the left half of the frame: there, the frame shows through.
  cv::Mat leg = cv::Mat::zeros(bg.size(), CV_8U);
  leg.colRange(0, bg.cols / 2).setTo(255);
  auto hidden = compositor_->Composite(bg, kCam, {s}, leg);
  ASSERT_TRUE(hidden.ok());
  cv::Mat dh;
  cv::absdiff(*hidden, bg, dh);
  cv::cvtColor(dh, dh, cv::COLOR_BGR2GRAY);
  const int margin = 8;  // feathered edge
  const cv::Mat left = dh.colRange(0, bg.cols / 2 - margin), right = dh.colRange(bg.cols / 2 + margin, bg.cols);
  EXPECT_EQ(cv::countNonZero(left > 8), 0) << "shoe pixels visible under the leg";
  cv::Mat dr;
  cv::absdiff(hidden->colRange(bg.cols / 2 + margin, bg.cols), plain->colRange(bg.cols / 2 + margin, bg.cols), dr);
  EXPECT_LT(cv::mean(dr.reshape(1))[0], 0.5) << "the uncovered half must be unchanged";
  EXPECT_GT(cv::countNonZero(right > 30) + cv::countNonZero(shoe_px.colRange(0, bg.cols / 2)), 0);
}

TEST_F(CompositorTest, BadInputNamesTheField) {
  auto r = compositor_->Composite(Background(), kCam, {Shoe("no_such_shoe", core::shoe::Side::kLeft)}, {});
  EXPECT_NE(r.status().message().find("shoe_asset_id = 'no_such_shoe'"), std::string::npos) << r.status();
  ShoeToDraw s = Shoe("canonical", core::shoe::Side::kLeft);
  s.variant = "plaid";
  r = compositor_->Composite(Background(), kCam, {s}, {});
  EXPECT_NE(r.status().message().find("shoe_variant = 'plaid'"), std::string::npos) << r.status();
  r = compositor_->Composite(cv::Mat(10, 10, CV_8UC3), kCam, {}, {});
  EXPECT_FALSE(r.ok());
  r = compositor_->Composite(Background(), kCam, {}, cv::Mat::zeros(5, 5, CV_8U));
  EXPECT_NE(r.status().message().find("leg_mask"), std::string::npos);
}

}  // namespace
}  // namespace vton::render
