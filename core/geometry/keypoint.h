#pragma once

#include <Eigen/Core>
#include <vector>

namespace vton::core::geometry {

// One keypoint found in an image, with how sure the finder is of it: KeyPointLoc's
// heatmap peak, carried through the tracker to the result. The container says which
// image's pixels `px` is in (frame pixels everywhere but inside KeyPointLoc's decoding).
struct Keypoint2d {
  Eigen::Vector2d px = Eigen::Vector2d::Zero();
  double confidence = 0;  // [0, 1]
};

// The positions and the confidences apart, for numeric code that takes them so (PnP's
// points and weights, a filter's state vector).
inline std::vector<Eigen::Vector2d> Positions(const std::vector<Keypoint2d>& keypoints) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(keypoints.size());
  for (const Keypoint2d& k : keypoints) out.push_back(k.px);
  return out;
}
inline std::vector<double> Confidences(const std::vector<Keypoint2d>& keypoints) {
  std::vector<double> out;
  out.reserve(keypoints.size());
  for (const Keypoint2d& k : keypoints) out.push_back(k.confidence);
  return out;
}

}  // namespace vton::core::geometry
