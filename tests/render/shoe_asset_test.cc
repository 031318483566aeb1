#include "render/shoe_asset.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "render/catalog.h"

namespace vton::render {
namespace {

const std::string kCatalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json";

TEST(ShoeAsset, LoadsTheThirdPartySneakerWithItsVariants) {
  auto shoe = LoadGltfShoe(VTON_SOURCE_DIR "/assets/shoes/materials_variants_shoe/MaterialsVariantsShoe.gltf");
  ASSERT_TRUE(shoe.ok()) << shoe.status();
  EXPECT_EQ(shoe->variants, (std::vector<std::string>{"midnight", "beach", "street"}));
  ASSERT_EQ(shoe->primitives.size(), 1u);
  EXPECT_EQ(shoe->primitives[0].positions.size(), 13540u);
  EXPECT_EQ(shoe->primitives[0].variant_materials.size(), 3u);
  const PbrMaterial& m = shoe->materials[0];
  EXPECT_FALSE(m.base_color.empty());
  EXPECT_FALSE(m.normal.empty());
  EXPECT_FALSE(m.metallic_roughness.empty());
  EXPECT_EQ(m.base_color.cols, 1024);
  // The root node's transform is baked in: about 0.30 m long, sole at y = 0.
  float xmin = 1, xmax = -1, ymin = 1;
  for (const auto& p : shoe->primitives[0].positions) {
    xmin = std::min(xmin, p.x()), xmax = std::max(xmax, p.x()), ymin = std::min(ymin, p.y());
  }
  EXPECT_NEAR(xmax - xmin, 0.298, 0.003);
  EXPECT_NEAR(ymin, 0.0, 0.002);
}

TEST(ShoeAsset, CatalogHasSixProceduralShoesAndTheSneaker) {
  auto catalog = LoadShoeCatalog(kCatalog);
  ASSERT_TRUE(catalog.ok()) << catalog.status();
  EXPECT_GE(catalog->size(), 6u);
  int credited = 0;
  for (const CatalogEntry& e : *catalog) {
    auto shoe = LoadGltfShoe(e.path);
    ASSERT_TRUE(shoe.ok()) << e.id << ": " << shoe.status();
    ASSERT_EQ(shoe->variants.size(), e.variants.size()) << e.id;
    for (size_t v = 0; v < e.variants.size(); ++v) EXPECT_EQ(shoe->variants[v], e.variants[v].id) << e.id;
    credited += !e.credit.empty();
    // Aligned: after canonical_from_asset the sole is at y = 0 and the length ~0.29 m.
    float xmin = 1e9f, xmax = -1e9f, ymin = 1e9f;
    for (const auto& p : shoe->primitives) {
      for (const auto& v : p.positions) {
        const Eigen::Vector3d q = (e.canonical_from_asset * v.cast<double>().homogeneous()).head<3>();
        xmin = std::min(xmin, float(q.x())), xmax = std::max(xmax, float(q.x())), ymin = std::min(ymin, float(q.y()));
      }
    }
    EXPECT_NEAR(ymin, 0.0, 0.003) << e.id;
    EXPECT_GT(xmax - xmin, 0.24) << e.id;
    EXPECT_LT(xmax - xmin, 0.33) << e.id;
  }
  EXPECT_EQ(credited, 1);  // the CC BY sneaker carries its credit
}

TEST(ShoeAsset, BadFilesAreClearErrors) {
  auto r = LoadGltfShoe("/nonexistent/shoe.glb");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("/nonexistent/shoe.glb"), std::string::npos);
  EXPECT_EQ(LoadShoeCatalog("/nonexistent/catalog.json").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace vton::render
