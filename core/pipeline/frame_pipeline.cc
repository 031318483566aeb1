#include "core/pipeline/frame_pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace vton::core::pipeline {
namespace {

int64_t MicrosSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count();
}

// The box of the confident keypoints (the next frame's ROI), or nothing.
std::optional<geometry::Box2f> KeypointBox(const std::vector<Eigen::Vector2d>& pts, const std::vector<double>& conf,
                                           double min_conf, int width, int height) {
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  int n = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (conf[i] < min_conf) continue;
    x0 = std::min(x0, pts[i].x()), y0 = std::min(y0, pts[i].y());
    x1 = std::max(x1, pts[i].x()), y1 = std::max(y1, pts[i].y());
    ++n;
  }
  if (n < 6 || x1 - x0 < 4 || y1 - y0 < 4) return std::nullopt;
  x0 = std::max(0.0, x0), y0 = std::max(0.0, y0), x1 = std::min<double>(width, x1), y1 = std::min<double>(height, y1);
  if (x1 <= x0 || y1 <= y0) return std::nullopt;
  return geometry::Box2f{float(x0), float(y0), float(x1 - x0), float(y1 - y0)};
}

}  // namespace

inference::SidePrediction CombineSide(const inference::SidePrediction& classifier, std::optional<double> rms_left,
                                      std::optional<double> rms_right, double sigma_px) {
  const double p = std::clamp<double>(classifier.confidence, 1e-4, 1 - 1e-4);
  const double p_right = classifier.side == shoe::Side::kRight ? p : 1 - p;
  const double fail = 4 * sigma_px;
  const double l = rms_left.value_or(fail), r = rms_right.value_or(fail);
  const double logit = std::log(p_right / (1 - p_right)) +
                       std::clamp((l * l - r * r) / (2 * sigma_px * sigma_px), -8.0, 8.0);
  const double q = 1 / (1 + std::exp(-logit));
  return q >= 0.5 ? inference::SidePrediction{shoe::Side::kRight, float(q)}
                  : inference::SidePrediction{shoe::Side::kLeft, float(1 - q)};
}

SideFits FitBothSides(const std::vector<Eigen::Vector3d>& model_left, const std::vector<Eigen::Vector3d>& model_right,
                      const inference::ShoeKeypoints& as_left, const inference::ShoeKeypoints& as_right,
                      const inference::SidePrediction& classifier, const geometry::Intrinsics& k,
                      const pose::PnpOptions& pnp, double sigma_px) {
  SideFits f{pose::SolvePnp(model_left, as_left.keypoints_px, as_left.confidences, k, pnp),
             pose::SolvePnp(model_right, as_right.keypoints_px, as_right.confidences, k, pnp), classifier};
  auto rms = [](const absl::StatusOr<pose::PnpResult>& r) {
    return r.ok() ? std::optional<double>(r->rms_reprojection_px) : std::nullopt;
  };
  f.side = CombineSide(classifier, rms(f.left), rms(f.right), sigma_px);
  return f;
}

std::vector<inference::SidePrediction> DecideSides(const std::vector<inference::SidePrediction>& own,
                                                   const std::vector<std::optional<geometry::Rigid3d>>& poses,
                                                   const geometry::Intrinsics& k, double pair_log_odds,
                                                   double max_distance_m) {
  std::vector<inference::SidePrediction> out = own;
  if (pair_log_odds <= 0) return out;
  auto logit_right = [&](size_t i) {
    const double p = std::clamp<double>(own[i].confidence, 1e-4, 1 - 1e-4);
    return std::log(p / (1 - p)) * (own[i].side == shoe::Side::kRight ? 1 : -1);
  };
  auto log_sigmoid = [](double x) { return x >= 0 ? -std::log1p(std::exp(-x)) : x - std::log1p(std::exp(x)); };
  // Per shoe in front of the camera, in the image: its centre and its toe direction (10
  // cm along model x).
  struct Seen {
    Eigen::Vector2d centre_px, toe_px;
    double depth_m;
  };
  std::vector<std::optional<Seen>> seen(own.size());
  for (size_t i = 0; i < own.size(); ++i) {
    if (!poses[i] || poses[i]->translation.z() <= 0) continue;
    const Eigen::Vector3d& t = poses[i]->translation;
    const Eigen::Vector2d c = geometry::Project(k, t);
    seen[i] = Seen{c, geometry::Project(k, t + 0.1 * (poses[i]->rotation * Eigen::Vector3d::UnitX())) - c, t.z()};
  }
  std::vector<bool> paired(own.size(), false);
  for (;;) {  // the nearest unpaired pair first
    double best = max_distance_m;
    int a = -1, b = -1;
    for (size_t i = 0; i < own.size(); ++i) {
      for (size_t j = i + 1; j < own.size(); ++j) {
        if (paired[i] || paired[j] || !seen[i] || !seen[j]) continue;
        // Apart across the line of sight (monocular PnP's depth is its weakest axis).
        const double d =
            (seen[i]->centre_px - seen[j]->centre_px).norm() / k.fx * 0.5 * (seen[i]->depth_m + seen[j]->depth_m);
        if (d < best) best = d, a = int(i), b = int(j);
      }
    }
    if (a < 0) return out;
    paired[a] = paired[b] = true;
    // The right-hand normal of the summed toe directions, (-y, x) with y down, is the
    // wearer's right seen from above.
    const Eigen::Vector2d ua = seen[a]->toe_px, ub = seen[b]->toe_px;
    const Eigen::Vector2d f = ua + ub, r(-f.y(), f.x());
    const double px_per_5cm = 0.25 * (ua.norm() + ub.norm());
    if (r.norm() < 1e-6 || px_per_5cm < 1e-6) continue;
    const double offset = (seen[b]->centre_px - seen[a]->centre_px).dot(r.normalized()) / px_per_5cm;
    const double e = pair_log_odds * std::clamp(offset, -1.0, 1.0);  // log-odds that b is right
    const double la = logit_right(a), lb = logit_right(b);
    const double a_left = log_sigmoid(-la) + log_sigmoid(lb) + log_sigmoid(e);
    const double a_right = log_sigmoid(la) + log_sigmoid(-lb) + log_sigmoid(-e);
    const double p_a_left = 1 / (1 + std::exp(a_right - a_left));
    const bool left = p_a_left >= 0.5;
    const float conf = static_cast<float>(left ? p_a_left : 1 - p_a_left);
    out[a] = {left ? shoe::Side::kLeft : shoe::Side::kRight, conf};
    out[b] = {left ? shoe::Side::kRight : shoe::Side::kLeft, conf};
  }
}

absl::Status FramePipelineOptions::Validate() const {
  if (max_shoes < 1 || max_shoes > 4) {
    return absl::InvalidArgumentError(absl::StrCat("max_shoes = ", max_shoes, " (must be 1..4)"));
  }
  if (!(pair_log_odds >= 0) || !(pair_max_distance_m > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("pair_log_odds = ", pair_log_odds, ", pair_max_distance_m = ",
                                                   pair_max_distance_m, " (must be >= 0 and > 0)"));
  }
  if (!(side_pose_sigma_px > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("side_pose_sigma_px = ", side_pose_sigma_px, " (must be > 0)"));
  }
  if (!(track_min_confidence >= 0 && track_min_confidence <= 1) || detect_every < 0 || detect_every_when_missing < 0) {
    return absl::InvalidArgumentError(absl::StrCat("track_min_confidence = ", track_min_confidence,
                                                   ", detect_every = ", detect_every, ", detect_every_when_missing = ",
                                                   detect_every_when_missing, " are invalid"));
  }
  if (absl::Status s = pnp.Validate(); !s.ok()) return s;
  if (absl::Status s = plausibility.Validate(); !s.ok()) return s;
  return tracker.Validate();
}

absl::StatusOr<std::unique_ptr<FramePipeline>> FramePipeline::Create(const FramePipelineOptions& options,
                                                                     shoe::CanonicalKeypoints keypoints) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (keypoints.size() != options.keypointloc.num_keypoints) {
    return absl::InvalidArgumentError(absl::StrCat("pipeline: ", keypoints.size(), " canonical keypoints but KeyPointLoc has ",
                                                   options.keypointloc.num_keypoints));
  }
  std::unique_ptr<FramePipeline> p(new FramePipeline());
  p->options_ = options;
  p->keypoints_ = std::move(keypoints);
  p->model_left_ = p->keypoints_.PositionsFor(shoe::Side::kLeft);
  p->model_right_ = p->keypoints_.PositionsFor(shoe::Side::kRight);
  auto det = inference::ShoeDetector::Create(options.detector_model, options.detector);
  if (!det.ok()) return det.status();
  auto cls = inference::SideClassifier::Create(options.classifier_model, options.classifier);
  if (!cls.ok()) return cls.status();
  auto kpl = inference::KeyPointLoc::Create(options.keypointloc_model, options.keypointloc);
  if (!kpl.ok()) return kpl.status();
  p->detector_ = std::move(*det);
  p->classifier_ = std::move(*cls);
  p->keypointloc_ = std::move(*kpl);
  return p;
}

absl::StatusOr<FrameResult> FramePipeline::Process(const cv::Mat& frame, const geometry::Intrinsics& k, double time_s,
                                                   SessionState* session) {
  if (absl::Status s = k.Validate(); !s.ok()) return s;
  if (frame.empty() || frame.type() != CV_8UC3 || frame.cols != k.width || frame.rows != k.height) {
    return absl::InvalidArgumentError(absl::StrCat("frame is ", frame.cols, "x", frame.rows, " type ", frame.type(),
                                                   "; expected 8-bit BGR ", k.width, "x", k.height));
  }
  FrameResult result;
  // 1. ROIs: tracked boxes, or the detector.
  std::vector<Roi> rois = session->tracked;
  const bool missing = static_cast<int>(rois.size()) < options_.max_shoes && options_.detect_every_when_missing > 0 &&
                       session->frames_since_detection >= options_.detect_every_when_missing;
  const bool forced =
      missing || (options_.detect_every > 0 && session->frames_since_detection >= options_.detect_every);
  if (!options_.track_skips_detection || rois.empty() || forced) {
    const auto t0 = std::chrono::steady_clock::now();
    auto dets = detector_->Run({frame});
    if (!dets.ok()) return dets.status();
    result.times.detect_us = MicrosSince(t0);
    result.detector_ran = true;
    session->frames_since_detection = 0;
    rois.clear();
    for (const auto& d : (*dets)[0]) {
      if (static_cast<int>(rois.size()) < options_.max_shoes) rois.push_back({d.box_px, d.score, std::nullopt});
    }
  } else {
    ++session->frames_since_detection;
  }
  // 2. Side and 3. keypoints, each one batched call for all shoes of the frame.
  std::vector<inference::SidePrediction> sides;
  std::vector<inference::ShoeKeypoints> kps;
  std::vector<shoe::Side> labelled;  // the side KeyPointLoc labelled each crop as
  std::vector<geometry::Box2f> roi_boxes;
  for (const auto& r : rois) roi_boxes.push_back(r.box_px);
  if (!rois.empty()) {
    auto t0 = std::chrono::steady_clock::now();
    auto s = classifier_->Run(frame, roi_boxes);
    if (!s.ok()) return s.status();
    sides = std::move(*s);
    result.times.classify_us = MicrosSince(t0);
    t0 = std::chrono::steady_clock::now();
    // KeyPointLoc labels a crop as the side it is told; for side_from_pose, as both (one
    // batch: the left crops, then the right ones).
    // A tracked ROI is labelled as its track's settled side unless the classifier is sure
    // of the other, so that the frame's decision rarely needs a second KeyPointLoc call.
    for (size_t i = 0; i < rois.size(); ++i) {
      const bool sure = sides[i].confidence >= options_.tracker.side.min_confidence;
      labelled.push_back(rois[i].side && !sure ? *rois[i].side : sides[i].side);
    }
    std::vector<geometry::Box2f> both_boxes;
    std::vector<shoe::Side> both_sides;
    if (options_.side_from_pose) {
      both_boxes = roi_boxes;
      both_boxes.insert(both_boxes.end(), roi_boxes.begin(), roi_boxes.end());
      both_sides.assign(rois.size(), shoe::Side::kLeft);
      both_sides.resize(2 * rois.size(), shoe::Side::kRight);
    }
    auto kp = options_.side_from_pose ? keypointloc_->Run(frame, both_boxes, both_sides)
                                      : keypointloc_->Run(frame, roi_boxes, labelled);
    if (!kp.ok()) return kp.status();
    kps = std::move(*kp);
    result.times.keypoints_us = MicrosSince(t0);
  }
  // 4. PnP per shoe with the side's model points, the frame's side decision, the tracker.
  const auto t_pose = std::chrono::steady_clock::now();
  const size_t n = rois.size();
  std::vector<absl::StatusOr<pose::PnpResult>> poses(n, absl::UnknownError("no pose"));
  std::vector<absl::StatusOr<pose::PnpResult>> other(n, absl::UnknownError("no pose"));  // side_from_pose: the other side's
  auto fit = [&](shoe::Side s, const inference::ShoeKeypoints& kp) {
    return pose::SolvePnp(s == shoe::Side::kLeft ? model_left_ : model_right_, kp.keypoints_px, kp.confidences, k,
                          options_.pnp);
  };
  for (size_t i = 0; i < n; ++i) {
    if (options_.side_from_pose) {
      SideFits fits = FitBothSides(model_left_, model_right_, kps[i], kps[n + i], sides[i], k, options_.pnp,
                                   options_.side_pose_sigma_px);
      sides[i] = fits.side;
      labelled[i] = fits.side.side;
      const bool right = fits.side.side == shoe::Side::kRight;
      if (right) std::swap(kps[i], kps[n + i]);  // kps[i]: as the decided side, kps[n + i]: as the other
      poses[i] = std::move(right ? fits.right : fits.left);
      other[i] = std::move(right ? fits.left : fits.right);
    } else {
      poses[i] = fit(labelled[i], kps[i]);
    }
  }
  std::vector<std::optional<geometry::Rigid3d>> cams(n);
  for (size_t i = 0; i < n; ++i) {
    if (poses[i].ok()) cams[i] = poses[i]->cam_from_model;
  }
  const auto decided = DecideSides(sides, cams, k, options_.pair_log_odds, options_.pair_max_distance_m);
  // A shoe the pair turned over needs its keypoints labelled as the other side (one
  // batched call for all of them, unless side_from_pose has them already).
  std::vector<size_t> turned;
  int64_t rerun_us = 0;
  for (size_t i = 0; i < n; ++i) {
    if (decided[i].side != labelled[i]) turned.push_back(i);
  }
  if (!turned.empty() && !options_.side_from_pose) {
    std::vector<geometry::Box2f> boxes;
    std::vector<shoe::Side> as;
    for (size_t i : turned) boxes.push_back(roi_boxes[i]), as.push_back(decided[i].side);
    const auto t0 = std::chrono::steady_clock::now();
    auto kp = keypointloc_->Run(frame, boxes, as);
    if (!kp.ok()) return kp.status();
    rerun_us = MicrosSince(t0);
    result.times.keypoints_us += rerun_us;
    for (size_t j = 0; j < turned.size(); ++j) {
      kps[turned[j]] = std::move((*kp)[j]);
      poses[turned[j]] = fit(decided[turned[j]].side, kps[turned[j]]);
    }
  } else {
    for (size_t i : turned) {
      std::swap(kps[i], kps[n + i]);
      std::swap(poses[i], other[i]);
    }
  }
  std::vector<temporal::ShoeObservation> obs;
  std::vector<double> rms(n, 0);
  std::vector<PlausibilityVerdict> verdicts(n, {PoseRejection::kNoPose, "PnP found no pose"});
  for (size_t i = 0; i < n; ++i) {
    sides[i] = decided[i];
    temporal::ShoeObservation o;
    o.box_px = rois[i].box_px;
    o.score = rois[i].score;
    o.keypoints_px = kps[i].keypoints_px;
    o.keypoint_confidences = kps[i].confidences;
    o.side_raw = sides[i].side;
    o.side_confidence = sides[i].confidence;
    if (poses[i].ok()) {
      rms[i] = poses[i]->rms_reprojection_px;
      verdicts[i] = options_.plausibility.enabled
                        ? CheckPose(poses[i]->cam_from_model, {rois[i].box_px, kps[i].confidences, rms[i]},
                                    ModelPoints(sides[i].side), k, options_.plausibility)
                        : PlausibilityVerdict{};
      // An implausible pose does not reach the pose filter (it would drag it away).
      if (verdicts[i].ok()) o.cam_from_model = poses[i]->cam_from_model;
    } else {
      verdicts[i].detail = std::string(poses[i].status().message());
    }
    obs.push_back(std::move(o));
  }
  const auto tracks = session->tracker.Update(obs, time_s);
  result.times.pose_us = MicrosSince(t_pose) - rerun_us;
  // 5. Results, and the ROIs of the next frame from confident keypoints.
  session->tracked.clear();
  for (const auto& t : tracks) {
    if (!t.observed) continue;
    PipelineShoe s;
    s.track_id = t.track_id;
    s.score = t.score;
    s.side = t.side;
    s.box_px = t.box_px;
    s.keypoints_px = t.keypoints_px;
    s.keypoint_confidences = t.keypoint_confidences;
    const size_t i = static_cast<size_t>(t.observation);  // the observation this track took
    ShowPlausiblePose(t, verdicts[i], k, session, &s);
    s.leg_mask = kps[i].leg_mask;
    s.reprojection_error_px = rms[i];
    s.side_confidence_raw = sides[i].confidence;
    const double mean_conf = t.keypoint_confidences.empty()
                                 ? 0.0
                                 : std::accumulate(t.keypoint_confidences.begin(), t.keypoint_confidences.end(), 0.0) /
                                       t.keypoint_confidences.size();
    if (mean_conf >= options_.track_min_confidence) {
      if (auto roi = KeypointBox(t.keypoints_px, t.keypoint_confidences, 0.5 * options_.track_min_confidence,
                                 frame.cols, frame.rows)) {
        session->tracked.push_back({*roi, static_cast<float>(mean_conf),
                                    t.side.settled ? std::optional<shoe::Side>(t.side.side) : std::nullopt});
      }
    }
    result.shoes.push_back(std::move(s));
  }
  // Held poses of tracks that ended go with them.
  for (auto it = session->last_good.begin(); it != session->last_good.end();) {
    const bool alive = std::any_of(tracks.begin(), tracks.end(), [&](const auto& t) { return t.track_id == it->first; });
    it = alive ? std::next(it) : session->last_good.erase(it);
  }
  return result;
}

void FramePipeline::ShowPlausiblePose(const temporal::TrackedShoe& t, const PlausibilityVerdict& raw,
                                      const geometry::Intrinsics& k, SessionState* session, PipelineShoe* s) const {
  const PlausibilityOptions& o = options_.plausibility;
  const shoe::Side side = t.side.side;
  PlausibilityVerdict verdict = raw;
  // The filtered pose is what would be drawn: it must pass too (against the smoothed box).
  if (verdict.ok() && t.cam_from_model && o.enabled) {
    verdict = CheckPoseGeometry(*t.cam_from_model, t.box_px, ModelPoints(side), k, o);
  }
  if (verdict.ok() && t.cam_from_model) {
    s->cam_from_model = t.cam_from_model;
    s->display = PoseDisplay::kShown;
    s->rejection = PoseRejection::kNone;
    session->last_good[t.track_id] = {*t.cam_from_model, side, 0};
    return;
  }
  s->rejection = verdict.ok() ? PoseRejection::kNoPose : verdict.rejection;
  s->rejection_detail = verdict.detail;
  s->cam_from_model.reset();
  s->display = PoseDisplay::kHidden;
  auto held = session->last_good.find(t.track_id);
  if (held == session->last_good.end()) return;
  GoodPose& g = held->second;
  // A held pose is the last good one, still of the same side's model and still fitting
  // this frame's box.
  if (g.side == side && g.frames_held < o.hold_frames &&
      CheckPoseGeometry(g.cam_from_model, t.box_px, ModelPoints(side), k, o).ok()) {
    ++g.frames_held;
    s->cam_from_model = g.cam_from_model;
    s->display = PoseDisplay::kHeld;
  }
}

}  // namespace vton::core::pipeline
