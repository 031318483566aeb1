#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/shoe/keypoint_selection.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::shoe {

// The J = 40 fixed keypoints of the canonical shoe (paper §3.4) in model space of the
// LEFT shoe, metres. Every later stage (dataset writer, training, KeyPointLoc decoding,
// PnP) reads them from assets/keypoints/canonical_shoe_40.json in this order.
struct CanonicalKeypoints {
  std::vector<std::string> names;
  std::vector<Eigen::Vector3d> positions;  // model space, left shoe
  std::vector<Eigen::Vector3d> normals;    // outward unit normals, left shoe

  int size() const { return static_cast<int>(positions.size()); }
  // Positions for a shoe side: a right shoe is the left one mirrored in z.
  std::vector<Eigen::Vector3d> PositionsFor(Side side) const;
  std::vector<Eigen::Vector3d> NormalsFor(Side side) const;
  Conditioning conditioning() const { return ComputeConditioning(positions); }
};

inline constexpr int kNumKeypoints = 40;

// Runs the selection on the canonical mesh ("canonical" of the procedural catalog).
absl::StatusOr<CanonicalKeypoints> SelectCanonicalKeypoints(
    const KeypointSelectionOptions& options = {});

// The shipped file format (JSON, documented in assets/keypoints/README.md).
absl::StatusOr<CanonicalKeypoints> LoadCanonicalKeypoints(const std::string& path);
absl::Status SaveCanonicalKeypoints(const CanonicalKeypoints& keypoints, const std::string& path);

}  // namespace vton::core::shoe
