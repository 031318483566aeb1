#include "core/shoe/keypoint_selection.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace vton::core::shoe {

Conditioning ComputeConditioning(const std::vector<Eigen::Vector3d>& points) {
  Conditioning c;
  if (points.size() < 3) {  // fewer than 3 points span no volume
    c.condition_number = std::numeric_limits<double>::infinity();
    return c;
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::MatrixX3d a(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) a.row(i) = (points[i] - mean).transpose();
  Eigen::JacobiSVD<Eigen::MatrixX3d> svd(a);
  c.singular_values = svd.singularValues();
  c.condition_number = c.singular_values[2] > 0 ? c.singular_values[0] / c.singular_values[2]
                                                : std::numeric_limits<double>::infinity();
  return c;
}

std::vector<Eigen::Vector3d> SphereDirections(int count) {
  std::vector<Eigen::Vector3d> dirs;
  dirs.reserve(count);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < count; ++i) {
    const double y = 1.0 - 2.0 * (i + 0.5) / count;
    const double r = std::sqrt(std::max(0.0, 1.0 - y * y));
    dirs.emplace_back(r * std::cos(golden * i), y, r * std::sin(golden * i));
  }
  return dirs;
}

absl::Status KeypointSelectionOptions::Validate() const {
  if (count < 4) return absl::InvalidArgumentError(absl::StrCat("count = ", count, " < 4"));
  if (view_samples < 1) {
    return absl::InvalidArgumentError(absl::StrCat("view_samples = ", view_samples, " < 1"));
  }
  if (!(spread_fraction >= 0 && spread_fraction <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("spread_fraction = ", spread_fraction, " not in [0, 1]"));
  }
  return absl::OkStatus();
}

namespace {

// Running sums of a point set so that the centred scatter of "set + one candidate" is
// cheap: S = sum p p^T - n mean mean^T.
struct Moments {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
  int n = 0;
  void Add(const Eigen::Vector3d& p) {
    sum += p;
    outer += p * p.transpose();
    ++n;
  }
  // Condition number (ratio of singular values = sqrt of eigenvalue ratio) with p added.
  double ConditionWith(const Eigen::Vector3d& p) const {
    const int m = n + 1;
    const Eigen::Vector3d s = sum + p;
    const Eigen::Matrix3d scatter = outer + p * p.transpose() - s * s.transpose() / m;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
    const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
    if (ev[0] <= 1e-18) return std::numeric_limits<double>::infinity();
    return std::sqrt(ev[2] / ev[0]);
  }
};

}  // namespace

absl::StatusOr<KeypointSelection> SelectKeypoints(const std::vector<Eigen::Vector3d>& candidates,
                                                  const std::vector<Eigen::Vector3d>& normals,
                                                  const KeypointSelectionOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (candidates.size() != normals.size()) {
    return absl::InvalidArgumentError(absl::StrCat("candidates (", candidates.size(),
                                                   ") and normals (", normals.size(),
                                                   ") differ in size"));
  }
  const int n = static_cast<int>(candidates.size());
  if (n < options.count) {
    return absl::InvalidArgumentError(
        absl::StrCat("only ", n, " candidates for count = ", options.count));
  }
  const std::vector<Eigen::Vector3d> views = SphereDirections(options.view_samples);
  const int nv = static_cast<int>(views.size());
  // visible[c * nv + v]
  std::vector<uint8_t> visible(static_cast<size_t>(n) * nv);
  for (int c = 0; c < n; ++c) {
    for (int v = 0; v < nv; ++v) {
      visible[static_cast<size_t>(c) * nv + v] = normals[c].dot(views[v]) > options.visibility_cos;
    }
  }

  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : candidates) centroid += p;
  centroid /= n;

  KeypointSelection out;
  std::vector<double> dist(n, std::numeric_limits<double>::infinity());
  std::vector<int> view_count(nv, 0);
  std::vector<bool> taken(n, false);
  Moments moments;
  auto take = [&](int c) {
    taken[c] = true;
    out.candidate_indices.push_back(c);
    moments.Add(candidates[c]);
    for (int v = 0; v < nv; ++v) view_count[v] += visible[static_cast<size_t>(c) * nv + v];
    for (int k = 0; k < n; ++k) dist[k] = std::min(dist[k], (candidates[k] - candidates[c]).norm());
  };

  int first = 0;
  for (int c = 1; c < n; ++c) {
    if ((candidates[c] - centroid).norm() > (candidates[first] - centroid).norm() + 1e-12) first = c;
  }
  take(first);

  while (static_cast<int>(out.candidate_indices.size()) < options.count) {
    double max_dist = 0;
    for (int c = 0; c < n; ++c) {
      if (!taken[c]) max_dist = std::max(max_dist, dist[c]);
    }
    if (max_dist <= 0) return absl::InvalidArgumentError("candidates contain too few distinct points");
    std::vector<int> pool;
    for (int c = 0; c < n; ++c) {
      if (!taken[c] && dist[c] >= options.spread_fraction * max_dist - 1e-12) pool.push_back(c);
    }
    // Visibility gain: views that see few chosen points count more.
    std::vector<double> gain(pool.size(), 0), cond(pool.size(), 0);
    double max_gain = 0, min_cond = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < pool.size(); ++k) {
      const int c = pool[k];
      for (int v = 0; v < nv; ++v) {
        if (visible[static_cast<size_t>(c) * nv + v]) gain[k] += 1.0 / (1.0 + view_count[v]);
      }
      cond[k] = moments.n >= 2 ? moments.ConditionWith(candidates[c]) : 1.0;
      max_gain = std::max(max_gain, gain[k]);
      if (std::isfinite(cond[k])) min_cond = std::min(min_cond, cond[k]);
    }
    int best = pool[0];
    double best_score = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < pool.size(); ++k) {
      const double cond_term = std::isfinite(min_cond) && std::isfinite(cond[k])
                                   ? cond[k] / min_cond
                                   : (std::isfinite(cond[k]) ? 1.0 : 2.0);
      const double vis_term = max_gain > 0 ? gain[k] / max_gain : 0.0;
      // Farther candidates win ties, which keeps the greedy farthest-point spread.
      const double score = cond_term - options.visibility_weight * vis_term -
                           1e-6 * dist[pool[k]] / max_dist;
      if (score < best_score) {
        best_score = score;
        best = pool[k];
      }
    }
    take(best);
  }

  for (int c : out.candidate_indices) {
    out.points.push_back(candidates[c]);
    out.normals.push_back(normals[c]);
  }
  out.conditioning = ComputeConditioning(out.points);
  out.min_visible = *std::min_element(view_count.begin(), view_count.end());
  double total = 0;
  for (int c : view_count) total += c;
  out.mean_visible = total / nv;
  return out;
}

SurfaceCandidates BoxSurfaceCandidates(const Eigen::Vector3d& size, double step) {
  SurfaceCandidates out;
  if (!(step > 0) || !size.allFinite() || !(size.minCoeff() > 0) || size.maxCoeff() / step > 1e4) {
    return out;  // nothing to sample
  }
  const Eigen::Vector3d half = 0.5 * size;
  Eigen::Vector3i cells;
  for (int a = 0; a < 3; ++a) cells[a] = std::max(1, static_cast<int>(std::lround(size[a] / step)));
  for (int i = 0; i <= cells[0]; ++i) {
    for (int j = 0; j <= cells[1]; ++j) {
      for (int k = 0; k <= cells[2]; ++k) {
        const Eigen::Vector3i idx(i, j, k);
        Eigen::Vector3d p, nrm = Eigen::Vector3d::Zero();
        bool on_surface = false;
        for (int a = 0; a < 3; ++a) {
          p[a] = -half[a] + size[a] * idx[a] / cells[a];
          if (idx[a] == 0) nrm[a] = -1, on_surface = true;
          if (idx[a] == cells[a]) nrm[a] = 1, on_surface = true;
        }
        if (!on_surface) continue;
        out.points.push_back(p);
        out.normals.push_back(nrm.normalized());
      }
    }
  }
  return out;
}

}  // namespace vton::core::shoe
