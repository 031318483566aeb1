#include "core/pipeline/shoe_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace vton::core::pipeline {
namespace {

// The share of a crop's confident keypoints that lie where its own leg mask sees leg
// (0 when it has no mask or no confident keypoint).
double KeypointsOnLegShare(const inference::ShoeKeypoints& kp, double min_confidence) {
  const inference::LegMaskCrop& m = kp.leg_mask;
  if (m.empty()) return 0;
  int confident = 0, on_leg = 0;
  for (const geometry::Keypoint2d& k : kp.keypoints) {
    if (k.confidence < min_confidence) continue;
    ++confident;
    const cv::Vec3d p(k.px.x(), k.px.y(), 1.0);
    // heatmap_from_frame puts cell centres on whole numbers (keypointloc.cc).
    const int x = static_cast<int>(std::lround(m.heatmap_from_frame.row(0).dot(p.t())));
    const int y = static_cast<int>(std::lround(m.heatmap_from_frame.row(1).dot(p.t())));
    if (x >= 0 && y >= 0 && x < m.logits.cols && y < m.logits.rows && m.logits.at<float>(y, x) > 0) ++on_leg;
  }
  return confident ? double(on_leg) / confident : 0;
}

int64_t MicrosSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count();
}

// The box of the confident keypoints (the next frame's ROI), or nothing.
std::optional<geometry::Box2f> KeypointBox(const std::vector<geometry::Keypoint2d>& keypoints, double min_conf,
                                           int width, int height) {
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  int n = 0;
  for (const geometry::Keypoint2d& k : keypoints) {
    if (k.confidence < min_conf) continue;
    x0 = std::min(x0, k.px.x()), y0 = std::min(y0, k.px.y());
    x1 = std::max(x1, k.px.x()), y1 = std::max(y1, k.px.y());
    ++n;
  }
  if (n < 6 || x1 - x0 < 4 || y1 - y0 < 4) return std::nullopt;
  x0 = std::max(0.0, x0), y0 = std::max(0.0, y0), x1 = std::min<double>(width, x1), y1 = std::min<double>(height, y1);
  if (x1 <= x0 || y1 <= y0) return std::nullopt;
  return geometry::Box2f{float(x0), float(y0), float(x1 - x0), float(y1 - y0)};
}

// The box of a model's points projected at a pose, clipped to the frame (as KeypointBox
// clips), or none when a point lies behind the camera or the box is under 4 px or outside.
std::optional<geometry::Box2f> ProjectedBox(const geometry::Rigid3d& cam_from_model,
                                            const std::vector<Eigen::Vector3d>& model, const geometry::Intrinsics& k) {
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const Eigen::Vector3d& p : model) {
    const Eigen::Vector3d c = cam_from_model * p;
    if (c.z() <= 0) return std::nullopt;
    const Eigen::Vector2d u = geometry::Project(k, c);
    x0 = std::min(x0, u.x()), y0 = std::min(y0, u.y()), x1 = std::max(x1, u.x()), y1 = std::max(y1, u.y());
  }
  if (model.size() < 6 || x1 - x0 < 4 || y1 - y0 < 4) return std::nullopt;
  const geometry::Box2f box = geometry::ClippedBox(x0, y0, x1, y1, k.width, k.height);
  if (box.width <= 0 || box.height <= 0) return std::nullopt;
  return box;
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
  SideFits f{pose::SolvePnp(model_left, as_left.keypoints, k, pnp), pose::SolvePnp(model_right, as_right.keypoints, k, pnp),
             classifier};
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

absl::Status SessionPolicy::Validate() const {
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
  if (!(track_max_size_change == 0 || track_max_size_change > 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("track_max_size_change = ", track_max_size_change, " (must be > 1, or 0 = off)"));
  }
  if (!(track_max_leg_share > 0 && track_max_leg_share <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("track_max_leg_share = ", track_max_leg_share, " (must be in (0, 1]; 1 = off)"));
  }
  if (!(track_duplicate_iou > 0 && track_duplicate_iou <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("track_duplicate_iou = ", track_duplicate_iou, " (must be in (0, 1]; 1 = off)"));
  }
  if (!(track_min_confidence >= 0 && track_min_confidence <= 1) || detect_every < 0 || detect_every_when_missing < 0) {
    return absl::InvalidArgumentError(absl::StrCat("track_min_confidence = ", track_min_confidence,
                                                   ", detect_every = ", detect_every, ", detect_every_when_missing = ",
                                                   detect_every_when_missing, " are invalid"));
  }
  if (!(pnp_threshold_box_fraction >= 0 && pnp_threshold_box_fraction < 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("pnp_threshold_box_fraction = ", pnp_threshold_box_fraction, " (must be in [0, 1))"));
  }
  if (classify_settled_every < 1 || classify_settled_every > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("classify_settled_every = ", classify_settled_every, " (must be 1..1000)"));
  }
  if (absl::Status s = pnp.Validate(); !s.ok()) return s;
  if (absl::Status s = plausibility.Validate(); !s.ok()) return s;
  return tracker.Validate();
}


ShoeModelPoints::ShoeModelPoints(const shoe::CanonicalKeypoints& keypoints)
    : left(keypoints.PositionsFor(shoe::Side::kLeft)), right(keypoints.PositionsFor(shoe::Side::kRight)) {}

ShoeSession::ShoeSession(const SessionPolicy& policy, std::shared_ptr<const ShoeModelPoints> models)
    : policy_(policy), models_(std::move(models)), tracker_(policy.tracker) {}

absl::Status ShoeSession::SetIntrinsics(const geometry::Intrinsics& k) {
  if (absl::Status s = k.Validate(); !s.ok()) return s;
  intrinsics_ = k;
  has_intrinsics_ = true;
  return absl::OkStatus();
}

bool ShoeSession::NeedsDetection() const {
  const bool missing = static_cast<int>(tracked_.size()) < policy_.max_shoes && policy_.detect_every_when_missing > 0 &&
                       frames_since_detection_ >= policy_.detect_every_when_missing;
  const bool forced = missing || (policy_.detect_every > 0 && frames_since_detection_ >= policy_.detect_every);
  // stale_: a track dropped for its size change or for drifting waits for the detector.
  return !policy_.track_skips_detection || tracked_.empty() || forced || !stale_.empty();
}

absl::Status ShoeSession::CheckFrame(const cv::Mat& frame) const {
  const geometry::Intrinsics& k = intrinsics_;
  if (!has_intrinsics_) return absl::FailedPreconditionError("session: no intrinsics set before the first frame");
  if (frame.empty() || frame.type() != CV_8UC3 || frame.cols != k.width || frame.rows != k.height) {
    return absl::InvalidArgumentError(absl::StrCat("frame is ", frame.cols, "x", frame.rows, " type ", frame.type(),
                                                   "; expected 8-bit BGR ", k.width, "x", k.height));
  }
  return absl::OkStatus();
}

absl::StatusOr<FramePlan> ShoeSession::Plan(const cv::Mat& frame, const std::vector<inference::Detection>* detections) {
  if (absl::Status s = CheckFrame(frame); !s.ok()) return s;
  FramePlan plan;
  if (detections != nullptr) {
    plan.detector_ran = true;
    frames_since_detection_ = 0;
    for (const auto& d : *detections) {
      if (static_cast<int>(plan.rois.size()) >= policy_.max_shoes) break;
      Roi roi;
      roi.box_px = d.box_px;
      roi.score = d.score;
      // A detection on a tracked shoe keeps that track's pose as PnP's prior, and its
      // side, settled or guessed (one KeyPointLoc crop, not two), when the boxes agree well.
      float best = 0.3f;
      for (const std::vector<Roi>* list : {&tracked_, &stale_}) {
        for (const Roi& t : *list) {
          if (const float iou = geometry::IoU(d.box_px, t.box_px); iou > best) {
            best = iou;
            roi.prior_cam_from_model = t.prior_cam_from_model;
            roi.side = iou >= 0.5f ? t.side : std::nullopt;
            roi.side_settled = iou >= 0.5f && t.side_settled;
            roi.frames_unclassified = t.frames_unclassified;
          }
        }
      }
      plan.rois.push_back(std::move(roi));
    }
  } else {
    ++frames_since_detection_;
    plan.rois = tracked_;
  }
  for (const Roi& r : plan.rois) {
    const bool vote = !r.side_settled || r.frames_unclassified + 1 >= policy_.classify_settled_every;
    plan.classifier_row.push_back(vote ? static_cast<int>(plan.classifier_rows.size()) : -1);
    if (vote) plan.classifier_rows.push_back({frame, r.box_px});
    std::array<int, 2> rows{-1, -1};
    auto add = [&](shoe::Side s) {
      rows[s == shoe::Side::kLeft ? 0 : 1] = static_cast<int>(plan.keypoint_rows.size());
      plan.keypoint_rows.push_back({frame, r.box_px, s});
    };
    if (r.side && (r.side_settled || !policy_.unsettled_two_crops) && !policy_.side_from_pose) {
      add(*r.side);
    } else {
      add(shoe::Side::kLeft);
      add(shoe::Side::kRight);
    }
    plan.keypoint_row.push_back(rows);
  }
  return plan;
}

// One ROI's way through Finish: its crops' rows, the side evidence, the labelling its
// keypoints are taken with and the pose of it, and the plausibility verdict.
struct ShoeSession::RoiFit {
  const Roi* roi = nullptr;
  int classifier_row = -1;              // FramePlan::classifier_row
  std::array<int, 2> keypoint_row{};    // FramePlan::keypoint_row: as left, as right
  inference::SidePrediction side;       // own evidence, then the frame's decision (DecideSides)
  shoe::Side labelled = shoe::Side::kLeft;  // the side its keypoints (and pose) are taken as
  int keypoints = -1;                   // the keypoint set of that labelling
  absl::StatusOr<pose::PnpResult> pose = absl::UnknownError("no pose");
  std::optional<absl::StatusOr<pose::PnpResult>> other;  // side_from_pose: the other side's fit
  double rms_px = 0;
  PlausibilityVerdict verdict{PoseRejection::kNoPose, "PnP found no pose"};
  int RowOf(shoe::Side s) const { return keypoint_row[s == shoe::Side::kLeft ? 0 : 1]; }
};

absl::StatusOr<FrameResult> ShoeSession::Finish(const FramePlan& plan,
                                                const std::vector<inference::SidePrediction>& classified,
                                                std::vector<inference::ShoeKeypoints> keypoints, double time_s) {
  if (classified.size() != plan.classifier_rows.size() || keypoints.size() != plan.keypoint_rows.size()) {
    return absl::InvalidArgumentError(absl::StrCat("session: ", classified.size(), " side predictions and ",
                                                   keypoints.size(), " keypoint sets for a plan of ",
                                                   plan.classifier_rows.size(), " classifier and ",
                                                   plan.keypoint_rows.size(), " keypoint crops"));
  }
  const auto t_pose = std::chrono::steady_clock::now();
  FrameResult result;
  result.detector_ran = plan.detector_ran;
  std::vector<RoiFit> fits = FitPoses(plan, classified, keypoints, &result.pnp);
  DecidePair(keypoints, &fits, &result.pnp);
  const std::vector<temporal::ShoeObservation> observations = Observe(keypoints, &fits);
  const auto tracks = tracker_.Update(observations, time_s);
  result.times.pose_us = MicrosSince(t_pose);
  tracked_.clear();
  stale_.clear();
  for (const auto& t : tracks) {
    if (!t.observed) continue;
    const RoiFit& fit = fits[static_cast<size_t>(t.observation)];  // the observation this track took
    PipelineShoe& shoe = result.shoes.emplace_back(Report(t, fit));
    PlanNextRoi(plan, t, fit, keypoints[fit.keypoints], shoe);
    shoe.leg_mask = std::move(keypoints[fit.keypoints].leg_mask);  // after PlanNextRoi has read it
  }
  DropDuplicateTracks();
  // Held poses of tracks that ended go with them.
  for (auto it = last_good_.begin(); it != last_good_.end();) {
    const bool alive = std::any_of(tracks.begin(), tracks.end(), [&](const auto& t) { return t.track_id == it->first; });
    it = alive ? std::next(it) : last_good_.erase(it);
  }
  return result;
}

absl::StatusOr<pose::PnpResult> ShoeSession::Fit(const Roi& roi, shoe::Side side, const inference::ShoeKeypoints& kp,
                                                 PnpStats* stats) const {
  const geometry::Intrinsics& k = intrinsics_;
  const geometry::Rigid3d* prior = roi.prior_cam_from_model ? &*roi.prior_cam_from_model : nullptr;
  // pnp_threshold_box_fraction: the search's pixel bounds grow with a large box.
  const double scale = std::max(1.0, policy_.pnp_threshold_box_fraction *
                                         std::max(roi.box_px.width, roi.box_px.height) / policy_.pnp.ransac_threshold_px);
  pose::PnpOptions pnp = policy_.pnp;
  pnp.ransac_threshold_px *= scale;
  pnp.huber_px *= scale;
  auto r = pose::SolvePnp(models_->For(side), kp.keypoints, k, pnp, prior);
  // The rules judge the pose by the fixed threshold's measure, whatever the search used.
  if (r.ok() && scale > 1) {
    r->rms_reprojection_px =
        pose::ConsensusRms(models_->For(side), kp.keypoints, k, r->cam_from_model, policy_.pnp);
  }
  ++stats->solves;
  if (r.ok()) stats->from_prior += r->from_prior, stats->ransac_iterations += r->ransac_iterations;
  return r;
}

// Each ROI's own side evidence (a ROI the classifier skipped has none: p = 0.5 is
// log-odds 0, and the pair prior may still speak), the side its keypoints are labelled
// as (its only crop's, or the classifier's when it has both; side_from_pose: the better
// fit of the two), and the pose of that labelling.
std::vector<ShoeSession::RoiFit> ShoeSession::FitPoses(const FramePlan& plan,
                                                       const std::vector<inference::SidePrediction>& classified,
                                                       const std::vector<inference::ShoeKeypoints>& keypoints,
                                                       PnpStats* stats) const {
  std::vector<RoiFit> fits(plan.rois.size());
  for (size_t i = 0; i < fits.size(); ++i) {
    RoiFit& f = fits[i];
    f.roi = &plan.rois[i];
    f.classifier_row = plan.classifier_row[i];
    f.keypoint_row = plan.keypoint_row[i];
    f.side = f.classifier_row >= 0 ? classified[f.classifier_row]
                                   : inference::SidePrediction{f.roi->side.value_or(shoe::Side::kLeft), 0.5f};
  }
  for (RoiFit& f : fits) {
    const int l = f.RowOf(shoe::Side::kLeft), r = f.RowOf(shoe::Side::kRight);
    if (policy_.side_from_pose) {
      SideFits both = FitBothSides(models_->left, models_->right, keypoints[l], keypoints[r], f.side, intrinsics_,
                                   policy_.pnp, policy_.side_pose_sigma_px);
      f.side = both.side;
      f.labelled = both.side.side;
      const bool right = f.labelled == shoe::Side::kRight;
      f.pose = std::move(right ? both.right : both.left);
      f.other = std::move(right ? both.left : both.right);
    } else {
      f.labelled = l >= 0 && r >= 0 ? f.side.side : (l >= 0 ? shoe::Side::kLeft : shoe::Side::kRight);
      f.pose = Fit(*f.roi, f.labelled, keypoints[f.RowOf(f.labelled)], stats);
    }
  }
  return fits;
}

// The pair of feet (DecideSides) over the frame's poses. A shoe the pair turned over takes
// its crop labelled as the decided side, when it has one (an untracked ROI has both); a
// tracked ROI keeps its track's labelling this frame, and the decision goes to the side
// filter as evidence.
void ShoeSession::DecidePair(const std::vector<inference::ShoeKeypoints>& keypoints, std::vector<RoiFit>* fits,
                             PnpStats* stats) const {
  std::vector<inference::SidePrediction> own;
  std::vector<std::optional<geometry::Rigid3d>> cams;
  for (const RoiFit& f : *fits) {
    own.push_back(f.side);
    cams.push_back(f.pose.ok() ? std::optional<geometry::Rigid3d>(f.pose->cam_from_model) : std::nullopt);
  }
  const auto decided = DecideSides(own, cams, intrinsics_, policy_.pair_log_odds, policy_.pair_max_distance_m);
  for (size_t i = 0; i < fits->size(); ++i) {
    RoiFit& f = (*fits)[i];
    f.keypoints = f.RowOf(f.labelled);
    if (decided[i].side != f.labelled && f.RowOf(decided[i].side) >= 0) {
      f.labelled = decided[i].side;
      f.keypoints = f.RowOf(f.labelled);
      f.pose = f.other ? std::move(*f.other) : Fit(*f.roi, f.labelled, keypoints[f.keypoints], stats);
    }
    f.side = decided[i];
  }
}

// What the tracker is told of each ROI, and the plausibility verdict on its pose: an
// implausible pose does not reach the pose filter (it would drag it away).
std::vector<temporal::ShoeObservation> ShoeSession::Observe(const std::vector<inference::ShoeKeypoints>& keypoints,
                                                            std::vector<RoiFit>* fits) const {
  std::vector<temporal::ShoeObservation> observations;
  for (RoiFit& f : *fits) {
    const inference::ShoeKeypoints& kp = keypoints[f.keypoints];
    temporal::ShoeObservation o;
    o.box_px = f.roi->box_px;
    o.score = f.roi->score;
    o.keypoints = kp.keypoints;
    o.side_raw = f.side.side;
    o.side_confidence = f.side.confidence;
    if (f.pose.ok()) {
      f.rms_px = f.pose->rms_reprojection_px;
      f.verdict = policy_.plausibility.enabled
                      ? CheckPose(f.pose->cam_from_model, {f.roi->box_px, geometry::Confidences(kp.keypoints), f.rms_px},
                                  models_->For(f.labelled), intrinsics_, policy_.plausibility)
                      : PlausibilityVerdict{};
      if (f.verdict.ok()) o.cam_from_model = f.pose->cam_from_model;
    } else {
      f.verdict.detail = std::string(f.pose.status().message());
    }
    observations.push_back(std::move(o));
  }
  return observations;
}

// The result of one observed track (but its leg mask): the tracker's smoothed state and
// the pose to draw (ShowPlausiblePose).
PipelineShoe ShoeSession::Report(const temporal::TrackedShoe& t, const RoiFit& fit) {
  PipelineShoe s;
  s.track_id = t.track_id;
  s.score = t.score;
  s.side = t.side;
  s.box_px = t.box_px;
  s.keypoints = t.keypoints;
  ShowPlausiblePose(t, fit.verdict, fit.labelled, &s);
  s.reprojection_error_px = fit.rms_px;
  s.side_confidence_raw = fit.side.confidence;
  return s;
}

// The next frame's ROI of a track, from its confident keypoints (a shown one's: its
// model at the drawn pose), into tracked_; or into stale_ when it has grown or shrunk too
// much or drifted off its shoe (the detector decides there).
void ShoeSession::PlanNextRoi(const FramePlan& plan, const temporal::TrackedShoe& t, const RoiFit& fit,
                              const inference::ShoeKeypoints& keypoints, const PipelineShoe& shown) {
  const geometry::Intrinsics& k = intrinsics_;
  const double leg_share = policy_.track_max_leg_share < 1
                               ? KeypointsOnLegShare(keypoints, policy_.plausibility.keypoint_confidence)
                               : 0.0;
  double conf_sum = 0;
  for (const geometry::Keypoint2d& kp : t.keypoints) conf_sum += kp.confidence;
  const double mean_conf = t.keypoints.empty() ? 0.0 : conf_sum / t.keypoints.size();
  if (mean_conf < policy_.track_min_confidence) return;
  // A track goes on where enough keypoints are confident; a shown one's ROI is its model.
  std::optional<geometry::Box2f> roi =
      KeypointBox(t.keypoints, 0.5 * policy_.track_min_confidence, k.width, k.height);
  if (roi && policy_.roi_from_pose && shown.display == PoseDisplay::kShown && shown.cam_from_model) {
    if (auto drawn = ProjectedBox(*shown.cam_from_model, models_->For(fit.labelled), k)) roi = drawn;
  }
  if (!roi) return;
  Roi next;
  // The size reference: this ROI box (keypoints' or model's) on the frame the track was
  // detected on (like with like: both are tighter than the detector's box).
  const float side = std::sqrt(roi->width * roi->height);
  next.reference_side_px = plan.detector_ran ? side : fit.roi->reference_side_px;
  const double max_change = policy_.track_max_size_change;
  const bool tracked_frame = !plan.detector_ran && policy_.track_skips_detection;
  const bool resized = tracked_frame && max_change > 0 && next.reference_side_px > 0 &&
                       (side > max_change * next.reference_side_px || max_change * side < next.reference_side_px);
  // Drifted off its shoe (SessionPolicy::redetect_on_rejection, track_max_leg_share).
  const bool drifted = tracked_frame && ((policy_.redetect_on_rejection && !fit.verdict.ok()) ||
                                         (policy_.track_max_leg_share < 1 && leg_share >= policy_.track_max_leg_share));
  next.box_px = *roi;
  next.score = static_cast<float>(mean_conf);
  next.side = t.side.side;
  next.side_settled = t.side.settled;
  next.frames_unclassified = fit.classifier_row >= 0 ? 0 : fit.roi->frames_unclassified + 1;
  // A drifted track's pose is not a prior for the detection that replaces it.
  if (fit.pose.ok() && fit.verdict.ok() && !drifted) next.prior_cam_from_model = fit.pose->cam_from_model;
  if (resized || drifted) {         // grown or shrunk too much, or off its shoe: the detector decides
    next.box_px = fit.roi->box_px;  // this frame's box, before the change, for matching
    stale_.push_back(std::move(next));  // the detection on it keeps its side and prior
  } else {
    tracked_.push_back(std::move(next));
  }
}

// Two tracks on one shoe: the detector's NMS over the next frame's ROIs, in their order.
void ShoeSession::DropDuplicateTracks() {
  if (policy_.track_duplicate_iou >= 1 || tracked_.size() < 2) return;
  std::vector<geometry::Box2f> boxes;
  std::vector<float> scores;
  for (const Roi& r : tracked_) boxes.push_back(r.box_px), scores.push_back(r.score);
  std::vector<size_t> kept = geometry::GreedyNms(boxes, scores, policy_.track_duplicate_iou);
  std::sort(kept.begin(), kept.end());
  std::vector<Roi> rois;
  for (size_t i : kept) rois.push_back(std::move(tracked_[i]));
  tracked_ = std::move(rois);
}

void ShoeSession::ShowPlausiblePose(const temporal::TrackedShoe& t, const PlausibilityVerdict& raw, shoe::Side fitted,
                                    PipelineShoe* s) {
  const geometry::Intrinsics& k = intrinsics_;
  const PlausibilityOptions& o = policy_.plausibility;
  // The side the shoe is drawn as is the one its pose was fitted with: when the side
  // filter turns a track over, the frame's one crop was still taken as the old side, so the
  // result says the old side once more and the next frame's crop (taken as the new side)
  // carries the change. Mesh and pose always belong together.
  const shoe::Side side = fitted;
  if (s->side.side != fitted) {
    s->side.side = fitted;
    s->side.agreement = 1 - s->side.agreement;  // the window's share of the side reported
  }
  PlausibilityVerdict verdict = raw;
  // The filtered pose is what would be drawn: it must pass too (against the smoothed box).
  if (verdict.ok() && t.cam_from_model && o.enabled) {
    verdict = CheckPoseGeometry(*t.cam_from_model, t.box_px, models_->For(side), k, o);
  }
  if (verdict.ok() && t.cam_from_model) {
    s->cam_from_model = t.cam_from_model;
    s->display = PoseDisplay::kShown;
    s->pose_velocity = t.pose_velocity;
    s->rejection = PoseRejection::kNone;
    last_good_[t.track_id] = {*t.cam_from_model, side, 0};
    return;
  }
  s->rejection = verdict.ok() ? PoseRejection::kNoPose : verdict.rejection;
  s->rejection_detail = verdict.detail;
  s->cam_from_model.reset();
  s->display = PoseDisplay::kHidden;
  auto held = last_good_.find(t.track_id);
  if (held == last_good_.end()) return;
  GoodPose& g = held->second;
  // A held pose is the last good one, still of the same side's model and still fitting
  // this frame's box.
  if (g.side == side && g.frames_held < o.hold_frames &&
      CheckPoseGeometry(g.cam_from_model, t.box_px, models_->For(side), k, o).ok()) {
    ++g.frames_held;
    s->cam_from_model = g.cam_from_model;
    s->display = PoseDisplay::kHeld;
  }
}

}  // namespace vton::core::pipeline
