// The drawn shoe's silhouette (core/shoe/silhouette.h) and the cover figures built on it
// (core/evaluation/cover.h): known poses of the procedural shoe, drawn and compared.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/evaluation/cover.h"
#include "core/shoe/shoe_model.h"
#include "core/shoe/silhouette.h"

namespace vton::core {
namespace {

using geometry::Rigid3d;
using shoe::Side;

geometry::Intrinsics Camera() { return {554.0, 554.0, 320.0, 240.0, 640, 480}; }

shoe::ShoeSilhouette Silhouette(double cell_m) {
  auto mesh = shoe::BuildShoeMesh({}, Side::kLeft);
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  auto s = shoe::ShoeSilhouette::Create(mesh->vertices, mesh->triangles, Side::kLeft, cell_m);
  EXPECT_TRUE(s.ok()) << s.status();
  return std::move(*s);
}

evaluation::DrawnShoeModel Model() {
  return {"procedural", std::make_shared<const shoe::ShoeSilhouette>(Silhouette(0.002)),
          std::make_shared<const shoe::ShoeSilhouette>(Silhouette(0.006))};
}

// A phone looking down at a shoe on the floor 0.6 m away, turned by yaw about its up axis.
Rigid3d FloorView(double yaw_deg, double pitch_deg = 50, double depth = 0.6) {
  const Eigen::Quaterniond down(Eigen::AngleAxisd(-pitch_deg * M_PI / 180, Eigen::Vector3d::UnitX()));
  const Eigen::Quaterniond flip(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));  // model +y up -> camera -y
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitY()));
  return Rigid3d(down * flip * yaw, Eigen::Vector3d(0.02, 0.03, depth));
}

double IoU(const cv::Mat& a, const cv::Mat& b) {
  const int u = cv::countNonZero(a | b);
  return u ? double(cv::countNonZero(a & b)) / u : 0;
}

TEST(ShoeSilhouette, CoversTheProjectedMeshAndNothingElse) {
  const shoe::ShoeSilhouette s = Silhouette(0.002);
  const geometry::Intrinsics k = Camera();
  auto mesh = shoe::BuildShoeMesh({}, Side::kLeft);
  ASSERT_TRUE(mesh.ok());
  for (double yaw : {0.0, 40.0, 90.0, 150.0}) {
    const Rigid3d pose = FloorView(yaw);
    const cv::Mat m = s.Draw(pose, Side::kLeft, k);
    ASSERT_EQ(m.size(), cv::Size(640, 480));
    // Every vertex of the full-resolution mesh projects inside the silhouette (1 px slack
    // for the clustering), and the silhouette lies within the vertices' hull.
    std::vector<cv::Point2f> px;
    for (const auto& v : mesh->vertices) {
      px.push_back(cv::Point2f(geometry::Project(k, pose * v.cast<double>()).cast<float>().x(),
                               geometry::Project(k, pose * v.cast<double>()).cast<float>().y()));
    }
    cv::Mat grown;
    cv::dilate(m, grown, cv::Mat::ones(3, 3, CV_8U));
    int outside = 0;
    for (const auto& p : px) outside += grown.at<uint8_t>(cvRound(p.y), cvRound(p.x)) == 0;
    EXPECT_LE(outside, static_cast<int>(px.size() / 200)) << "yaw " << yaw;
    std::vector<cv::Point> hull;
    std::vector<cv::Point> ipx;
    for (const auto& p : px) ipx.emplace_back(cvRound(p.x), cvRound(p.y));
    cv::convexHull(ipx, hull);
    cv::Mat hull_mask = cv::Mat::zeros(m.size(), CV_8U);
    cv::fillConvexPoly(hull_mask, hull, cv::Scalar(255));
    cv::dilate(hull_mask, hull_mask, cv::Mat::ones(3, 3, CV_8U));
    EXPECT_EQ(cv::countNonZero(m & ~hull_mask), 0) << "yaw " << yaw;
    // The hull drawing is about the silhouette (a shoe's outline is nearly convex).
    EXPECT_GT(IoU(s.DrawHull(pose, Side::kLeft, k, cv::Rect(0, 0, 640, 480)), m), 0.85) << "yaw " << yaw;
  }
}

TEST(ShoeSilhouette, TheOtherSideIsTheMirrorImage) {
  const shoe::ShoeSilhouette s = Silhouette(0.002);
  const geometry::Intrinsics k = Camera();
  auto right = shoe::BuildShoeMesh({}, Side::kRight);
  ASSERT_TRUE(right.ok());
  auto from_right = shoe::ShoeSilhouette::Create(right->vertices, right->triangles, Side::kRight, 0.002);
  ASSERT_TRUE(from_right.ok());
  const Rigid3d pose = FloorView(70, 35);
  const cv::Mat a = s.Draw(pose, Side::kRight, k), b = from_right->Draw(pose, Side::kRight, k);
  EXPECT_GT(IoU(a, b), 0.97);
  // ... and not the same as the left shoe there (side-on, the arch is on one side only).
  EXPECT_LT(IoU(a, s.Draw(pose, Side::kLeft, k)), IoU(a, b));
}

TEST(ShoeSilhouette, WindowAndScaleSampleTheFrame) {
  const shoe::ShoeSilhouette s = Silhouette(0.002);
  const geometry::Intrinsics k = Camera();
  const Rigid3d pose = FloorView(30);
  const cv::Mat full = s.Draw(pose, Side::kLeft, k);
  const cv::Rect window(200, 150, 240, 180);
  const cv::Mat half = s.Draw(pose, Side::kLeft, k, window, 0.5);
  ASSERT_EQ(half.size(), cv::Size(120, 90));
  cv::Mat down;
  cv::resize(full(window), down, half.size(), 0, 0, cv::INTER_AREA);
  EXPECT_GT(IoU(down > 127, half), 0.9);
}

TEST(ShoeSilhouette, BadMeshesAreRefusedByName) {
  std::vector<Eigen::Vector3f> v = {{0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}};
  auto bad = shoe::ShoeSilhouette::Create(v, {{0, 1, 7}}, Side::kLeft);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("triangle 0 has vertex index 7"), std::string::npos) << bad.status();
  EXPECT_FALSE(shoe::ShoeSilhouette::Create(v, {}, Side::kLeft).ok());
  v[1].x() = NAN;
  EXPECT_FALSE(shoe::ShoeSilhouette::Create(v, {{0, 1, 2}}, Side::kLeft).ok());
  // Behind the camera nothing is drawn, and nothing crashes.
  auto ok = shoe::ShoeSilhouette::Create({{0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}}, {{0, 1, 2}}, Side::kLeft);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(cv::countNonZero(ok->Draw(Rigid3d(Eigen::Quaterniond::Identity(), {0, 0, -1}), Side::kLeft, Camera())), 0);
}

TEST(MatchCover, OneDrawnShoePerTrueShoeAndDrawnOnNothingCounted) {
  const evaluation::DrawnShoeModel m = Model();
  const geometry::Intrinsics k = Camera();
  const cv::Mat a = m.silhouette->Draw(FloorView(0), Side::kLeft, k);
  Rigid3d moved = FloorView(0);
  moved.translation.x() += 0.015;
  const cv::Mat a_moved = m.silhouette->Draw(moved, Side::kLeft, k);
  Rigid3d far = FloorView(0);
  far.translation.x() += 0.5;
  const cv::Mat nowhere = m.silhouette->Draw(far, Side::kLeft, k);
  // Two drawn shoes near one true shoe: only one counts for it; the one off-frame is on nothing.
  const evaluation::CoverMatch match = evaluation::MatchCover({a_moved, a, nowhere}, {a});
  EXPECT_EQ(match.truth_drawn[0], 1);
  EXPECT_DOUBLE_EQ(match.truth_iou[0], 1.0);
  evaluation::CoverStats stats;
  stats.Add(match);
  stats.Add(evaluation::MatchCover({}, {a_moved}));  // a true shoe with nothing drawn
  EXPECT_EQ(stats.truth_shoes, 2);
  EXPECT_EQ(stats.drawn_on_shoe, 1);
  EXPECT_EQ(stats.drawn_on_nothing, 1);
  EXPECT_DOUBLE_EQ(stats.drawn_on_shoe_rate(), 0.5);
  EXPECT_DOUBLE_EQ(stats.median_cover_drawn(), 1.0);
}

TEST(CoverCeiling, FindsThePoseOfAShoeOfTheSameShapeWithoutBeingToldIt) {
  const evaluation::DrawnShoeModel m = Model();
  const geometry::Intrinsics k = Camera();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> yaw(0, 360), pitch(20, 75), depth(0.4, 1.0);
  double total_ms = 0;
  for (int i = 0; i < 6; ++i) {
    const Rigid3d truth_pose = FloorView(yaw(rng), pitch(rng), depth(rng));
    const Side side = i % 2 ? Side::kRight : Side::kLeft;
    const cv::Mat truth = m.silhouette->Draw(truth_pose, side, k);
    const auto t0 = std::chrono::steady_clock::now();
    const double found = evaluation::CoverCeiling(m, truth, k, {});
    total_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_GT(found, 0.88) << "view " << i;
    std::printf("view %d: ceiling found blind %.3f\n", i, found);
    // Told the true pose, the ceiling is the perfect cover (at the search's resolution).
    EXPECT_GT(evaluation::CoverCeiling(m, truth, k, {{truth_pose, side}}), 0.97) << "view " << i;
  }
  std::printf("ceiling search: %.0f ms per shoe (not asserted)\n", total_ms / 6);
  // No truth, no ceiling.
  EXPECT_EQ(evaluation::CoverCeiling(m, cv::Mat::zeros(480, 640, CV_8U), k, {}), 0);
}

// The pseudo-labels' fit (core/evaluation/pseudo_labels.h): a pose that is off by a
// turn and a shift, refined to the outline of the shoe it should cover, comes back to the
// true pose's outline, on the side it was given. An outline pins the pose only so far
// (turns of 10-15 deg change it little): the fit is judged by what it covers, and by
// staying near the truth, not on it.
TEST(FitSilhouette, RefinesAPoseThatIsOffBackOntoTheOutline) {
  const evaluation::DrawnShoeModel m = Model();
  const geometry::Intrinsics k = Camera();
  evaluation::CeilingOptions o;
  o.refine_best = 3;
  o.max_turn_deg = 30;
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> yaw(0, 360), pitch(25, 70), depth(0.45, 0.9), unit(-1, 1);
  for (int i = 0; i < 4; ++i) {
    const Rigid3d truth_pose = FloorView(yaw(rng), pitch(rng), depth(rng));
    const Side side = i % 2 ? Side::kRight : Side::kLeft;
    o.side = side;
    const cv::Mat truth = m.silhouette->Draw(truth_pose, side, k);
    Rigid3d start = truth_pose;
    const Eigen::Vector3d axis = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    start.rotation = (Eigen::Quaterniond(Eigen::AngleAxisd(15 * M_PI / 180, axis)) * start.rotation).normalized();
    start.translation += Eigen::Vector3d(0.02, -0.015, 0.04);
    const double before = IoU(m.silhouette->Draw(start, side, k), truth);
    // A start of the other side too (a mirrored reading): o.side keeps it out.
    const Side other = side == Side::kLeft ? Side::kRight : Side::kLeft;
    const evaluation::SilhouetteFit fit = evaluation::FitSilhouette(m, truth, k, {{start, side}, {start, other}}, o);
    const double turn_deg = fit.pose.cam_from_model.rotation.angularDistance(truth_pose.rotation) * 180 / M_PI;
    std::printf("view %d: IoU %.3f -> %.3f, %.1f deg from the true pose\n", i, before, fit.iou, turn_deg);
    EXPECT_EQ(fit.pose.side, side) << "view " << i;
    EXPECT_GT(fit.iou, 0.9) << "view " << i;
    EXPECT_GT(fit.iou, before + 0.04) << "view " << i;
    EXPECT_LT(turn_deg, 20.0) << "view " << i;
    // The fit's IoU is the fitted pose's own, measured as the cover IoU is.
    EXPECT_NEAR(fit.iou, IoU(m.silhouette->Draw(fit.pose.cam_from_model, side, k), truth), 1e-9) << "view " << i;
  }
  // The turn limit bounds the answer: from a start 40 deg off, a fit allowed 15 deg ends
  // within 15 deg of the start, however much better a pose beyond would cover.
  const Rigid3d truth_pose = FloorView(30, 50, 0.6);
  const cv::Mat truth = m.silhouette->Draw(truth_pose, Side::kLeft, k);
  Rigid3d start = truth_pose;
  start.rotation = (Eigen::Quaterniond(Eigen::AngleAxisd(40 * M_PI / 180, Eigen::Vector3d::UnitZ())) * start.rotation).normalized();
  o.side = Side::kLeft;
  o.max_turn_deg = 15;
  const evaluation::SilhouetteFit bounded = evaluation::FitSilhouette(m, truth, k, {{start, Side::kLeft}}, o);
  EXPECT_LE(bounded.pose.cam_from_model.rotation.angularDistance(start.rotation) * 180 / M_PI, 15.0 + 1e-6);
  o.max_turn_deg = 180;
  EXPECT_GT(evaluation::FitSilhouette(m, truth, k, {{start, Side::kLeft}}, o).iou, bounded.iou);
  // A bad option is refused by name.
  o.max_turn_deg = 0;
  EXPECT_NE(o.Validate().message().find("max_turn_deg"), std::string::npos);
}

TEST(LoadShoeSilhouettes, SplitsARealShoeMaskByTheBoxes) {
  const std::string dir = ::testing::TempDir() + "/cover_masks";
  std::filesystem::create_directories(dir);
  cv::Mat mask = cv::Mat::zeros(100, 200, CV_8U);
  cv::rectangle(mask, cv::Rect(10, 10, 50, 40), cv::Scalar(255), cv::FILLED);
  cv::rectangle(mask, cv::Rect(100, 20, 60, 50), cv::Scalar(255), cv::FILLED);
  ASSERT_TRUE(cv::imwrite(dir + "/shoes.png", mask));
  dataset::Dataset ds;
  ds.root = dir;
  dataset::ImageAnnotation im;
  im.width = 200, im.height = 100;
  im.shoe_mask = "shoes.png";
  for (const geometry::Box2f& b : {geometry::Box2f{8, 8, 60, 45}, geometry::Box2f{95, 15, 70, 60}}) {
    dataset::ShoeAnnotation s;
    s.box_px = b;
    im.shoes.push_back(s);
  }
  auto sil = evaluation::LoadShoeSilhouettes(ds, im);
  ASSERT_TRUE(sil.ok()) << sil.status();
  ASSERT_EQ(sil->size(), 2u);
  EXPECT_EQ(cv::countNonZero((*sil)[0]), 50 * 40);
  EXPECT_EQ(cv::countNonZero((*sil)[1]), 60 * 50);
  im.shoe_mask = "missing.png";
  auto missing = evaluation::LoadShoeSilhouettes(ds, im);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("missing.png"), std::string::npos);
}

}  // namespace
}  // namespace vton::core
