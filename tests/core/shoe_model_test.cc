#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <set>

#include "core/shoe/shoe_model.h"

namespace vton::core::shoe {
namespace {

double SignedVolume(const Mesh& m) {
  double v = 0;
  for (const auto& t : m.triangles) {
    v += m.vertices[t[0]].cast<double>().dot(
             m.vertices[t[1]].cast<double>().cross(m.vertices[t[2]].cast<double>())) / 6.0;
  }
  return v;
}

TEST(ShoeModel, CanonicalShoeIsInModelSpace) {
  auto mesh = BuildShoeMesh(ShoeParams{}, Side::kLeft);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const auto b = mesh->Bounds();
  // +x toe: length along x; +y up from the sole at y = 0 (toe spring lifts the toe).
  EXPECT_NEAR(b.max.x() - b.min.x(), 0.280 + 2 * 0.006, 0.004);
  EXPECT_NEAR(b.min.y(), 0.0, 1e-6);
  EXPECT_GT(b.max.y(), 0.09);
  EXPECT_NEAR(0.5 * (b.max.x() + b.min.x()), 0.0, 0.002);  // origin at the sole's centre
  EXPECT_EQ(mesh->vertices.size(), mesh->normals.size());
  EXPECT_EQ(mesh->triangles.size(), mesh->triangle_parts.size());
  // Triangles wind outward: a (nearly closed) outward mesh has positive volume.
  EXPECT_GT(SignedVolume(*mesh), 0.0);
}

TEST(ShoeModel, LeftIsWiderOnTheLateralSideAtTheArch) {
  auto mesh = BuildShoeMesh(ShoeParams{}, Side::kLeft);
  ASSERT_TRUE(mesh.ok());
  // A left shoe's lateral side is -z (the wearer's left; see shoe_model.h).
  float lateral = 0, medial = 0;  // extent in z near the arch (x ~ -0.02)
  for (const auto& v : mesh->vertices) {
    if (std::abs(v.x() + 0.02f) < 0.01f) {
      lateral = std::max(lateral, -v.z());
      medial = std::max(medial, v.z());
    }
  }
  EXPECT_GT(lateral, medial + 0.005f);
}

TEST(ShoeModel, RightIsTheLeftMirroredInZ) {
  auto left = BuildShoeMesh(ShoeParams{}, Side::kLeft);
  auto right = BuildShoeMesh(ShoeParams{}, Side::kRight);
  ASSERT_TRUE(left.ok() && right.ok());
  ASSERT_EQ(left->vertices.size(), right->vertices.size());
  for (size_t i = 0; i < left->vertices.size(); ++i) {
    EXPECT_EQ(left->vertices[i].x(), right->vertices[i].x());
    EXPECT_EQ(left->vertices[i].z(), -right->vertices[i].z());
  }
  EXPECT_NEAR(SignedVolume(*left), SignedVolume(*right), 1e-9);  // still wound outward
}

TEST(ShoeModel, CatalogShapesAreClearlyDifferent) {
  const auto& catalog = ProceduralCatalog();
  ASSERT_GE(catalog.size(), 5u);
  EXPECT_EQ(catalog.front().id, "canonical");
  std::set<std::string> ids;
  std::vector<Eigen::Vector3f> sizes;
  for (const auto& shape : catalog) {
    EXPECT_TRUE(ids.insert(shape.id).second) << shape.id;
    auto mesh = BuildShoeMesh(shape.params, Side::kLeft);
    ASSERT_TRUE(mesh.ok()) << shape.id << ": " << mesh.status();
    sizes.push_back(mesh->Bounds().sizes());
  }
  // Every pair differs by >= 8 % in length, height or width.
  for (size_t a = 0; a < sizes.size(); ++a) {
    for (size_t b = a + 1; b < sizes.size(); ++b) {
      const Eigen::Vector3f rel =
          (sizes[a] - sizes[b]).cwiseAbs().cwiseQuotient(sizes[a].cwiseMax(sizes[b]));
      EXPECT_GT(rel.maxCoeff(), 0.08f) << catalog[a].id << " vs " << catalog[b].id;
    }
  }
}

TEST(ShoeModel, BadParamsNameTheField) {
  ShoeParams p;
  p.heel_height = std::nan("");
  auto mesh = BuildShoeMesh(p, Side::kLeft);
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.status().message().find("heel_height"), std::string::npos);
  p = ShoeParams{};
  p.length = 2.0;
  EXPECT_NE(BuildShoeMesh(p, Side::kLeft).status().message().find("length = 2"), std::string::npos);
}

}  // namespace
}  // namespace vton::core::shoe
