// vton-catalog: builds the shoe catalog in assets/shoes/: every procedural catalog shape
// as a .glb with three procedural colour variants, plus the third-party
// MaterialsVariantsShoe aligned to the canonical shoe, and catalog.json.
//
//   vton-catalog [--out DIR]     (default: assets/shoes of the source tree)
#include <filesystem>
#include <string>

#include "absl/strings/str_format.h"
#include "core/shoe/shoe_model.h"
#include "render/catalog.h"
#include "render/shoe_asset.h"
#include "tools/flags.h"

namespace shoe = vton::core::shoe;
namespace render = vton::render;

namespace {

struct Bounds {
  Eigen::Vector3f min{1e9f, 1e9f, 1e9f}, max{-1e9f, -1e9f, -1e9f};
  void Add(const Eigen::Vector3f& p) { min = min.cwiseMin(p), max = max.cwiseMax(p); }
};

// Similarity that maps the asset's bounding box onto the canonical shoe's: same length
// (uniform scale), sole at y = 0, centred in x and z like the canonical sole.
Eigen::Matrix4d AlignToCanonical(const Bounds& asset, const Bounds& canonical) {
  const double s = (canonical.max.x() - canonical.min.x()) / (asset.max.x() - asset.min.x());
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() *= s;
  const Eigen::Vector3d asset_ref(0.5 * (asset.min.x() + asset.max.x()), asset.min.y(),
                                  0.5 * (asset.min.z() + asset.max.z()));
  const Eigen::Vector3d canon_ref(0.5 * (canonical.min.x() + canonical.max.x()), canonical.min.y(),
                                  0.5 * (canonical.min.z() + canonical.max.z()));
  m.topRightCorner<3, 1>() = canon_ref - s * asset_ref;
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  std::string out_dir = VTON_SOURCE_DIR "/assets/shoes";
  // Read from the source tree whatever --out says.
  const std::string third_party = out_dir + "/materials_variants_shoe/MaterialsVariantsShoe.gltf";
  CLI::App app{
      "vton-catalog: builds the shoe catalog: every procedural catalog shape as a .glb with three\n"
      "procedural colour variants, plus the third-party MaterialsVariantsShoe aligned to the canonical\n"
      "shoe, and catalog.json."};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--out", out_dir, "where to write procedural/*.glb and catalog.json")->type_name("DIR");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  std::filesystem::create_directories(out_dir + "/procedural");
  // Three looks per shape: (upper, accent, sole) colours.
  struct Palette { const char* id; const char* name; Eigen::Vector3f upper, accent, sole; float rough; };
  const Palette palettes[][3] = {
      {{"white", "White", {0.92f, 0.92f, 0.90f}, {0.10f, 0.12f, 0.35f}, {0.95f, 0.95f, 0.92f}, 0.75f},
       {"black", "Black", {0.10f, 0.10f, 0.11f}, {0.85f, 0.85f, 0.85f}, {0.20f, 0.20f, 0.20f}, 0.6f},
       {"red", "Red", {0.75f, 0.10f, 0.10f}, {0.95f, 0.95f, 0.95f}, {0.92f, 0.92f, 0.90f}, 0.7f}},
      {{"navy", "Navy", {0.10f, 0.14f, 0.35f}, {0.95f, 0.75f, 0.10f}, {0.90f, 0.90f, 0.88f}, 0.7f},
       {"grey", "Grey", {0.55f, 0.56f, 0.58f}, {0.15f, 0.15f, 0.15f}, {0.30f, 0.30f, 0.30f}, 0.8f},
       {"green", "Green", {0.15f, 0.45f, 0.20f}, {0.95f, 0.95f, 0.90f}, {0.85f, 0.80f, 0.70f}, 0.75f}},
      {{"tan", "Tan leather", {0.62f, 0.42f, 0.24f}, {0.30f, 0.18f, 0.10f}, {0.25f, 0.15f, 0.08f}, 0.45f},
       {"brown", "Dark brown", {0.30f, 0.18f, 0.10f}, {0.15f, 0.09f, 0.05f}, {0.12f, 0.08f, 0.05f}, 0.4f},
       {"black", "Black leather", {0.06f, 0.06f, 0.06f}, {0.20f, 0.20f, 0.20f}, {0.08f, 0.08f, 0.08f}, 0.35f}},
  };
  std::vector<render::CatalogEntry> entries;
  int k = 0;
  for (const auto& shape : shoe::ProceduralCatalog()) {
    auto mesh = shoe::BuildShoeMesh(shape.params, shoe::Side::kRight);
    if (!mesh.ok()) {
      absl::FPrintF(stderr, "error: %s: %s\n", shape.id, mesh.status().ToString());
      return 1;
    }
    const bool leathery = shape.id == "loafer" || shape.id == "chelsea_boot" || shape.id == "pump";
    const Palette* pal = palettes[leathery ? 2 : (k++ % 2)];
    std::vector<render::ProceduralLook> looks;
    render::CatalogEntry e;
    for (int v = 0; v < 3; ++v) {
      looks.push_back({pal[v].id, pal[v].upper, pal[v].accent, pal[v].sole, pal[v].rough});
      e.variants.push_back({pal[v].id, pal[v].name});
    }
    e.id = shape.id;
    e.name = shape.name;
    e.path = out_dir + "/procedural/" + shape.id + ".glb";
    e.native_side = shoe::Side::kRight;
    e.default_variant = pal[0].id;
    if (auto s = render::WriteProceduralGlb(*mesh, looks, e.path); !s.ok()) {
      absl::FPrintF(stderr, "error: %s\n", s.ToString());
      return 1;
    }
    absl::PrintF("wrote %-48s %zu triangles, variants %s/%s/%s, %.0f KB\n", e.path, mesh->triangles.size(),
                 pal[0].id, pal[1].id, pal[2].id, std::filesystem::file_size(e.path) / 1024.0);
    entries.push_back(e);
  }

  auto canonical = shoe::BuildShoeMesh(shoe::ProceduralCatalog().front().params, shoe::Side::kRight);
  auto third = render::LoadGltfShoe(third_party);
  if (!third.ok() || !canonical.ok()) {
    absl::FPrintF(stderr, "error: %s\n", third.status().ToString());
    return 1;
  }
  Bounds cb, ab;
  for (const auto& v : canonical->vertices) cb.Add(v);
  for (const auto& p : third->primitives) {
    for (const auto& v : p.positions) ab.Add(v);
  }
  render::CatalogEntry mvs;
  mvs.id = "materials_variants_shoe";
  mvs.name = "Materials Variants Shoe (sneaker)";
  mvs.path = third_party;
  mvs.native_side = shoe::Side::kRight;  // +x toe, +y up, lateral side at +z: a right shoe
  for (const auto& v : third->variants) mvs.variants.push_back({v, v});
  mvs.default_variant = mvs.variants.empty() ? "" : mvs.variants.front().id;
  mvs.credit = "Materials Variants Shoe \xC2\xA9 2020 Shopify, Inc., CC BY 4.0";
  mvs.canonical_from_asset = AlignToCanonical(ab, cb);
  absl::PrintF("aligned %s: %.0f x %.0f x %.0f mm, scale %.3f to the canonical length\n", mvs.id,
               1000 * (ab.max.x() - ab.min.x()), 1000 * (ab.max.y() - ab.min.y()), 1000 * (ab.max.z() - ab.min.z()),
               mvs.canonical_from_asset(0, 0));
  entries.push_back(mvs);
  const std::string catalog = out_dir + "/catalog.json";
  if (auto s = render::SaveShoeCatalog(entries, catalog); !s.ok()) {
    absl::FPrintF(stderr, "error: %s\n", s.ToString());
    return 1;
  }
  absl::PrintF("wrote %s: %zu assets\n", catalog, entries.size());
  return 0;
}
