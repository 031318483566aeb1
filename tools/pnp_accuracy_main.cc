// vton-pnp-accuracy: PnP accuracy on the 40 canonical keypoints by noise level and
// outlier rate, for the paper's DLT and the refined solvers. Synthesized truth: views
// from the whole sphere (core/geometry/viewpoints.h), a 640x480 phone camera (f = 520 px),
// Gaussian pixel noise, and a fraction of keypoints replaced by uniform points in the frame.
//
//   vton-pnp-accuracy [--views N] [--keypoints FILE]
#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <string>

#include "absl/strings/str_format.h"
#include "core/geometry/camera.h"
#include "core/geometry/viewpoints.h"
#include "core/pose/solve_pnp.h"
#include "core/shoe/canonical_keypoints.h"
#include "tools/flags.h"

using namespace vton::core;

namespace {

double Percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * (v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  int views = 300;
  std::string keypoints_path = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
  CLI::App app{
      "vton-pnp-accuracy: PnP accuracy on the 40 canonical keypoints by noise level and outlier rate, for\n"
      "the paper's DLT and the refined solvers (views from the whole sphere, 640x480, f = 520 px)."};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--views", views, "viewpoints on the sphere (the 6 axis views are always added)")->type_name("N");
  app.add_option("--keypoints", keypoints_path, "the canonical keypoints")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto kps = shoe::LoadCanonicalKeypoints(keypoints_path);
  if (!kps.ok()) {
    absl::FPrintF(stderr, "error: %s\n", kps.status().ToString());
    return 1;
  }
  const geometry::Intrinsics k{520.0, 520.0, 319.5, 239.5, 640, 480};
  geometry::SphereViewpointOptions vo;
  vo.count = views;
  const auto poses = geometry::SphereViewpoints(vo);

  struct Method {
    const char* name;
    pose::PnpOptions options;
  };
  pose::PnpOptions dlt;
  dlt.init = pose::PnpInit::kDlt;
  dlt.refine = false;
  dlt.ransac = false;
  pose::PnpOptions lm;
  lm.ransac = false;
  pose::PnpOptions full;
  const Method methods[] = {{"dlt (paper)", dlt}, {"sqpnp+lm", lm}, {"sqpnp+ransac+lm", full}};

  absl::PrintF("PnP accuracy, %zu views over the whole sphere, 40 keypoints, 640x480, f=520 px\n",
               poses.size());
  absl::PrintF("rotation error in degrees (median / 95th pct), translation error in %% of distance\n\n");
  absl::PrintF("%-6s %-8s | %-28s | %-28s | %-28s\n", "noise", "outliers", methods[0].name,
               methods[1].name, methods[2].name);
  for (double sigma : {0.0, 1.0, 2.0, 4.0}) {
    for (double outlier_rate : {0.0, 0.1, 0.2, 0.3}) {
      std::string row = absl::StrFormat("%4.0fpx %6.0f%%  ", sigma, 100 * outlier_rate);
      for (const Method& m : methods) {
        std::mt19937 rng(42);
        std::normal_distribution<double> noise(0.0, sigma > 0 ? sigma : 1e-12);
        std::uniform_real_distribution<double> u(0, k.width), v(0, k.height);
        std::vector<double> rot, trans;
        int failures = 0;
        for (const auto& cam_from_model : poses) {
          std::vector<Eigen::Vector2d> px;
          for (const auto& p : kps->positions) {
            px.push_back(geometry::Project(k, cam_from_model * p) +
                         Eigen::Vector2d(noise(rng), noise(rng)));
          }
          std::vector<int> idx(px.size());
          std::iota(idx.begin(), idx.end(), 0);
          std::shuffle(idx.begin(), idx.end(), rng);
          const int n_out = static_cast<int>(std::lround(outlier_rate * px.size()));
          for (int j = 0; j < n_out; ++j) px[idx[j]] = {u(rng), v(rng)};
          auto r = pose::SolvePnp(kps->positions, px, {}, k, m.options);
          if (!r.ok()) {
            ++failures;
            continue;
          }
          rot.push_back(geometry::RotationErrorDeg(r->cam_from_model.rotation, cam_from_model.rotation));
          trans.push_back(100 * (r->cam_from_model.translation - cam_from_model.translation).norm() /
                          cam_from_model.translation.norm());
        }
        if (rot.empty()) {
          row += absl::StrFormat("| %-28s ", "all failed");
          continue;
        }
        row += absl::StrFormat("| %6.2f / %6.2f deg %5.2f%%%s ", Percentile(rot, 0.5),
                               Percentile(rot, 0.95), Percentile(trans, 0.5),
                               failures ? absl::StrFormat(" (%d failed)", failures) : "");
      }
      absl::PrintF("%s\n", row);
    }
  }
  return 0;
}
