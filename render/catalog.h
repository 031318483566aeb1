#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/shoe/shoe_model.h"

namespace vton::render {

struct CatalogVariant {
  std::string id;
  std::string name;
};

// One shoe of assets/shoes/catalog.json (what ListAssets serves).
struct CatalogEntry {
  std::string id;
  std::string name;
  std::string path;                 // absolute path of the .glb / .gltf
  core::shoe::Side native_side = core::shoe::Side::kRight;  // the side the file models
  std::vector<CatalogVariant> variants;  // in KHR_materials_variants order
  std::string default_variant;
  std::string credit;               // attribution to show with it (may be empty)
  // Aligns the file's space to the canonical model space of its native side (the space
  // of assets/keypoints): p_canonical = canonical_from_asset * p_asset.
  Eigen::Matrix4d canonical_from_asset = Eigen::Matrix4d::Identity();

  int VariantIndex(const std::string& variant_id) const;  // -1 if unknown
};

// Reads the catalog; relative file paths are relative to the catalog's folder. Errors
// name the entry and the field.
absl::StatusOr<std::vector<CatalogEntry>> LoadShoeCatalog(const std::string& path);
absl::Status SaveShoeCatalog(const std::vector<CatalogEntry>& entries, const std::string& path);

}  // namespace vton::render
