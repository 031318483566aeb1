#include "render/catalog.h"

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace vton::render {

int CatalogEntry::VariantIndex(const std::string& variant_id) const {
  for (size_t i = 0; i < variants.size(); ++i) {
    if (variants[i].id == variant_id) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<std::vector<CatalogEntry>> LoadShoeCatalog(const std::string& path) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ | cv::FileStorage::FORMAT_JSON);
    if (!fs.isOpened()) return absl::NotFoundError(absl::StrCat("catalog '", path, "' cannot be opened"));
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    std::vector<CatalogEntry> out;
    std::set<std::string> ids;
    int i = 0;
    for (const cv::FileNode& a : fs["assets"]) {
      CatalogEntry e;
      a["id"] >> e.id;
      a["name"] >> e.name;
      std::string file, side;
      a["file"] >> file;
      a["native_side"] >> side;
      a["default_variant"] >> e.default_variant;
      a["credit"] >> e.credit;
      const std::string where = absl::StrCat(path, ": assets[", i, "] ('", e.id, "')");
      if (e.id.empty() || !ids.insert(e.id).second) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": id is empty or repeated"));
      }
      if (side != "left" && side != "right") {
        return absl::InvalidArgumentError(absl::StrCat(where, ": native_side = '", side, "' (left or right)"));
      }
      e.native_side = side == "left" ? core::shoe::Side::kLeft : core::shoe::Side::kRight;
      e.path = (dir / file).string();
      if (file.empty() || !std::filesystem::exists(e.path)) {
        return absl::NotFoundError(absl::StrCat(where, ": file '", e.path, "' does not exist"));
      }
      for (const cv::FileNode& v : a["variants"]) {
        CatalogVariant cv_;
        v["id"] >> cv_.id;
        v["name"] >> cv_.name;
        e.variants.push_back(cv_);
      }
      if (e.variants.empty() || e.VariantIndex(e.default_variant) < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": default_variant '", e.default_variant, "' is not one of its variants"));
      }
      std::vector<double> m;
      a["canonical_from_asset"] >> m;
      if (m.size() != 16) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": canonical_from_asset needs 16 numbers"));
      }
      for (int k = 0; k < 16; ++k) e.canonical_from_asset(k % 4, k / 4) = m[k];
      out.push_back(std::move(e));
      ++i;
    }
    if (out.empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": no assets"));
    return out;
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("catalog '", path, "' is not valid JSON: ", e.what()));
  }
}

absl::Status SaveShoeCatalog(const std::vector<CatalogEntry>& entries, const std::string& path) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  out << "{\n  \"format\": \"vton-shoe-catalog/1\",\n"
      << "  \"description\": \"Shoes the server can render (ListAssets). file: relative to this "
         "folder. native_side: the side the file models. canonical_from_asset: 4x4 column-major, "
         "aligns the file to the canonical shoe of assets/keypoints (model space, metres). "
         "Written by vton-catalog.\",\n  \"assets\": [\n";
  for (size_t i = 0; i < entries.size(); ++i) {
    const CatalogEntry& e = entries[i];
    out << "    {\"id\": \"" << e.id << "\", \"name\": \"" << e.name << "\", \"file\": \""
        << std::filesystem::relative(e.path, dir).string() << "\", \"native_side\": \""
        << core::shoe::SideName(e.native_side) << "\",\n     \"variants\": [";
    for (size_t v = 0; v < e.variants.size(); ++v) {
      out << (v ? ", " : "") << "{\"id\": \"" << e.variants[v].id << "\", \"name\": \"" << e.variants[v].name << "\"}";
    }
    out << "], \"default_variant\": \"" << e.default_variant << "\",\n     \"credit\": \"" << e.credit
        << "\",\n     \"canonical_from_asset\": [";
    for (int k = 0; k < 16; ++k) out << (k ? ", " : "") << absl::StrFormat("%.6g", e.canonical_from_asset(k % 4, k / 4));
    out << "]}" << (i + 1 < entries.size() ? "," : "") << "\n";
  }
  out << "  ]\n}\n";
  if (!out) return absl::DataLossError(absl::StrCat("writing '", path, "' failed"));
  return absl::OkStatus();
}

}  // namespace vton::render
