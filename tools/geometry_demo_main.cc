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
#include <optional>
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

constexpr shoe::Side kSides[] = {shoe::Side::kLeft, shoe::Side::kRight};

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

// Reads the flags into `args`; an exit code when the program should stop (help, a bad flag).
std::optional<int> ParseArgs(int argc, char** argv, Args* args) {
  CLI::App app{
      "vton-geometry-demo: the geometry half of VTONShoes on a synthetic clip, end to end: a person steps\n"
      "in place and turns once around in front of a kiosk camera; noisy keypoints with outliers, weighted\n"
      "PnP, the tracker with box smoothing, the left/right filter and 1-euro filters; raw vs smoothed."};
  vton::tools::UseToolDefaults(&app);
  using vton::tools::NumberRule;
  app.add_option("--seconds", args->seconds, "length of the clip")->type_name("S")
      ->check(NumberRule("> 0", [](double v) { return v > 0; }));
  app.add_option("--fps", args->fps, "frame rate")->type_name("F")
      ->check(NumberRule("> 0", [](double v) { return v > 0; }));
  app.add_option("--noise", args->noise_px, "keypoint pixel noise (standard deviation)")
      ->type_name("PX")->check(NumberRule(">= 0", [](double v) { return v >= 0; }));
  app.add_option("--outliers", args->outliers, "fraction of keypoints that are confident mistakes")
      ->type_name("FRACTION")->check(NumberRule("in [0, 1)", [](double v) { return v >= 0 && v < 1; }));
  app.add_option("--seed", args->seed, "random seed")->type_name("N");
  app.add_option("--keypoints", args->keypoints, "the canonical keypoints")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  return std::nullopt;
}

// One frame as the kiosk camera sees it: each shoe's true pose and the observation a
// keypoint network and the side classifier would hand the tracker, with its PnP pose.
struct SceneFrame {
  double t = 0;
  std::vector<temporal::ShoeObservation> obs;
  std::vector<shoe::Side> true_side;  // of each observation
  std::map<shoe::Side, Rigid3d> truth;
  std::map<shoe::Side, std::vector<Eigen::Vector2d>> keypoints_true;
};

// The person stepping in place and turning once around in front of the camera, and the
// networks' errors (pixel noise, outliers, hidden keypoints guessed, side flips).
class KioskScene {
 public:
  KioskScene(const Args& args, const shoe::CanonicalKeypoints& keypoints, const geometry::Intrinsics& k)
      : args_(args), kps_(keypoints), k_(k), rng_(args.seed), noise_(0.0, std::max(args.noise_px, 1e-12)) {
    motion_.turn_rate_rad_s = 2 * M_PI / args.seconds;  // one full turn over the clip
  }

  SceneFrame Frame(int f) {
    SceneFrame out;
    out.t = f / args_.fps;
    for (shoe::Side side : kSides) {
      const Rigid3d cam_from_model = cam_from_world_ * shoe::WorldFromFoot(motion_, side, out.t);
      out.truth[side] = cam_from_model;
      std::vector<Eigen::Vector2d> px;
      std::vector<double> conf;
      Corrupt(side, cam_from_model, &out.keypoints_true[side], &px, &conf);
      temporal::ShoeObservation o = Observe(side, out.keypoints_true[side], px, conf);
      // The server solves PnP with the side the classifier gave; the demo uses the true
      // side's model here so that pose errors measure PnP, not classification.
      const auto start = std::chrono::steady_clock::now();
      auto r = pose::SolvePnp(kps_.PositionsFor(side), px, conf, k_, pnp_);
      pnp_us_total_ += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
      ++pnp_calls_;
      if (r.ok()) {
        o.cam_from_model = r->cam_from_model;
      } else {
        ++pnp_failures_;
      }
      out.true_side.push_back(side);
      out.obs.push_back(o);
    }
    return out;
  }

  int pnp_failures() const { return pnp_failures_; }
  double pnp_mean_us() const { return pnp_us_total_ / std::max(1, pnp_calls_); }

 private:
  // The 40 keypoints projected with the true pose, and as a network reports them: a
  // confident mistake, a visible keypoint with noise, or a hidden one guessed.
  void Corrupt(shoe::Side side, const Rigid3d& cam_from_model, std::vector<Eigen::Vector2d>* px_true,
               std::vector<Eigen::Vector2d>* px, std::vector<double>* conf) {
    const auto model = kps_.PositionsFor(side);
    const auto normals = kps_.NormalsFor(side);
    for (int i = 0; i < kps_.size(); ++i) {
      const Eigen::Vector3d pc = cam_from_model * model[i];
      const Eigen::Vector3d n = cam_from_model.rotation * normals[i];
      const bool visible = n.dot(-pc.normalized()) > 0.1;
      const Eigen::Vector2d p = geometry::Project(k_, pc);
      px_true->push_back(p);
      if (uni_(rng_) < args_.outliers) {
        px->push_back(p + Eigen::Vector2d(40 * (uni_(rng_) - 0.5), 40 * (uni_(rng_) - 0.5)) * 2);
        conf->push_back(0.5 + 0.5 * uni_(rng_));
      } else if (visible) {
        px->push_back(p + Eigen::Vector2d(noise_(rng_), noise_(rng_)));
        conf->push_back(0.7 + 0.3 * uni_(rng_));
      } else {
        px->push_back(p + Eigen::Vector2d(hidden_noise_(rng_), hidden_noise_(rng_)));
        conf->push_back(0.1 + 0.2 * uni_(rng_));
      }
    }
  }

  // The detector's box (the true one, its left edge jittered by 3 % of its width) and
  // the side classifier's answer (flipped 10 % of the time).
  temporal::ShoeObservation Observe(shoe::Side side, const std::vector<Eigen::Vector2d>& px_true,
                                    const std::vector<Eigen::Vector2d>& px, const std::vector<double>& conf) {
    temporal::ShoeObservation o;
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (const auto& p : px_true) {
      x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y());
      x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
    }
    const double jitter = 0.03 * (x1 - x0);
    o.box_px = {static_cast<float>(x0 + jitter * noise_(rng_) / std::max(args_.noise_px, 1e-3)), static_cast<float>(y0),
                static_cast<float>(x1 - x0), static_cast<float>(y1 - y0)};
    const bool flip = uni_(rng_) < 0.10;
    o.side_raw = flip ? (side == shoe::Side::kLeft ? shoe::Side::kRight : shoe::Side::kLeft) : side;
    for (size_t j = 0; j < px.size(); ++j) o.keypoints.push_back({px[j], conf[j]});
    return o;
  }

  const Args& args_;
  const shoe::CanonicalKeypoints& kps_;
  const geometry::Intrinsics k_;
  // Kiosk camera 1.3 m in front of the feet, 0.55 m high, looking at the feet.
  const Rigid3d cam_from_world_ = geometry::LookAt({1.3, 0.55, 0.0}, {0.0, 0.04, 0.0}, Eigen::Vector3d::UnitY());
  shoe::FootMotion motion_;  // stepping in place
  const pose::PnpOptions pnp_;
  std::mt19937 rng_;
  std::normal_distribution<double> noise_;
  std::normal_distribution<double> hidden_noise_{0.0, 6.0};
  std::uniform_real_distribution<double> uni_{0.0, 1.0};
  double pnp_us_total_ = 0;
  int pnp_calls_ = 0, pnp_failures_ = 0;
};

// One tracker's output scored against the truth: pose errors, reprojected keypoint
// tracks (for Accel) and left/right switches, per side.
struct Score {
  struct Errors {
    std::vector<double> rot_deg, trans_mm, opa_deg;
  };
  std::map<shoe::Side, Errors> errors;
  std::map<shoe::Side, std::vector<std::vector<Eigen::Vector2d>>> keypoint_tracks;
  std::map<uint32_t, shoe::Side> last_side;
  int side_switches = 0;

  // Each track against the shoe whose box it overlaps most.
  void Add(const std::vector<temporal::TrackedShoe>& tracks, const SceneFrame& frame,
           const shoe::CanonicalKeypoints& kps, const geometry::Intrinsics& k) {
    for (const auto& tr : tracks) {
      if (!tr.observed || !tr.cam_from_model) continue;
      int best = 0;
      float best_iou = -1;
      for (int o = 0; o < static_cast<int>(frame.obs.size()); ++o) {
        const float iou = geometry::IoU(tr.box_px, frame.obs[o].box_px);
        if (iou > best_iou) best_iou = iou, best = o;
      }
      const shoe::Side side = frame.true_side[best];
      const Rigid3d& truth = frame.truth.at(side);
      Errors& e = errors[side];
      e.rot_deg.push_back(geometry::RotationErrorDeg(tr.cam_from_model->rotation, truth.rotation));
      e.trans_mm.push_back(1000 * (tr.cam_from_model->translation - truth.translation).norm());
      e.opa_deg.push_back(metrics::OpaDeg(*tr.cam_from_model, truth));
      std::vector<Eigen::Vector2d> reproj;
      for (const auto& p : kps.PositionsFor(side)) reproj.push_back(geometry::Project(k, *tr.cam_from_model * p));
      keypoint_tracks[side].push_back(reproj);
      if (last_side.count(tr.track_id) && last_side[tr.track_id] != tr.side.side) ++side_switches;
      last_side[tr.track_id] = tr.side.side;
    }
  }

  // Over both sides.
  std::vector<double> All(std::vector<double> Errors::*field) const {
    std::vector<double> out;
    for (const auto& [side, e] : errors) out.insert(out.end(), (e.*field).begin(), (e.*field).end());
    return out;
  }
  double Accel(double fps) const {
    double sum = 0;
    for (const auto& [side, track] : keypoint_tracks) {
      if (track.size() >= 3) sum += *metrics::Accel(track, fps) / 2;
    }
    return sum;
  }
};

void PrintProgress(int f, int frames, const SceneFrame& frame, double seconds, const Score& raw, const Score& smooth) {
  const double body_yaw = 2 * M_PI * frame.t / seconds;
  std::string line =
      absl::StrFormat("frame %4d/%d  t=%5.2fs  turn %3.0f deg", f + 1, frames, frame.t, body_yaw * 180 / M_PI);
  for (shoe::Side side : kSides) {
    const auto s = smooth.errors.find(side);
    if (s == smooth.errors.end() || s->second.rot_deg.empty()) continue;
    line += absl::StrFormat("  | %s: rot %5.2f deg (raw %5.2f), trans %5.1f mm", shoe::SideName(side),
                            s->second.rot_deg.back(), raw.errors.at(side).rot_deg.back(), s->second.trans_mm.back());
  }
  absl::PrintF("%s\n", line);
}

void PrintSummary(int frames, double fps, const KioskScene& scene, const Score& raw, const Score& smooth,
                  const std::map<shoe::Side, std::vector<std::vector<Eigen::Vector2d>>>& truth_tracks) {
  absl::PrintF("\nSummary (%d frames, both shoes)\n", frames);
  absl::PrintF("%-34s %12s %12s %12s\n", "", "raw PnP", "smoothed", "truth");
  using E = Score::Errors;
  const double rot_raw = Median(raw.All(&E::rot_deg)), rot_smooth = Median(smooth.All(&E::rot_deg));
  absl::PrintF("%-34s %12.2f %12.2f\n", "rotation error, median (deg)", rot_raw, rot_smooth);
  absl::PrintF("%-34s %12.2f %12.2f\n", "OPA toe-heel axis, mean (deg)", Mean(raw.All(&E::opa_deg)),
               Mean(smooth.All(&E::opa_deg)));
  absl::PrintF("%-34s %12.2f %12.2f\n", "OPA toe-heel axis, median (deg)", Median(raw.All(&E::opa_deg)),
               Median(smooth.All(&E::opa_deg)));
  absl::PrintF("%-34s %12.1f %12.1f\n", "translation error, median (mm)", Median(raw.All(&E::trans_mm)),
               Median(smooth.All(&E::trans_mm)));
  double accel_truth = 0;
  for (const auto& [side, track] : truth_tracks) accel_truth += *metrics::Accel(track, fps) / 2;
  const double accel_raw = raw.Accel(fps), accel_smooth = smooth.Accel(fps);
  absl::PrintF("%-34s %12.0f %12.0f %12.0f\n", "Accel of keypoints (px/s^2)", accel_raw, accel_smooth, accel_truth);
  absl::PrintF("%-34s %12d %12d %12d\n", "left/right switches of a track", raw.side_switches, smooth.side_switches, 0);
  absl::PrintF("%-34s %12d\n", "PnP failures", scene.pnp_failures());
  absl::PrintF("%-34s %12.0f\n", "PnP time per shoe, mean (us)", scene.pnp_mean_us());
  absl::PrintF("\nSmoothing %s Accel by %.1fx (truth's own Accel is the floor) and %s the pose error.\n",
               accel_smooth < accel_raw ? "lowers" : "does NOT lower", accel_raw / std::max(accel_smooth, 1e-9),
               rot_smooth <= rot_raw ? "does not worsen" : "worsens");
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  if (auto code = ParseArgs(argc, argv, &args)) return *code;
  auto kps = shoe::LoadCanonicalKeypoints(args.keypoints);
  if (!kps.ok()) {
    absl::FPrintF(stderr, "error: %s\n", kps.status().ToString());
    return 1;
  }
  const geometry::Intrinsics k = *geometry::Intrinsics::FromHorizontalFov(65.0, 640, 480);
  KioskScene scene(args, *kps, k);
  temporal::TrackerOptions raw_options;
  raw_options.smoothing = false;
  temporal::ShoeTracker smooth(temporal::TrackerOptions{}), raw(raw_options);

  const int frames = static_cast<int>(std::lround(args.seconds * args.fps));
  absl::PrintF("VTONShoes geometry demo: %d frames at %.0f fps, 640x480, hfov 65 deg, 2 shoes\n", frames, args.fps);
  absl::PrintF(
      "keypoint noise %.1f px, %.0f %% outliers, hidden keypoints guessed (6 px, low "
      "confidence), side classifier flips 10 %%\n\n",
      args.noise_px, 100 * args.outliers);
  Score score_raw, score_smooth;
  std::map<shoe::Side, std::vector<std::vector<Eigen::Vector2d>>> truth_tracks;  // for the truth's own Accel
  for (int f = 0; f < frames; ++f) {
    const SceneFrame frame = scene.Frame(f);
    for (const auto& [side, px] : frame.keypoints_true) truth_tracks[side].push_back(px);
    score_raw.Add(raw.Update(frame.obs, frame.t), frame, *kps, k);
    score_smooth.Add(smooth.Update(frame.obs, frame.t), frame, *kps, k);
    if (f % static_cast<int>(args.fps) == 0 || f == frames - 1) {
      PrintProgress(f, frames, frame, args.seconds, score_raw, score_smooth);
    }
  }
  PrintSummary(frames, args.fps, scene, score_raw, score_smooth, truth_tracks);
  return 0;
}
