#include "core/pose/solve_pnp.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

#include "absl/strings/str_cat.h"

namespace vton::core::pose {

using geometry::Intrinsics;
using geometry::Rigid3d;

const char* PnpInitName(PnpInit init) {
  switch (init) {
    case PnpInit::kSqpnp: return "sqpnp";
    case PnpInit::kEpnp: return "epnp";
    case PnpInit::kDlt: return "dlt";
  }
  return "?";
}

absl::Status PnpOptions::Validate() const {
  if (ransac_sample_size < 6) {
    return absl::InvalidArgumentError(
        absl::StrCat("pnp.ransac_sample_size = ", ransac_sample_size, " (must be >= 6)"));
  }
  if (!(ransac_threshold_px > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("pnp.ransac_threshold_px = ", ransac_threshold_px, " (must be > 0)"));
  }
  if (!(prior_min_inlier_share > 0 && prior_min_inlier_share <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("pnp.prior_min_inlier_share = ", prior_min_inlier_share, " (must be in (0, 1])"));
  }
  if (!(ransac_confidence > 0 && ransac_confidence < 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("pnp.ransac_confidence = ", ransac_confidence, " (must be in (0, 1))"));
  }
  if (ransac_max_iterations < 1 || lm_max_iterations < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pnp.ransac_max_iterations = ", ransac_max_iterations,
        ", lm_max_iterations = ", lm_max_iterations, " (must be >= 1 and >= 0)"));
  }
  if (!(huber_px >= 0) || !(min_confidence >= 0 && min_confidence <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("pnp.huber_px = ", huber_px,
                                                   ", min_confidence = ", min_confidence,
                                                   " (must be >= 0 and in [0, 1])"));
  }
  return absl::OkStatus();
}

namespace {

struct Problem {
  const std::vector<Eigen::Vector3d>& x;  // model points
  const std::vector<Eigen::Vector2d>& u;  // pixels
  std::vector<double> w;                  // confidences (0 = unused)
  const Intrinsics& k;
};

// A point in the camera to pixels.
Eigen::Vector2d ProjectCamPx(const Intrinsics& k, const Eigen::Vector3d& c) {
  return {k.fx * c.x() / c.z() + k.cx, k.fy * c.y() / c.z() + k.cy};
}

// RANSAC calls this 40 times per hypothesis: the point is moved into the camera once.
double ReprojError(const Problem& pr, const Rigid3d& pose, int i) {
  const Eigen::Vector3d c = pose * pr.x[i];
  if (c.z() <= 1e-9) return std::numeric_limits<double>::infinity();
  return (ProjectCamPx(pr.k, c) - pr.u[i]).norm();
}

absl::StatusOr<Rigid3d> SolveOpenCv(const Problem& pr, const std::vector<int>& idx, PnpInit init) {
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (int i : idx) {
    obj.emplace_back(pr.x[i].x(), pr.x[i].y(), pr.x[i].z());
    img.emplace_back(pr.u[i].x(), pr.u[i].y());
  }
  cv::Mat k_cv;
  cv::eigen2cv(pr.k.K(), k_cv);
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(obj, img, k_cv, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_SQPNP)) {
      return absl::InvalidArgumentError(
          absl::StrCat(PnpInitName(init), " found no pose for ", idx.size(), " points"));
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(PnpInitName(init), " failed: ", e.what()));
  }
  const Eigen::Vector3d aa(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2));
  const Eigen::Vector3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!aa.allFinite() || !t.allFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(PnpInitName(init), " returned a non-finite pose"));
  }
  return Rigid3d(geometry::QuaternionFromAngleAxis(aa), t);
}

// The mean of the model points idx (not empty).
Eigen::Vector3d Centroid(const Problem& pr, const std::vector<int>& idx) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : idx) mean += pr.x[i];
  return mean / static_cast<double>(idx.size());
}

// EPnP (Lepetit, Moreno-Noguer & Fua, IJCV 2009) in Eigen, after OpenCV's epnp.cpp:
// four control points from the model points' principal axes, each point a barycentric
// combination of them, the control points in the camera as a combination of the four
// smallest eigenvectors of M^T M (12 x 12), its weights (betas) from the control points'
// distances (three approximations, each polished by Gauss-Newton), then Procrustes; the
// solution that reprojects best wins. On normalized image points, unweighted. RANSAC
// draws up to 100 of these per shoe, so it matters that this costs a few microseconds,
// not OpenCV's ~30 (its SVDs, Mat allocations and input checks).
absl::StatusOr<Rigid3d> SolveEpnp(const Problem& pr, const std::vector<int>& idx) {
  const int n = static_cast<int>(idx.size());
  if (n < 4) return absl::InvalidArgumentError(absl::StrCat("epnp needs >= 4 points, got ", n));
  // Control points: the centroid and one along each principal axis.
  const Eigen::Vector3d mean = Centroid(pr, idx);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : idx) cov += (pr.x[i] - mean) * (pr.x[i] - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> pca(cov);
  if (!(pca.eigenvalues()(0) > 1e-10 * std::max(pca.eigenvalues()(2), 1e-30))) {
    return absl::InvalidArgumentError("epnp: the points are coplanar or collinear");
  }
  std::array<Eigen::Vector3d, 4> cw;
  cw[0] = mean;
  Eigen::Matrix3d cc;  // columns: control point k+1 - control point 0
  for (int k = 0; k < 3; ++k) {
    cc.col(k) = std::sqrt(pca.eigenvalues()(k) / n) * pca.eigenvectors().col(k);
    cw[k + 1] = mean + cc.col(k);
  }
  const Eigen::Matrix3d cc_inv = cc.inverse();
  // Barycentric coordinates and M (two rows per point, normalized image coordinates).
  std::vector<Eigen::Vector4d> alphas(n);
  Eigen::Matrix<double, 12, 12> mtm = Eigen::Matrix<double, 12, 12>::Zero();
  for (int r = 0; r < n; ++r) {
    const int i = idx[r];
    const Eigen::Vector3d a = cc_inv * (pr.x[i] - mean);
    alphas[r] << 1 - a.sum(), a.x(), a.y(), a.z();
    const double xn = (pr.u[i].x() - pr.k.cx) / pr.k.fx, yn = (pr.u[i].y() - pr.k.cy) / pr.k.fy;
    Eigen::Matrix<double, 2, 12> m = Eigen::Matrix<double, 2, 12>::Zero();
    for (int j = 0; j < 4; ++j) {
      m(0, 3 * j) = alphas[r](j);
      m(0, 3 * j + 2) = -alphas[r](j) * xn;
      m(1, 3 * j + 1) = alphas[r](j);
      m(1, 3 * j + 2) = -alphas[r](j) * yn;
    }
    mtm.noalias() += m.transpose() * m;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 12, 12>> null(mtm);
  if (null.info() != Eigen::Success) return absl::InvalidArgumentError("epnp: eigen decomposition failed");
  const Eigen::Matrix<double, 12, 4> v = null.eigenvectors().leftCols<4>();  // smallest first
  // L (6 x 10) and rho: the six control-point distances in the model and as quadratic
  // forms in the betas (b11 b12 b22 b13 b23 b33 b14 b24 b34 b44).
  constexpr int kPairs[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  Eigen::Matrix<double, 6, 10> l;
  Eigen::Matrix<double, 6, 1> rho;
  for (int p = 0; p < 6; ++p) {
    const int a = kPairs[p][0], b = kPairs[p][1];
    std::array<Eigen::Vector3d, 4> d;
    for (int k = 0; k < 4; ++k) d[k] = v.col(k).segment<3>(3 * a) - v.col(k).segment<3>(3 * b);
    l.row(p) << d[0].dot(d[0]), 2 * d[0].dot(d[1]), d[1].dot(d[1]), 2 * d[0].dot(d[2]), 2 * d[1].dot(d[2]),
        d[2].dot(d[2]), 2 * d[0].dot(d[3]), 2 * d[1].dot(d[3]), 2 * d[2].dot(d[3]), d[3].dot(d[3]);
    rho(p) = (cw[a] - cw[b]).squaredNorm();
  }
  // Least squares through the normal equations: these systems are tiny (6 x 3..5) and
  // well scaled, and a QR of each cost more than the rest of the solve.
  auto lstsq = [](const auto& a, const auto& b) { return (a.transpose() * a).ldlt().solve(a.transpose() * b).eval(); };
  auto gauss_newton = [&](Eigen::Vector4d beta) {
    for (int it = 0; it < 5; ++it) {
      Eigen::Matrix<double, 6, 4> a;
      Eigen::Matrix<double, 6, 1> e;
      for (int p = 0; p < 6; ++p) {
        const auto& q = l.row(p);
        const double b0 = beta(0), b1 = beta(1), b2 = beta(2), b3 = beta(3);
        a(p, 0) = 2 * q(0) * b0 + q(1) * b1 + q(3) * b2 + q(6) * b3;
        a(p, 1) = q(1) * b0 + 2 * q(2) * b1 + q(4) * b2 + q(7) * b3;
        a(p, 2) = q(3) * b0 + q(4) * b1 + 2 * q(5) * b2 + q(8) * b3;
        a(p, 3) = q(6) * b0 + q(7) * b1 + q(8) * b2 + 2 * q(9) * b3;
        e(p) = rho(p) - (q(0) * b0 * b0 + q(1) * b0 * b1 + q(2) * b1 * b1 + q(3) * b0 * b2 + q(4) * b1 * b2 +
                         q(5) * b2 * b2 + q(6) * b0 * b3 + q(7) * b1 * b3 + q(8) * b2 * b3 + q(9) * b3 * b3);
      }
      const Eigen::Vector4d step = lstsq(a, e);
      if (!step.allFinite()) break;
      beta += step;
    }
    return beta;
  };
  // The three approximations of the betas, as OpenCV computes them: the paper's N = 4
  // (linearized, four betas from b11 b12 b13 b14), N = 2 and N = 3.
  std::vector<Eigen::Vector4d> betas;
  {
    Eigen::Matrix<double, 6, 4> a;
    a << l.col(0), l.col(1), l.col(3), l.col(6);
    const Eigen::Vector4d b4 = lstsq(a, rho);
    if (b4(0) != 0) {
      const double b0 = std::sqrt(std::abs(b4(0))), sgn = b4(0) < 0 ? -1 : 1;
      betas.push_back(Eigen::Vector4d(b0, sgn * b4(1) / b0, sgn * b4(2) / b0, sgn * b4(3) / b0));
    }
  }
  {
    const Eigen::Vector3d b3 = lstsq(l.leftCols<3>().eval(), rho);
    double b0 = std::sqrt(std::abs(b3(0)));
    const double b1 = (b3(0) < 0) == (b3(2) < 0) ? std::sqrt(std::abs(b3(2))) : 0.0;
    if (b3(1) < 0) b0 = -b0;
    betas.push_back(Eigen::Vector4d(b0, b1, 0, 0));
  }
  {
    const Eigen::Matrix<double, 5, 1> b5 = lstsq(l.leftCols<5>().eval(), rho);
    double b0 = std::sqrt(std::abs(b5(0)));
    const double b1 = (b5(0) < 0) == (b5(2) < 0) ? std::sqrt(std::abs(b5(2))) : 0.0;
    if (b5(1) < 0) b0 = -b0;
    if (b0 != 0) betas.push_back(Eigen::Vector4d(b0, b1, b5(3) / b0, 0));
  }
  std::optional<Rigid3d> best;
  double best_err = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector4d& b0 : betas) {
    const Eigen::Vector4d beta = gauss_newton(b0);
    if (!beta.allFinite()) continue;
    const Eigen::Matrix<double, 12, 1> ccs = v * beta;
    std::vector<Eigen::Vector3d> pc(n);
    double z = 0;
    for (int r = 0; r < n; ++r) {
      pc[r] = Eigen::Vector3d::Zero();
      for (int j = 0; j < 4; ++j) pc[r] += alphas[r](j) * ccs.segment<3>(3 * j);
      z += pc[r].z();
    }
    if (z < 0) {  // the points in front of the camera
      for (auto& p : pc) p = -p;
    }
    // Procrustes (Kabsch): R, t with pc = R x + t.
    Eigen::Vector3d pc0 = Eigen::Vector3d::Zero();
    for (const auto& p : pc) pc0 += p;
    pc0 /= n;
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    for (int r = 0; r < n; ++r) h += (pc[r] - pc0) * (pr.x[idx[r]] - mean).transpose();
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    const Eigen::Matrix3d rot = svd.matrixU() * d * svd.matrixV().transpose();
    const Eigen::Vector3d t = pc0 - rot * mean;
    if (!rot.allFinite() || !t.allFinite()) continue;
    const Rigid3d pose = Rigid3d::FromRotationMatrix(rot, t);
    // A point behind the camera costs a large finite error, so that such a solution is
    // still ranked (and kept when it is the only one) rather than thrown away.
    double err = 0;
    for (int i : idx) err += std::min(ReprojError(pr, pose, i), 1e6);
    if (err < best_err) best_err = err, best = pose;
  }
  if (!best) return absl::InvalidArgumentError(absl::StrCat("epnp found no pose for ", n, " points"));
  return *best;
}

absl::StatusOr<Rigid3d> SolveDltIdx(const Problem& pr, const std::vector<int>& idx) {
  const int n = static_cast<int>(idx.size());
  if (n < 6) return absl::InvalidArgumentError(absl::StrCat("dlt needs >= 6 points, got ", n));
  // Hartley normalization of the 3D points: centroid at 0, mean distance sqrt(3).
  const Eigen::Vector3d mean = Centroid(pr, idx);
  double spread = 0;
  for (int i : idx) spread += (pr.x[i] - mean).norm();
  spread /= n;
  if (spread <= 1e-12) return absl::InvalidArgumentError("dlt: the 3D points coincide");
  const double s = std::sqrt(3.0) / spread;
  // Normalized image points x = K^-1 u.
  Eigen::MatrixXd a(2 * n, 12);
  for (int r = 0; r < n; ++r) {
    const int i = idx[r];
    const Eigen::Vector3d xm = s * (pr.x[i] - mean);
    const double xn = (pr.u[i].x() - pr.k.cx) / pr.k.fx;
    const double yn = (pr.u[i].y() - pr.k.cy) / pr.k.fy;
    const double sw = std::sqrt(std::max(pr.w[i], 1e-6));
    Eigen::Matrix<double, 1, 4> xh(xm.x(), xm.y(), xm.z(), 1.0);
    a.row(2 * r) << sw * xh, Eigen::Matrix<double, 1, 4>::Zero(), -sw * xn * xh;
    a.row(2 * r + 1) << Eigen::Matrix<double, 1, 4>::Zero(), sw * xh, -sw * yn * xh;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  // A second (near-)null vector means the 12 unknowns are not determined: coplanar or
  // collinear points.
  if (svd.singularValues()(10) < 1e-9 * svd.singularValues()(0)) {
    return absl::InvalidArgumentError("dlt: degenerate point configuration (coplanar points?)");
  }
  const Eigen::VectorXd p = svd.matrixV().col(11);
  Eigen::Matrix<double, 3, 4> pn;
  pn << p.segment<4>(0).transpose(), p.segment<4>(4).transpose(), p.segment<4>(8).transpose();
  // Undo the normalization: X_norm = s (X - mean)  =>  P = Pn * T.
  Eigen::Matrix4d t_norm = Eigen::Matrix4d::Identity();
  t_norm.topLeftCorner<3, 3>() *= s;
  t_norm.topRightCorner<3, 1>() = -s * mean;
  Eigen::Matrix<double, 3, 4> pm = pn * t_norm;
  Eigen::Matrix3d m = pm.leftCols<3>();
  if (m.determinant() < 0) {
    pm = -pm;
    m = -m;
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd_m(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const double scale = svd_m.singularValues().mean();
  if (scale <= 1e-12) return absl::InvalidArgumentError("dlt: degenerate point configuration");
  const Eigen::Matrix3d r = svd_m.matrixU() * svd_m.matrixV().transpose();  // det > 0: det(m) > 0
  const Eigen::Vector3d t = pm.col(3) / scale;
  return Rigid3d::FromRotationMatrix(r, t);
}

absl::StatusOr<Rigid3d> InitialSolve(const Problem& pr, const std::vector<int>& idx, PnpInit init) {
  if (init == PnpInit::kDlt) return SolveDltIdx(pr, idx);
  if (init == PnpInit::kEpnp) return SolveEpnp(pr, idx);
  return SolveOpenCv(pr, idx, init);
}

// Levenberg-Marquardt on sum_i w_i * rho(|pi(R X_i + t) - u_i|^2), rho Huber (IRLS).
// Rotation updated on the left by exp([d omega]x), translation additively.
struct Refined {
  Rigid3d cam_from_model;
  int iterations = 0;
};

Refined Refine(const Problem& pr, const std::vector<int>& idx, Rigid3d pose, int max_iter,
               double huber_px) {
  auto cost_of = [&](const Rigid3d& p) {
    double c = 0;
    for (int i : idx) {
      const Eigen::Vector3d cam = p * pr.x[i];
      if (cam.z() <= 1e-9) return std::numeric_limits<double>::infinity();
      const double e = (ProjectCamPx(pr.k, cam) - pr.u[i]).norm();
      const double rho =
          (huber_px > 0 && e > huber_px) ? 2 * huber_px * e - huber_px * huber_px : e * e;
      c += pr.w[i] * rho;
    }
    return c;
  };
  double lambda = 1e-3;
  double cost = cost_of(pose);
  int it = 0;
  bool converged = false;
  for (; it < max_iter && !converged; ++it) {
    Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (int i : idx) {
      const Eigen::Vector3d rx = pose.rotation * pr.x[i];
      const Eigen::Vector3d c = rx + pose.translation;
      if (c.z() <= 1e-9) continue;  // behind the camera: no gradient (cost_of rejects such poses)
      const double iz = 1.0 / c.z();
      const Eigen::Vector2d r(pr.k.fx * c.x() * iz + pr.k.cx - pr.u[i].x(),
                              pr.k.fy * c.y() * iz + pr.k.cy - pr.u[i].y());
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << pr.k.fx * iz, 0, -pr.k.fx * c.x() * iz * iz, 0, pr.k.fy * iz,
          -pr.k.fy * c.y() * iz * iz;
      Eigen::Matrix3d skew;
      skew << 0, -rx.z(), rx.y(), rx.z(), 0, -rx.x(), -rx.y(), rx.x(), 0;
      Eigen::Matrix<double, 2, 6> j;
      j.leftCols<3>() = -dproj * skew;
      j.rightCols<3>() = dproj;
      const double e = r.norm();
      const double robust = (huber_px > 0 && e > huber_px) ? huber_px / e : 1.0;
      const double wi = pr.w[i] * robust;
      h += wi * j.transpose() * j;
      g += wi * j.transpose() * r;
    }
    bool improved = false;
    for (int tries = 0; tries < 8; ++tries) {
      Eigen::Matrix<double, 6, 6> hd = h;
      hd.diagonal() += lambda * (h.diagonal().array() + 1e-9).matrix();
      const Eigen::Matrix<double, 6, 1> delta = -hd.ldlt().solve(g);
      if (!delta.allFinite()) break;
      Rigid3d next(geometry::QuaternionFromAngleAxis(delta.head<3>()) * pose.rotation,
                   pose.translation + delta.tail<3>());
      const double next_cost = cost_of(next);
      if (next_cost < cost) {
        const double rel = (cost - next_cost) / std::max(cost, 1e-30);
        pose = next;
        cost = next_cost;
        lambda = std::max(lambda * 0.3, 1e-9);
        improved = true;
        converged = rel < 1e-12 || delta.norm() < 1e-12;
        break;
      }
      lambda *= 10;
    }
    if (!improved) break;
  }
  return {pose, it};
}

double WeightedRms(const Problem& pr, const std::vector<int>& idx, const Rigid3d& pose) {
  double num = 0, den = 0;
  for (int i : idx) {
    const double e = ReprojError(pr, pose, i);
    num += pr.w[i] * e * e;
    den += pr.w[i];
  }
  return den > 0 ? std::sqrt(num / den) : 0.0;
}

}  // namespace

double ConsensusRms(const std::vector<Eigen::Vector3d>& points_model, const std::vector<Eigen::Vector2d>& keypoints_px,
                    const std::vector<double>& confidences, const Intrinsics& intrinsics, const Rigid3d& cam_from_model,
                    const PnpOptions& options) {
  const size_t n = std::min(points_model.size(), keypoints_px.size());
  Problem pr{points_model, keypoints_px, std::vector<double>(n, 1.0), intrinsics};
  std::vector<int> usable, within;
  for (size_t i = 0; i < n; ++i) {
    const double c = confidences.empty() ? 1.0 : (i < confidences.size() ? confidences[i] : 0.0);
    pr.w[i] = c;
    if (!(c >= options.min_confidence && c > 0)) continue;
    usable.push_back(static_cast<int>(i));
    if (ReprojError(pr, cam_from_model, static_cast<int>(i)) < options.ransac_threshold_px) within.push_back(static_cast<int>(i));
  }
  return WeightedRms(pr, within.size() >= 6 ? within : usable, cam_from_model);
}

absl::StatusOr<Rigid3d> SolveDlt(const std::vector<Eigen::Vector3d>& points_model,
                                 const std::vector<Eigen::Vector2d>& keypoints_px,
                                 const std::vector<double>& weights,
                                 const Intrinsics& intrinsics) {
  PnpOptions options;
  options.init = PnpInit::kDlt;
  options.refine = false;
  options.ransac = false;
  options.min_confidence = 0;
  absl::StatusOr<PnpResult> r =
      SolvePnp(points_model, keypoints_px, weights, intrinsics, options);
  if (!r.ok()) return r.status();
  return r->cam_from_model;
}

namespace internal {

// One draw of std::discrete_distribution<int>(w) from rng, as libstdc++ computes it (the
// weights normalized by their sum, their partial sums with the last set to 1, the first
// not below a canonical double), without its two vectors per draw: RANSAC made six of
// those per hypothesis. `cumulative` is scratch. tests/core/solve_pnp_test.cc checks that
// the draws are std::discrete_distribution's.
int WeightedDraw(const std::vector<double>& w, std::mt19937& rng, std::vector<double>& cumulative) {
  // libstdc++ draws nothing for fewer than two weights; RANSAC never asks (> 6, not all zero).
  if (w.size() < 2) return 0;
  const double sum = std::accumulate(w.begin(), w.end(), 0.0);
  if (!(sum > 0)) return 0;
  cumulative.resize(w.size());
  double running = 0;
  for (size_t i = 0; i < w.size(); ++i) cumulative[i] = running += w[i] / sum;
  cumulative.back() = 1.0;
  const double p = std::generate_canonical<double, std::numeric_limits<double>::digits>(rng);
  return static_cast<int>(std::lower_bound(cumulative.begin(), cumulative.end(), p) - cumulative.begin());
}

}  // namespace internal

absl::StatusOr<PnpResult> SolvePnp(const std::vector<Eigen::Vector3d>& points_model,
                                   const std::vector<Eigen::Vector2d>& keypoints_px,
                                   const std::vector<double>& confidences,
                                   const Intrinsics& intrinsics, const PnpOptions& options,
                                   const Rigid3d* prior) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = intrinsics.Validate(); !s.ok()) return s;
  const size_t n = points_model.size();
  if (keypoints_px.size() != n || (!confidences.empty() && confidences.size() != n)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pnp: ", n, " model points but ", keypoints_px.size(), " keypoints and ",
        confidences.size(), " confidences"));
  }
  Problem pr{points_model, keypoints_px, std::vector<double>(n, 1.0), intrinsics};
  std::vector<int> usable;
  for (size_t i = 0; i < n; ++i) {
    const double c = confidences.empty() ? 1.0 : confidences[i];
    if (!std::isfinite(c) || c < 0 || c > 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("pnp: confidences[", i, "] = ", c, " (must be in [0, 1])"));
    }
    if (!points_model[i].allFinite() || !keypoints_px[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("pnp: keypoints_px[", i, "] or points_model[", i, "] is not finite"));
    }
    pr.w[i] = c;
    if (c >= options.min_confidence && c > 0) usable.push_back(static_cast<int>(i));
  }
  if (usable.size() < 6) {
    return absl::FailedPreconditionError(
        absl::StrCat("pnp: only ", usable.size(), " keypoints with confidence >= ",
                     options.min_confidence, " (need 6)"));
  }

  PnpResult result;
  std::vector<int> inliers = usable;
  // Tracking: the previous pose, moved by a robust (Huber) refinement onto this frame's
  // keypoints, is the hypothesis when it then explains most of them.
  std::optional<Rigid3d> from_prior;
  if (prior && prior->translation.allFinite() && prior->rotation.coeffs().allFinite() && prior->translation.z() > 0 &&
      options.prior_min_inlier_share < 1) {
    const Rigid3d moved = Refine(pr, usable, *prior, options.lm_max_iterations, options.huber_px).cam_from_model;
    std::vector<int> in;
    double in_w = 0, total_w = 0;
    for (int i : usable) {
      total_w += pr.w[i];
      if (ReprojError(pr, moved, i) < options.ransac_threshold_px) {
        in.push_back(i);
        in_w += pr.w[i];
      }
    }
    if (in.size() >= 6 && in_w >= options.prior_min_inlier_share * total_w) {
      inliers = std::move(in);
      from_prior = moved;
      result.from_prior = true;
    }
  }
  if (!result.from_prior && options.ransac && usable.size() > static_cast<size_t>(options.ransac_sample_size)) {
    std::mt19937 rng(options.ransac_seed);
    std::vector<double> sample_w;
    for (int i : usable) sample_w.push_back(pr.w[i]);
    double total_w = std::accumulate(sample_w.begin(), sample_w.end(), 0.0);
    double best_score = -1;
    std::vector<int> best_inliers;
    int max_iter = options.ransac_max_iterations;
    const int s = options.ransac_sample_size;
    int it = 0;
    std::vector<double> cumulative;
    for (; it < max_iter; ++it) {
      // Confidence-weighted sampling without replacement (high-confidence points first).
      std::vector<double> w = sample_w;
      std::vector<int> sample;
      for (int k = 0; k < s; ++k) {
        const int j = internal::WeightedDraw(w, rng, cumulative);
        sample.push_back(usable[j]);
        w[j] = 0;
      }
      absl::StatusOr<Rigid3d> hyp = InitialSolve(pr, sample, options.init == PnpInit::kDlt
                                                                 ? PnpInit::kDlt
                                                                 : PnpInit::kEpnp);
      if (!hyp.ok()) continue;
      std::vector<int> in;
      double score = 0;
      for (int i : usable) {
        if (ReprojError(pr, *hyp, i) < options.ransac_threshold_px) {
          in.push_back(i);
          score += pr.w[i];
        }
      }
      if (score > best_score) {
        best_score = score;
        best_inliers = std::move(in);
        const double ratio = best_score / total_w;
        const double denom = std::log(std::max(1e-12, 1.0 - std::pow(ratio, s)));
        if (denom < 0) {
          // In double: for a poor first hypothesis the count is astronomically large.
          const double needed = std::ceil(std::log(1.0 - options.ransac_confidence) / denom);
          if (needed < max_iter) max_iter = std::max(1, static_cast<int>(needed));
        }
      }
    }
    result.ransac_iterations = it;
    if (best_inliers.size() >= 6) {
      inliers = best_inliers;
    } else {
      result.ransac_fell_back = true;  // no consensus of 6: fit all usable points
    }
  }

  absl::StatusOr<Rigid3d> pose = from_prior ? absl::StatusOr<Rigid3d>(*from_prior) : InitialSolve(pr, inliers, options.init);
  if (!pose.ok()) return pose.status();
  Rigid3d cam_from_model = *pose;
  if (options.refine) {
    Refined refined =
        Refine(pr, inliers, cam_from_model, options.lm_max_iterations, options.huber_px);
    cam_from_model = refined.cam_from_model;
    result.lm_iterations = refined.iterations;
    if (options.ransac || result.from_prior) {
      // Points the refined pose explains join; those it does not leave; refine once more.
      std::vector<int> again;
      for (int i : usable) {
        if (ReprojError(pr, cam_from_model, i) < options.ransac_threshold_px) again.push_back(i);
      }
      if (again.size() >= 6 && again != inliers) {
        inliers = std::move(again);
        refined = Refine(pr, inliers, cam_from_model, options.lm_max_iterations, options.huber_px);
        cam_from_model = refined.cam_from_model;
        result.lm_iterations += refined.iterations;
      }
    }
  }
  if (!cam_from_model.translation.allFinite() || !cam_from_model.rotation.coeffs().allFinite()) {
    return absl::InternalError("pnp: the solution is not finite");
  }
  result.cam_from_model = cam_from_model;
  result.inliers.assign(n, 0);
  for (int i : inliers) result.inliers[i] = 1;
  result.num_inliers = static_cast<int>(inliers.size());
  result.rms_reprojection_px = WeightedRms(pr, inliers, cam_from_model);
  return result;
}

}  // namespace vton::core::pose
