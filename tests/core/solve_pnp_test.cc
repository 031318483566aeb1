#include "core/pose/solve_pnp.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

#include "core/shoe/canonical_keypoints.h"
#include "tests/core/pnp_fixture.h"

namespace vton::core::pose {
namespace {

using geometry::RotationErrorDeg;

std::vector<Eigen::Vector3d> ModelPoints() {
  auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  EXPECT_TRUE(kps.ok()) << kps.status();
  return kps.ok() ? kps->positions : std::vector<Eigen::Vector3d>{};
}

double TranslationErrorRel(const geometry::Rigid3d& a, const geometry::Rigid3d& b) {
  return (a.translation - b.translation).norm() / b.translation.norm();
}

struct Case {
  const char* name;
  PnpOptions options;
};

std::vector<Case> AllMethods() {
  PnpOptions sq;
  PnpOptions ep;
  ep.init = PnpInit::kEpnp;
  PnpOptions dlt_refined;
  dlt_refined.init = PnpInit::kDlt;
  PnpOptions dlt_paper;
  dlt_paper.init = PnpInit::kDlt;
  dlt_paper.refine = false;
  dlt_paper.ransac = false;
  return {{"sqpnp+ransac+lm", sq}, {"epnp+ransac+lm", ep}, {"dlt+ransac+lm", dlt_refined},
          {"dlt (paper)", dlt_paper}};
}

TEST(SolvePnp, NoiseFreeWholeSphere) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 200, 7);
  for (const Case& c : AllMethods()) {
    double worst_rot = 0, worst_trans = 0;
    for (const auto& v : views) {
      auto r = SolvePnp(model, v.keypoints_px, {}, testing::PhoneCamera(), c.options);
      ASSERT_TRUE(r.ok()) << c.name << ": " << r.status();
      worst_rot = std::max(worst_rot, RotationErrorDeg(r->cam_from_model.rotation,
                                                       v.cam_from_model.rotation));
      worst_trans = std::max(worst_trans, TranslationErrorRel(r->cam_from_model, v.cam_from_model));
    }
    EXPECT_LT(worst_rot, 0.05) << c.name;
    EXPECT_LT(worst_trans, 0.001) << c.name;
  }
}

// EPnP alone (ours in Eigen: RANSAC's hypotheses) on noise-free views: exact from all 40
// points and from minimal-ish samples of 6, as OpenCV's is; and with 1 px of noise on all
// 40 no worse than OpenCV's EPnP (the same algorithm) by more than a hair.
TEST(SolvePnp, EigenEpnpIsExactAndMatchesOpenCv) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 200, 5);
  PnpOptions bare;
  bare.init = PnpInit::kEpnp;
  bare.refine = false;
  bare.ransac = false;
  std::mt19937 rng(9);
  double worst_rot = 0, worst_rot6 = 0;
  for (const auto& v : views) {
    auto r = SolvePnp(model, v.keypoints_px, {}, testing::PhoneCamera(), bare);
    ASSERT_TRUE(r.ok()) << r.status();
    worst_rot = std::max(worst_rot, RotationErrorDeg(r->cam_from_model.rotation, v.cam_from_model.rotation));
    // Six random points (the rest weightless): still exact unless nearly coplanar.
    std::vector<double> w(model.size(), 0.0);
    std::vector<int> idx(model.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::shuffle(idx.begin(), idx.end(), rng);
    for (int k = 0; k < 6; ++k) w[idx[k]] = 1.0;
    auto r6 = SolvePnp(model, v.keypoints_px, w, testing::PhoneCamera(), bare);
    if (r6.ok()) {
      worst_rot6 = std::max(worst_rot6, RotationErrorDeg(r6->cam_from_model.rotation, v.cam_from_model.rotation));
    }
  }
  EXPECT_LT(worst_rot, 1e-4);
  EXPECT_LT(worst_rot6, 0.01);

  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<double> ours, theirs;
  cv::Mat k_cv;
  cv::eigen2cv(testing::PhoneCamera().K(), k_cv);
  for (const auto& v : views) {
    std::vector<Eigen::Vector2d> px = v.keypoints_px;
    for (auto& p : px) p += Eigen::Vector2d(noise(rng), noise(rng));
    auto r = SolvePnp(model, px, {}, testing::PhoneCamera(), bare);
    ASSERT_TRUE(r.ok()) << r.status();
    ours.push_back(RotationErrorDeg(r->cam_from_model.rotation, v.cam_from_model.rotation));
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (size_t i = 0; i < model.size(); ++i) {
      obj.emplace_back(model[i].x(), model[i].y(), model[i].z());
      img.emplace_back(px[i].x(), px[i].y());
    }
    cv::Mat rvec, tvec;
    ASSERT_TRUE(cv::solvePnP(obj, img, k_cv, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_EPNP));
    const Eigen::Vector3d aa(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2));
    theirs.push_back(RotationErrorDeg(geometry::QuaternionFromAngleAxis(aa), v.cam_from_model.rotation));
  }
  std::sort(ours.begin(), ours.end());
  std::sort(theirs.begin(), theirs.end());
  EXPECT_LT(ours[ours.size() / 2], theirs[theirs.size() / 2] * 1.05 + 0.01)
      << "median rotation error, ours " << ours[ours.size() / 2] << " deg, OpenCV's " << theirs[theirs.size() / 2];
}

// Stated bound: with 2 px Gaussian noise on every keypoint and 20 % of the keypoints
// replaced by uniform outliers anywhere in the frame, the refined solver (RANSAC + LM)
// keeps the median rotation error under 1.5 deg and the 95th percentile under 4 deg,
// with translation errors under 2 % / 5 %, over the whole sphere of views.
TEST(SolvePnp, NoiseAndOutliersStayBounded) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 300, 11);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 2.0);
  std::uniform_real_distribution<double> u(0, 640), vv(0, 480);
  std::vector<double> rot, trans;
  for (const auto& view : views) {
    std::vector<Eigen::Vector2d> px = view.keypoints_px;
    std::vector<int> idx(px.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::shuffle(idx.begin(), idx.end(), rng);
    for (auto& p : px) p += Eigen::Vector2d(noise(rng), noise(rng));
    for (size_t k = 0; k < px.size() / 5; ++k) px[idx[k]] = {u(rng), vv(rng)};
    auto r = SolvePnp(model, px, {}, testing::PhoneCamera());
    ASSERT_TRUE(r.ok()) << r.status();
    rot.push_back(RotationErrorDeg(r->cam_from_model.rotation, view.cam_from_model.rotation));
    trans.push_back(TranslationErrorRel(r->cam_from_model, view.cam_from_model));
  }
  auto pct = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(q * (v.size() - 1))];
  };
  EXPECT_LT(pct(rot, 0.5), 1.5);
  EXPECT_LT(pct(rot, 0.95), 4.0);
  EXPECT_LT(pct(trans, 0.5), 0.02);
  EXPECT_LT(pct(trans, 0.95), 0.05);
  RecordProperty("median_rot_deg", std::to_string(pct(rot, 0.5)));
}

// Tracking: the previous frame's pose (a few degrees and millimetres off) explains the
// keypoints, so it replaces RANSAC and the result is as accurate as RANSAC's; a wrong
// prior (turned half around) either refines onto the true pose or is ignored for
// RANSAC: either way the pose is right.
TEST(SolvePnp, APriorPoseReplacesRansacOnlyWhenItExplainsTheKeypoints) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 100, 17);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 1.5);
  int from_prior = 0;
  for (const auto& view : views) {
    std::vector<Eigen::Vector2d> px = view.keypoints_px;
    for (auto& p : px) p += Eigen::Vector2d(noise(rng), noise(rng));
    for (int k = 0; k < 4; ++k) px[k * 9] += Eigen::Vector2d(60, -45);  // 10 % outliers
    geometry::Rigid3d near = view.cam_from_model;
    near.rotation = geometry::QuaternionFromAngleAxis(Eigen::Vector3d(0.02, -0.015, 0.01)) * near.rotation;
    near.translation += Eigen::Vector3d(0.003, -0.002, 0.004);
    auto tracked = SolvePnp(model, px, {}, testing::PhoneCamera(), {}, &near);
    auto fresh = SolvePnp(model, px, {}, testing::PhoneCamera());
    ASSERT_TRUE(tracked.ok() && fresh.ok());
    from_prior += tracked->from_prior;
    EXPECT_FALSE(fresh->from_prior);
    EXPECT_LT(RotationErrorDeg(tracked->cam_from_model.rotation, view.cam_from_model.rotation),
              RotationErrorDeg(fresh->cam_from_model.rotation, view.cam_from_model.rotation) + 0.5);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(tracked->inliers[k * 9], 0) << "outlier " << k * 9 << " kept";
    geometry::Rigid3d wrong = view.cam_from_model;  // turned half around: explains little
    wrong.rotation = geometry::QuaternionFromAngleAxis(Eigen::Vector3d(0, 3.0, 0)) * wrong.rotation;
    auto recovered = SolvePnp(model, px, {}, testing::PhoneCamera(), {}, &wrong);
    ASSERT_TRUE(recovered.ok());
    EXPECT_LT(RotationErrorDeg(recovered->cam_from_model.rotation, view.cam_from_model.rotation), 3.0);
  }
  EXPECT_GT(from_prior, 90);  // the near prior is taken for (nearly) every view
}

// ConsensusRms measures a pose as SolvePnp's own result does: the RMS of the keypoints
// within the threshold when at least 6 are (the outliers left out), else of all of them.
TEST(SolvePnp, ConsensusRmsIsTheSolvesOwnMeasure) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 40, 23);
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (const auto& view : views) {
    std::vector<Eigen::Vector2d> px = view.keypoints_px;
    for (auto& p : px) p += Eigen::Vector2d(noise(rng), noise(rng));
    for (int k = 0; k < 4; ++k) px[k * 9] += Eigen::Vector2d(60, -45);
    auto r = SolvePnp(model, px, {}, testing::PhoneCamera());
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_NEAR(ConsensusRms(model, px, {}, testing::PhoneCamera(), r->cam_from_model), r->rms_reprojection_px, 0.05);
    EXPECT_LT(r->rms_reprojection_px, 3.0) << "the outliers are not in it";
    // No consensus (every keypoint 20 px off): the RMS of them all.
    std::vector<Eigen::Vector2d> off = view.keypoints_px;
    for (size_t i = 0; i < off.size(); ++i) off[i] += Eigen::Vector2d(i % 2 ? 20 : -20, 0);
    EXPECT_NEAR(ConsensusRms(model, off, {}, testing::PhoneCamera(), view.cam_from_model), 20.0, 1e-6);
  }
}

// RANSAC's allocation-free sampler draws what std::discrete_distribution draws, for the
// same generator, including weights zeroed by earlier draws (sampling without
// replacement), so that replacing it changed no sample and no pose.
TEST(SolvePnp, RansacsSamplerDrawsWhatDiscreteDistributionDraws) {
  std::mt19937 weights_rng(3);
  std::uniform_real_distribution<double> conf(0.05, 1.0);
  std::vector<double> scratch;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> w(7 + trial % 34);
    for (double& v : w) v = conf(weights_rng);
    std::mt19937 a(trial), b(trial);
    for (int draw = 0; draw < 6; ++draw) {
      std::discrete_distribution<int> pick(w.begin(), w.end());
      const int want = pick(a);
      const int got = internal::WeightedDraw(w, b, scratch);
      ASSERT_EQ(got, want) << "trial " << trial << " draw " << draw;
      w[got] = 0;
    }
  }
}

TEST(SolvePnp, ConfidencesDownweightBadPoints) {
  const auto model = ModelPoints();
  const auto views = testing::SphereViews(model, 20, 5);
  PnpOptions no_ransac;
  no_ransac.ransac = false;
  no_ransac.huber_px = 0;
  for (const auto& view : views) {
    std::vector<Eigen::Vector2d> px = view.keypoints_px;
    std::vector<double> conf(px.size(), 1.0);
    for (int k = 0; k < 6; ++k) {  // 6 points shifted 25 px but flagged low-confidence
      px[k] += Eigen::Vector2d(25, -25);
      conf[k] = 0.001;
    }
    auto weighted = SolvePnp(model, px, conf, testing::PhoneCamera(), no_ransac);
    auto unweighted = SolvePnp(model, px, {}, testing::PhoneCamera(), no_ransac);
    ASSERT_TRUE(weighted.ok() && unweighted.ok());
    EXPECT_LT(RotationErrorDeg(weighted->cam_from_model.rotation, view.cam_from_model.rotation),
              RotationErrorDeg(unweighted->cam_from_model.rotation, view.cam_from_model.rotation));
  }
}

TEST(SolvePnp, ReportsOutliers) {
  const auto model = ModelPoints();
  auto view = testing::SphereViews(model, 1, 2).front();
  view.keypoints_px[3] += Eigen::Vector2d(80, 40);
  auto r = SolvePnp(model, view.keypoints_px, {}, testing::PhoneCamera());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->inliers[3], 0);
  EXPECT_EQ(r->num_inliers, 39);
  EXPECT_LT(r->rms_reprojection_px, 1e-6);
}

TEST(SolvePnp, DltRejectsCoplanarPoints) {
  std::vector<Eigen::Vector3d> plane;
  std::vector<Eigen::Vector2d> px;
  const auto k = testing::PhoneCamera();
  for (int i = 0; i < 12; ++i) {
    plane.emplace_back(0.03 * (i % 4), 0.0, 0.04 * (i / 4));
    px.push_back(geometry::Project(k, plane.back() + Eigen::Vector3d(0, 0.02, 0.8)));
  }
  auto r = SolveDlt(plane, px, {}, k);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("degenerate"), std::string::npos) << r.status();
}

TEST(SolvePnp, BadInputIsAClearError) {
  const auto model = ModelPoints();
  const auto view = testing::SphereViews(model, 1, 2).front();
  auto k = testing::PhoneCamera();
  // Sizes disagree.
  auto r = SolvePnp(model, {view.keypoints_px.begin(), view.keypoints_px.begin() + 10}, {}, k);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  // Too few confident keypoints.
  std::vector<double> conf(model.size(), 0.0);
  for (int i = 0; i < 5; ++i) conf[i] = 1.0;
  r = SolvePnp(model, view.keypoints_px, conf, k);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("only 5 keypoints"), std::string::npos) << r.status();
  // NaN keypoint and bad confidence name the index.
  auto px = view.keypoints_px;
  px[7].x() = std::nan("");
  EXPECT_NE(SolvePnp(model, px, {}, k).status().message().find("keypoints_px[7]"), std::string::npos);
  conf.assign(model.size(), 1.0);
  conf[2] = 1.5;
  EXPECT_NE(SolvePnp(model, view.keypoints_px, conf, k).status().message().find("confidences[2] = 1.5"),
            std::string::npos);
  // Bad intrinsics name the field.
  k.fy = -1;
  EXPECT_NE(SolvePnp(model, view.keypoints_px, {}, k).status().message().find("intrinsics.fy"),
            std::string::npos);
}

}  // namespace
}  // namespace vton::core::pose
