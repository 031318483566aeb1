#include "core/shoe/canonical_keypoints.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <opencv2/core.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace vton::core::shoe {

std::vector<Eigen::Vector3d> CanonicalKeypoints::PositionsFor(Side side) const {
  std::vector<Eigen::Vector3d> out = positions;
  if (side == Side::kRight) {
    for (auto& p : out) p.z() = -p.z();
  }
  return out;
}

std::vector<Eigen::Vector3d> CanonicalKeypoints::NormalsFor(Side side) const {
  std::vector<Eigen::Vector3d> out = normals;
  if (side == Side::kRight) {
    for (auto& n : out) n.z() = -n.z();
  }
  return out;
}

namespace {

std::string NameFor(int index, const Eigen::Vector3f& p, const Eigen::Vector2f& uv) {
  const char* part = uv.y() <= 0.0f ? "sole_bottom" : (uv.y() < 0.1f ? "sole_edge" : "upper");
  // Left shoe: lateral (outer) side at -z (see shoe_model.h).
  const char* side = std::abs(p.z()) < 0.012f ? "centre" : (p.z() < 0 ? "lateral" : "medial");
  return absl::StrFormat("kp%02d_%s_%s_%02d", index, part, side,
                         static_cast<int>(std::lround(99 * uv.x())));
}

}  // namespace

absl::StatusOr<CanonicalKeypoints> SelectCanonicalKeypoints(
    const KeypointSelectionOptions& options) {
  const ShoeParams& params = ProceduralCatalog().front().params;
  absl::StatusOr<Mesh> mesh = BuildShoeMesh(params, Side::kLeft);
  if (!mesh.ok()) return mesh.status();
  std::vector<Eigen::Vector3d> candidates, normals;
  for (size_t i = 0; i < mesh->vertices.size(); ++i) {
    candidates.push_back(mesh->vertices[i].cast<double>());
    normals.push_back(mesh->normals[i].cast<double>());
  }
  absl::StatusOr<KeypointSelection> sel = SelectKeypoints(candidates, normals, options);
  if (!sel.ok()) return sel.status();
  CanonicalKeypoints out;
  for (size_t k = 0; k < sel->candidate_indices.size(); ++k) {
    const int v = sel->candidate_indices[k];
    out.names.push_back(NameFor(static_cast<int>(k), mesh->vertices[v], mesh->uvs[v]));
    out.positions.push_back(sel->points[k]);
    out.normals.push_back(sel->normals[k]);
  }
  return out;
}

absl::StatusOr<CanonicalKeypoints> LoadCanonicalKeypoints(const std::string& path) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ | cv::FileStorage::FORMAT_JSON);
    if (!fs.isOpened()) {
      return absl::NotFoundError(absl::StrCat("keypoints file '", path, "' cannot be opened"));
    }
    const cv::FileNode list = fs["keypoints"];
    if (list.type() != cv::FileNode::SEQ) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": field 'keypoints' is missing or not a list"));
    }
    CanonicalKeypoints out;
    std::set<std::string> seen;
    int index = 0;
    for (const cv::FileNode& kp : list) {
      std::vector<double> xyz, nrm;
      kp["position_m"] >> xyz;
      kp["normal"] >> nrm;
      std::string name;
      kp["name"] >> name;
      if (xyz.size() != 3 || nrm.size() != 3) {
        return absl::InvalidArgumentError(absl::StrCat(
            path, ": keypoints[", index, "] needs 3-vectors 'position_m' and 'normal'"));
      }
      for (double v : xyz) {
        if (!std::isfinite(v) || std::abs(v) > 1.0) {
          return absl::InvalidArgumentError(absl::StrCat(
              path, ": keypoints[", index, "].position_m has value ", v, " (not within 1 m)"));
        }
      }
      if (name.empty() || !seen.insert(name).second) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": keypoints[", index, "].name '", name, "' is empty or repeated"));
      }
      out.names.push_back(name);
      out.positions.emplace_back(xyz[0], xyz[1], xyz[2]);
      out.normals.push_back(Eigen::Vector3d(nrm[0], nrm[1], nrm[2]).normalized());
      ++index;
    }
    if (out.size() != kNumKeypoints) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": has ", out.size(),
                                                     " keypoints, expected ", kNumKeypoints));
    }
    return out;
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not valid keypoints JSON: ", e.what()));
  }
}

absl::Status SaveCanonicalKeypoints(const CanonicalKeypoints& kps, const std::string& path) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
  const Conditioning c = kps.conditioning();
  out << "{\n"
      << "  \"format\": \"vton-canonical-keypoints/1\",\n"
      << "  \"description\": \"The fixed keypoints of the canonical shoe (paper sec. 3.4). "
         "Model space of the LEFT shoe in metres: origin at the sole's centre, +x toe, +y up, "
         "+z the wearer's right (a left shoe's arch side). A right shoe uses the same points with z negated. Written by "
         "vton-keypoints --write; read by every stage in this order.\",\n"
      << "  \"side\": \"left\",\n"
      << "  \"units\": \"m\",\n"
      << absl::StrFormat("  \"singular_values_mm\": [%.3f, %.3f, %.3f],\n",
                         1000 * c.singular_values[0], 1000 * c.singular_values[1],
                         1000 * c.singular_values[2])
      << absl::StrFormat("  \"condition_number\": %.4f,\n", c.condition_number)
      << "  \"keypoints\": [\n";
  for (int i = 0; i < kps.size(); ++i) {
    const auto& p = kps.positions[i];
    const auto& n = kps.normals[i];
    out << absl::StrFormat(
        "    {\"index\": %d, \"name\": \"%s\", \"position_m\": [%.6f, %.6f, %.6f], "
        "\"normal\": [%.4f, %.4f, %.4f]}%s\n",
        i, kps.names[i], p.x(), p.y(), p.z(), n.x(), n.y(), n.z(), i + 1 < kps.size() ? "," : "");
  }
  out << "  ]\n}\n";
  if (!out) return absl::DataLossError(absl::StrCat("writing '", path, "' failed"));
  return absl::OkStatus();
}

}  // namespace vton::core::shoe
