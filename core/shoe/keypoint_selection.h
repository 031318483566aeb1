#pragma once

#include <Eigen/Core>
#include <vector>

#include "absl/status/statusor.h"

namespace vton::core::shoe {

// How well a 3D point set constrains PnP (paper §3.4, Table 2): the singular values of
// the centred J x 3 point matrix (largest first) and their ratio, the condition number.
// A small condition number is desired.
struct Conditioning {
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();
  double condition_number = 0;
};
Conditioning ComputeConditioning(const std::vector<Eigen::Vector3d>& points);

// Unit directions spread evenly over the sphere (Fibonacci lattice).
std::vector<Eigen::Vector3d> SphereDirections(int count);

struct KeypointSelectionOptions {
  int count = 40;
  // Viewpoints (whole sphere) used to keep many points visible from any view.
  int view_samples = 256;
  // A point counts as visible from direction d when normal . d > this (a back-face
  // test; self-occlusion by concave parts is not modelled).
  double visibility_cos = 0.15;
  // Spread: each step considers candidates at least this fraction of the current
  // farthest-point distance away from the chosen set.
  double spread_fraction = 0.6;
  // Weight of visibility gain against the condition number when scoring a candidate.
  double visibility_weight = 0.5;
  absl::Status Validate() const;
};

struct KeypointSelection {
  std::vector<int> candidate_indices;   // into the candidate list, in selection order
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;
  Conditioning conditioning;
  int min_visible = 0;       // fewest points visible over the sampled views
  double mean_visible = 0;   // average over the sampled views
};

// Greedy selection on candidate surface points with unit normals: start at the point
// farthest from the centroid; then, among candidates far from those chosen (spread),
// add the one that best lowers the condition number of the centred set while adding
// visibility to the views that see the fewest chosen points. Deterministic.
absl::StatusOr<KeypointSelection> SelectKeypoints(const std::vector<Eigen::Vector3d>& candidates,
                                                  const std::vector<Eigen::Vector3d>& normals,
                                                  const KeypointSelectionOptions& options);

// Candidate surface points with outward unit normals.
struct SurfaceCandidates {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;
};

// Points on the surface of a centred axis-aligned box of the given size (the paper's
// "cube"), on a grid of `step`. Empty for a non-positive step or size.
SurfaceCandidates BoxSurfaceCandidates(const Eigen::Vector3d& size, double step);

}  // namespace vton::core::shoe
