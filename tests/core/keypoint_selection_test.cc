#include <gtest/gtest.h>

#include "core/shoe/canonical_keypoints.h"
#include "core/shoe/keypoint_selection.h"

namespace vton::core::shoe {
namespace {

const std::string kShippedKeypoints = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";

TEST(Conditioning, PaperCubeRow) {
  // Paper Table 2, cube with 8 keypoints: the corners of a centred 6 x 4 x 2 box.
  std::vector<Eigen::Vector3d> corners;
  for (int i = 0; i < 8; ++i) corners.emplace_back(i & 1 ? 3 : -3, i & 2 ? 2 : -2, i & 4 ? 1 : -1);
  const Conditioning c = ComputeConditioning(corners);
  EXPECT_NEAR(c.singular_values[0], 8.485, 5e-4);
  EXPECT_NEAR(c.singular_values[1], 5.657, 5e-4);
  EXPECT_NEAR(c.singular_values[2], 2.828, 5e-4);
  EXPECT_NEAR(c.condition_number, 3.000, 5e-4);
}

TEST(Conditioning, IsTranslationInvariant) {
  std::vector<Eigen::Vector3d> pts = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}, {0, 0, 3}, {1, 1, 1}};
  const Conditioning a = ComputeConditioning(pts);
  for (auto& p : pts) p += Eigen::Vector3d(10, -5, 7);
  EXPECT_LT((ComputeConditioning(pts).singular_values - a.singular_values).norm(), 1e-9);
}

TEST(Conditioning, FewerThanThreePointsIsInfinitelyIllConditioned) {
  EXPECT_TRUE(std::isinf(ComputeConditioning({{0, 0, 0}, {1, 0, 0}}).condition_number));
  EXPECT_TRUE(BoxSurfaceCandidates({6, 4, 2}, 0.0).points.empty());
}

TEST(SelectKeypoints, BeatsTheBoxCornersAndSpreads) {
  const SurfaceCandidates box = BoxSurfaceCandidates({6, 4, 2}, 1.0);
  KeypointSelectionOptions o;
  o.count = 8;
  auto sel = SelectKeypoints(box.points, box.normals, o);
  ASSERT_TRUE(sel.ok()) << sel.status();
  EXPECT_EQ(sel->points.size(), 8u);
  EXPECT_LT(sel->conditioning.condition_number, 3.0);  // better conditioned than the corners
}

TEST(SelectKeypoints, RejectsBadInput) {
  KeypointSelectionOptions o;
  o.count = 10;
  EXPECT_FALSE(SelectKeypoints({{0, 0, 0}}, {{0, 1, 0}}, o).ok());
  EXPECT_FALSE(SelectKeypoints({{0, 0, 0}, {1, 0, 0}}, {{0, 1, 0}}, o).ok());
}

TEST(CanonicalKeypoints, ShippedFileMatchesTheSelection) {
  auto shipped = LoadCanonicalKeypoints(kShippedKeypoints);
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  auto fresh = SelectCanonicalKeypoints();
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  ASSERT_EQ(shipped->size(), kNumKeypoints);
  ASSERT_EQ(fresh->size(), kNumKeypoints);
  for (int i = 0; i < kNumKeypoints; ++i) {
    EXPECT_EQ(shipped->names[i], fresh->names[i]);
    EXPECT_LT((shipped->positions[i] - fresh->positions[i]).norm(), 2e-6)
        << "keypoint " << i << ": regenerate with vton-keypoints --write " << kShippedKeypoints;
  }
}

TEST(CanonicalKeypoints, ManyVisibleFromEveryView) {
  auto kps = LoadCanonicalKeypoints(kShippedKeypoints);
  ASSERT_TRUE(kps.ok());
  const auto views = SphereDirections(512);
  int fewest = kNumKeypoints;
  for (const auto& d : views) {
    int visible = 0;
    for (const auto& n : kps->normals) visible += n.dot(d) > 0.15;
    fewest = std::min(fewest, visible);
  }
  EXPECT_GE(fewest, 8);  // PnP needs 6; keep margin for occlusion by the leg
  EXPECT_LT(kps->conditioning().condition_number, 3.0);
}

TEST(CanonicalKeypoints, RightShoeIsMirrored) {
  auto kps = LoadCanonicalKeypoints(kShippedKeypoints);
  ASSERT_TRUE(kps.ok());
  const auto right = kps->PositionsFor(Side::kRight);
  for (int i = 0; i < kps->size(); ++i) {
    EXPECT_EQ(right[i].z(), -kps->positions[i].z());
    EXPECT_EQ(right[i].x(), kps->positions[i].x());
  }
}

TEST(CanonicalKeypoints, LoadReportsBadFiles) {
  auto missing = LoadCanonicalKeypoints("/nonexistent/kp.json");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  const std::string path = testing::TempDir() + "/bad_kp.json";
  FILE* f = fopen(path.c_str(), "w");
  fputs("{\"keypoints\": [{\"name\": \"a\", \"position_m\": [0, 0], \"normal\": [0, 1, 0]}]}", f);
  fclose(f);
  auto bad = LoadCanonicalKeypoints(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("keypoints[0]"), std::string::npos) << bad.status();
}

}  // namespace
}  // namespace vton::core::shoe
