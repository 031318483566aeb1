// vton-geometry-demo: the geometry half of VTONShoes on a synthetic clip, end to end.
//
// A person stands in front of a store-kiosk camera, steps in place (heels lift, feet
// rise and land) and turns once around, so the camera sees both shoes toe-on, from the
// side and heel-on. Per frame, the 40 canonical keypoints of each shoe are projected
// with the true pose and corrupted the way a keypoint network corrupts them: pixel
// noise, outliers, and low-confidence guesses for keypoints the shoe itself hides; the
// left/right classifier flips 10 % of its answers. Then, as the server will do:
// weighted PnP (RANSAC + LM) per shoe, the multi-shoe tracker with the paper's box
// smoothing (eq. 1), the left/right invariant-subarray filter, and 1€ filters on
// keypoints and pose. It prints progress and a summary of raw vs smoothed accuracy.
//
//   vton-geometry-demo [--seconds S] [--fps F] [--noise PX] [--outliers FRACTION] [--seed N]
//                      [--keypoints FILE]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <string>

#include "absl/strings/str_format.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/metrics/metrics.h"
#include "core/pose/gl_camera.h"
#include "core/pose/solve_pnp.h"
#include "core/shoe/canonical_keypoints.h"
#include "core/shoe/foot_motion.h"
#include "core/temporal/tracker.h"
#include "tools/flags.h"

using namespace vton::core;
using geometry::Rigid3d;

namespace {

struct Args {
  double seconds = 8.0;
  double fps = 30.0;
  double noise_px = 1.5;
  double outliers = 0.10;
  uint32_t seed = 7;
  std::string keypoints = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
};

struct Errors {
  std::vector<double> rot_deg, trans_mm, opa_deg;
  void Add(const Rigid3d& est, const Rigid3d& truth) {
    rot_deg.push_back(geometry::RotationErrorDeg(est.rotation, truth.rotation));
    trans_mm.push_back(1000 * (est.translation - truth.translation).norm());
    opa_deg.push_back(metrics::OpaDeg(est, truth));
  }
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  CLI::App app{
      "vton-geometry-demo: the geometry half of VTONShoes on a synthetic clip, end to end: a person steps\n"
      "in place and turns once around in front of a kiosk camera; noisy keypoints with outliers, weighted\n"
      "PnP, the tracker with box smoothing, the left/right filter and 1-euro filters; raw vs smoothed."};
  vton::tools::UseToolDefaults(&app);
  using vton::tools::NumberRule;
  app.add_option("--seconds", args.seconds, "length of the clip")->type_name("S")
      ->check(NumberRule("> 0", [](double v) { return v > 0; }));
  app.add_option("--fps", args.fps, "frame rate")->type_name("F")
      ->check(NumberRule("> 0", [](double v) { return v > 0; }));
  app.add_option("--noise", args.noise_px, "keypoint pixel noise (standard deviation)")
      ->type_name("PX")->check(NumberRule(">= 0", [](double v) { return v >= 0; }));
  app.add_option("--outliers", args.outliers, "fraction of keypoints that are confident mistakes")
      ->type_name("FRACTION")->check(NumberRule("in [0, 1)", [](double v) { return v >= 0 && v < 1; }));
  app.add_option("--seed", args.seed, "random seed")->type_name("N");
  app.add_option("--keypoints", args.keypoints, "the canonical keypoints")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto kps = shoe::LoadCanonicalKeypoints(args.keypoints);
  if (!kps.ok()) {
    absl::FPrintF(stderr, "error: %s\n", kps.status().ToString());
    return 1;
  }
  auto intr = geometry::Intrinsics::FromHorizontalFov(65.0, 640, 480);
  const geometry::Intrinsics k = *intr;
  // Kiosk camera 1.3 m in front of the feet, 0.55 m high, looking at the feet.
  const Rigid3d cam_from_world =
      geometry::LookAt({1.3, 0.55, 0.0}, {0.0, 0.04, 0.0}, Eigen::Vector3d::UnitY());

  std::mt19937 rng(args.seed);
  std::normal_distribution<double> noise(0.0, std::max(args.noise_px, 1e-12));
  std::normal_distribution<double> hidden_noise(0.0, 6.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);

  temporal::TrackerOptions smooth_opts;
  temporal::TrackerOptions raw_opts;
  raw_opts.smoothing = false;
  temporal::ShoeTracker smooth(smooth_opts), raw(raw_opts);
  const pose::PnpOptions pnp;

  const int frames = static_cast<int>(std::lround(args.seconds * args.fps));
  shoe::FootMotion motion;  // stepping in place, one full turn over the clip
  motion.turn_rate_rad_s = 2 * M_PI / args.seconds;
  absl::PrintF("VTONShoes geometry demo: %d frames at %.0f fps, 640x480, hfov 65 deg, 2 shoes\n",
               frames, args.fps);
  absl::PrintF(
      "keypoint noise %.1f px, %.0f %% outliers, hidden keypoints guessed (6 px, low "
      "confidence), side classifier flips 10 %%\n\n",
      args.noise_px, 100 * args.outliers);

  std::map<shoe::Side, Errors> err_raw, err_smooth;
  // Keypoint tracks for Accel: reprojected 40 keypoints per frame, per side.
  std::map<shoe::Side, std::vector<std::vector<Eigen::Vector2d>>> acc_truth, acc_raw, acc_smooth;
  int side_switch_raw = 0, side_switch_filtered = 0, pnp_failures = 0;
  std::map<uint32_t, shoe::Side> last_raw_side, last_filtered_side;
  double pnp_us_total = 0;
  int pnp_calls = 0;

  for (int f = 0; f < frames; ++f) {
    const double t = f / args.fps;
    const double body_yaw = 2 * M_PI * t / args.seconds;  // one full turn over the clip
    std::vector<temporal::ShoeObservation> obs;
    std::map<int, shoe::Side> true_side_of_obs;
    std::map<shoe::Side, Rigid3d> truth;
    for (shoe::Side side : {shoe::Side::kLeft, shoe::Side::kRight}) {
      const Rigid3d cam_from_model = cam_from_world * shoe::WorldFromFoot(motion, side, t);
      truth[side] = cam_from_model;
      const auto model = kps->PositionsFor(side);
      const auto normals = kps->NormalsFor(side);
      std::vector<Eigen::Vector2d> px, px_true;
      std::vector<double> conf;
      for (int i = 0; i < kps->size(); ++i) {
        const Eigen::Vector3d pc = cam_from_model * model[i];
        const Eigen::Vector3d n = cam_from_model.rotation * normals[i];
        const bool visible = n.dot(-pc.normalized()) > 0.1;
        const Eigen::Vector2d p = geometry::Project(k, pc);
        px_true.push_back(p);
        if (uni(rng) < args.outliers) {  // a confident mistake
          px.push_back(p + Eigen::Vector2d(40 * (uni(rng) - 0.5), 40 * (uni(rng) - 0.5)) * 2);
          conf.push_back(0.5 + 0.5 * uni(rng));
        } else if (visible) {
          px.push_back(p + Eigen::Vector2d(noise(rng), noise(rng)));
          conf.push_back(0.7 + 0.3 * uni(rng));
        } else {
          px.push_back(p + Eigen::Vector2d(hidden_noise(rng), hidden_noise(rng)));
          conf.push_back(0.1 + 0.2 * uni(rng));
        }
      }
      acc_truth[side].push_back(px_true);
      temporal::ShoeObservation o;
      double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
      for (const auto& p : px_true) {
        x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y());
        x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
      }
      const double jitter = 0.03 * (x1 - x0);
      o.box_px = {static_cast<float>(x0 + jitter * noise(rng) / std::max(args.noise_px, 1e-3)),
                  static_cast<float>(y0), static_cast<float>(x1 - x0), static_cast<float>(y1 - y0)};
      const bool flip = uni(rng) < 0.10;
      o.side_raw =
          flip ? (side == shoe::Side::kLeft ? shoe::Side::kRight : shoe::Side::kLeft) : side;
      o.keypoints.clear();
      for (size_t j = 0; j < px.size(); ++j) o.keypoints.push_back({px[j], conf[j]});
      // The server solves PnP with the side the classifier gave; the demo uses the true
      // side's model here so that pose errors measure PnP, not classification.
      const auto start = std::chrono::steady_clock::now();
      auto r = pose::SolvePnp(model, px, conf, k, pnp);
      pnp_us_total +=
          std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start)
              .count();
      ++pnp_calls;
      if (r.ok()) {
        o.cam_from_model = r->cam_from_model;
      } else {
        ++pnp_failures;
      }
      true_side_of_obs[static_cast<int>(obs.size())] = side;
      obs.push_back(o);
    }
    const auto out_raw = raw.Update(obs, t);
    const auto out_smooth = smooth.Update(obs, t);
    // Score each track against the shoe whose box it overlaps most.
    auto score = [&](const std::vector<temporal::TrackedShoe>& tracks,
                     std::map<shoe::Side, Errors>& errs,
                     std::map<shoe::Side, std::vector<std::vector<Eigen::Vector2d>>>& acc,
                     std::map<uint32_t, shoe::Side>& last_side, int& switches) {
      for (const auto& tr : tracks) {
        if (!tr.observed || !tr.cam_from_model) continue;
        int best = 0;
        float best_iou = -1;
        for (int o = 0; o < static_cast<int>(obs.size()); ++o) {
          const float iou = geometry::IoU(tr.box_px, obs[o].box_px);
          if (iou > best_iou) best_iou = iou, best = o;
        }
        const shoe::Side side = true_side_of_obs[best];
        errs[side].Add(*tr.cam_from_model, truth[side]);
        std::vector<Eigen::Vector2d> reproj;
        for (const auto& p : kps->PositionsFor(side))
          reproj.push_back(geometry::Project(k, *tr.cam_from_model * p));
        acc[side].push_back(reproj);
        if (last_side.count(tr.track_id) && last_side[tr.track_id] != tr.side.side) ++switches;
        last_side[tr.track_id] = tr.side.side;
      }
    };
    score(out_raw, err_raw, acc_raw, last_raw_side, side_switch_raw);
    score(out_smooth, err_smooth, acc_smooth, last_filtered_side, side_switch_filtered);

    if (f % static_cast<int>(args.fps) == 0 || f == frames - 1) {
      std::string line = absl::StrFormat("frame %4d/%d  t=%5.2fs  turn %3.0f deg", f + 1, frames, t,
                                         body_yaw * 180 / M_PI);
      for (shoe::Side side : {shoe::Side::kLeft, shoe::Side::kRight}) {
        if (err_smooth[side].rot_deg.empty()) continue;
        line += absl::StrFormat("  | %s: rot %5.2f deg (raw %5.2f), trans %5.1f mm",
                                shoe::SideName(side), err_smooth[side].rot_deg.back(),
                                err_raw[side].rot_deg.back(), err_smooth[side].trans_mm.back());
      }
      absl::PrintF("%s\n", line);
    }
  }

  absl::PrintF("\nSummary (%d frames, both shoes)\n", frames);
  absl::PrintF("%-34s %12s %12s %12s\n", "", "raw PnP", "smoothed", "truth");
  std::vector<double> rr, rs, tr, ts, or_, os;
  for (shoe::Side side : {shoe::Side::kLeft, shoe::Side::kRight}) {
    auto ins = [](std::vector<double>& a, const std::vector<double>& b) {
      a.insert(a.end(), b.begin(), b.end());
    };
    ins(rr, err_raw[side].rot_deg), ins(rs, err_smooth[side].rot_deg);
    ins(tr, err_raw[side].trans_mm), ins(ts, err_smooth[side].trans_mm);
    ins(or_, err_raw[side].opa_deg), ins(os, err_smooth[side].opa_deg);
  }
  absl::PrintF("%-34s %12.2f %12.2f\n", "rotation error, median (deg)", Median(rr), Median(rs));
  absl::PrintF("%-34s %12.2f %12.2f\n", "OPA toe-heel axis, mean (deg)", Mean(or_), Mean(os));
  absl::PrintF("%-34s %12.2f %12.2f\n", "OPA toe-heel axis, median (deg)", Median(or_), Median(os));
  absl::PrintF("%-34s %12.1f %12.1f\n", "translation error, median (mm)", Median(tr), Median(ts));
  double accel_raw = 0, accel_smooth = 0, accel_truth = 0;
  for (shoe::Side side : {shoe::Side::kLeft, shoe::Side::kRight}) {
    if (acc_raw[side].size() >= 3) accel_raw += *metrics::Accel(acc_raw[side], args.fps) / 2;
    if (acc_smooth[side].size() >= 3)
      accel_smooth += *metrics::Accel(acc_smooth[side], args.fps) / 2;
    accel_truth += *metrics::Accel(acc_truth[side], args.fps) / 2;
  }
  absl::PrintF("%-34s %12.0f %12.0f %12.0f\n", "Accel of keypoints (px/s^2)", accel_raw,
               accel_smooth, accel_truth);
  absl::PrintF("%-34s %12d %12d %12d\n", "left/right switches of a track", side_switch_raw,
               side_switch_filtered, 0);
  absl::PrintF("%-34s %12d\n", "PnP failures", pnp_failures);
  absl::PrintF("%-34s %12.0f\n", "PnP time per shoe, mean (us)",
               pnp_us_total / std::max(1, pnp_calls));
  absl::PrintF(
      "\nSmoothing %s Accel by %.1fx (truth's own Accel is the floor) and %s the pose error.\n",
      accel_smooth < accel_raw ? "lowers" : "does NOT lower",
      accel_raw / std::max(accel_smooth, 1e-9),
      Median(rs) <= Median(rr) ? "does not worsen" : "worsens");
  return 0;
}
