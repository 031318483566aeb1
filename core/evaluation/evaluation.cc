#include "core/evaluation/evaluation.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/side_classifier.h"
#include "core/metrics/metrics.h"
#include "core/pose/solve_pnp.h"

namespace vton::core::evaluation {
namespace {

namespace fs = std::filesystem;
constexpr double kFailedOpaDeg = 90.0;  // a shoe without a pose counts as a right angle off

using metrics::Mean;
using metrics::Median;

absl::StatusOr<cv::Mat> ReadImage(const dataset::Dataset& ds, const std::string& rel, int flags) {
  cv::Mat m = cv::imread(ds.root + "/" + rel, flags);
  if (m.empty()) return absl::NotFoundError(absl::StrCat("cannot read image file '", ds.root, "/", rel, "'"));
  return m;
}

// The frame rectangle the KeyPointLoc crop of a box covers (clipped to the frame).
cv::Rect CropFootprint(const geometry::Box2f& box, const inference::KeyPointLocOptions& o, cv::Size frame) {
  cv::Matx23d crop_from_frame = inference::CropFromFrame(box, o.input_size, o.crop_scale);
  cv::Matx23d frame_from_crop;
  cv::invertAffineTransform(crop_from_frame, frame_from_crop);
  std::vector<cv::Point2f> corners;
  for (double x : {0.0, double(o.input_size)}) {
    for (double y : {0.0, double(o.input_size)}) {
      const cv::Vec3d p(x, y, 1.0);
      corners.emplace_back(float(frame_from_crop.row(0).dot(p.t())), float(frame_from_crop.row(1).dot(p.t())));
    }
  }
  return cv::boundingRect(corners) & cv::Rect(0, 0, frame.width, frame.height);
}

// Greedy best-IoU matching of ground truth to predictions; returns truth -> prediction.
std::vector<int> MatchBoxes(const std::vector<geometry::Box2f>& truth, const std::vector<geometry::Box2f>& pred,
                            float min_iou) {
  std::vector<int> match(truth.size(), -1);
  std::vector<bool> used(pred.size(), false);
  for (;;) {
    float best = min_iou;
    int bt = -1, bp = -1;
    for (size_t t = 0; t < truth.size(); ++t) {
      if (match[t] >= 0) continue;
      for (size_t p = 0; p < pred.size(); ++p) {
        if (used[p]) continue;
        const float iou = geometry::IoU(truth[t], pred[p]);
        if (iou >= best) best = iou, bt = int(t), bp = int(p);
      }
    }
    if (bt < 0) return match;
    match[bt] = bp;
    used[bp] = true;
  }
}

double PoseOpa(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector2d>& pts,
               const std::vector<double>& conf, const geometry::Intrinsics& k, const pose::PnpOptions& o,
               const geometry::Rigid3d& truth) {
  auto r = pose::SolvePnp(model, pts, conf, k, o);
  return r.ok() ? metrics::OpaDeg(r->cam_from_model, truth) : kFailedOpaDeg;
}

// The shoes a pipeline result draws (shown or held): their silhouettes and poses.
struct DrawnShoes {
  std::vector<cv::Mat> masks;
  std::vector<DrawnShoe> poses;
};
DrawnShoes DrawnSilhouettes(const pipeline::FrameResult& r, const DrawnShoeModel& model, const geometry::Intrinsics& k) {
  DrawnShoes out;
  for (const auto& s : r.shoes) {
    if (s.display == pipeline::PoseDisplay::kHidden || !s.cam_from_model) continue;
    out.poses.push_back({*s.cam_from_model, s.side.side});
    out.masks.push_back(model.silhouette->Draw(*s.cam_from_model, s.side.side, k));
  }
  return out;
}

// The true shoes of an image that have a silhouette (the empty ones left out): the masks,
// and which of im.shoes each one is.
struct TrueShoes {
  std::vector<cv::Mat> masks;
  std::vector<size_t> shoe;
};
absl::StatusOr<TrueShoes> TruthSilhouettes(const dataset::Dataset& split, const dataset::ImageAnnotation& im) {
  auto all = LoadShoeSilhouettes(split, im);
  if (!all.ok()) return all.status();
  TrueShoes out;
  for (size_t j = 0; j < all->size(); ++j) {
    if (cv::countNonZero((*all)[j]) == 0) continue;
    out.masks.push_back((*all)[j]);
    out.shoe.push_back(j);
  }
  return out;
}

// The IoU of the catalog shoe drawn at each true shoe's true pose (the true shoes with one).
std::vector<double> IoUAtTruePose(const TrueShoes& truth, const dataset::ImageAnnotation& im,
                                  const DrawnShoeModel& model) {
  std::vector<double> out;
  for (size_t t = 0; t < truth.masks.size(); ++t) {
    const auto& shoe = im.shoes[truth.shoe[t]];
    if (!shoe.has_pose) continue;
    const cv::Mat at_truth = model.silhouette->Draw(shoe.CamFromModel(), shoe.side, im.intrinsics);
    out.push_back(MatchCover({at_truth}, {truth.masks[t]}).truth_iou[0]);
  }
  return out;
}

bool HasSilhouettes(const dataset::ImageAnnotation& im) {
  return !im.shoe_silhouettes.empty() || !im.shoe_labels.empty() || !im.shoe_mask.empty();
}

}  // namespace

absl::StatusOr<KeypointsBothSides> RunBothSides(inference::KeyPointLoc& kpl, const cv::Mat& frame_bgr,
                                                const std::vector<geometry::Box2f>& boxes_px) {
  const size_t n = boxes_px.size();
  std::vector<geometry::Box2f> both = boxes_px;
  both.insert(both.end(), boxes_px.begin(), boxes_px.end());
  std::vector<shoe::Side> as(n, shoe::Side::kLeft);
  as.resize(2 * n, shoe::Side::kRight);
  auto kps = kpl.Run(frame_bgr, both, as);
  if (!kps.ok()) return kps.status();
  KeypointsBothSides out;
  out.as_left.assign(std::make_move_iterator(kps->begin()), std::make_move_iterator(kps->begin() + n));
  out.as_right.assign(std::make_move_iterator(kps->begin() + n), std::make_move_iterator(kps->end()));
  return out;
}

absl::StatusOr<ImageMetrics> EvaluateImages(const dataset::Dataset& split, const shoe::CanonicalKeypoints& keypoints,
                                            const EvalOptions& options) {
  const auto& po = options.pipeline;
  // AP is measured over the whole score range: the detector keeps boxes down to the AP threshold.
  inference::NetworksOptions networks_options = po;
  networks_options.detector.score_threshold = std::min(po.detector.score_threshold, options.ap_score_threshold);
  auto networks = inference::LoadNetworks(networks_options);
  if (!networks.ok()) return networks.status();
  auto& det = networks->detector;
  auto& cls = networks->classifier;
  auto& kpl = networks->keypointloc;
  const inference::KeyPointLocOptions& kpl_options = kpl->options();  // input_size resolved
  const auto model_left = keypoints.PositionsFor(shoe::Side::kLeft);
  const auto model_right = keypoints.PositionsFor(shoe::Side::kRight);
  for (int j : options.ablation_keypoints) {
    if (j < 6 || j > keypoints.size()) {
      return absl::InvalidArgumentError(absl::StrCat("ablation_keypoints: ", j, " (must be 6..", keypoints.size(), ")"));
    }
  }

  auto pipe = pipeline::FramePipeline::Create(po, keypoints);
  if (!pipe.ok()) return pipe.status();
  if (absl::Status s = options.ceiling.Validate(); !s.ok()) return s;
  ImageMetrics m;
  WorstFrames worst(options.worst_frames);
  std::vector<metrics::ScoredBox> detections, truths;
  std::vector<int> side_pred, side_true, side_combined, side_final;
  double px_err = 0, mm_err = 0;
  int px_n = 0, mm_n = 0;
  std::vector<double> ious, opa, opa_true;
  int found = 0, false_positives = 0, negative_false_positives = 0;
  std::vector<std::vector<double>> ablation(options.ablation_keypoints.size());
  const int n = options.max_images > 0 ? std::min<int>(options.max_images, split.images.size()) : split.images.size();
  for (int i = 0; i < n; ++i) {
    const auto& im = split.images[i];
    auto frame = ReadImage(split, im.file, cv::IMREAD_COLOR);
    if (!frame.ok()) return frame.status();
    cv::Mat truth_mask;
    if (!im.mask.empty()) {
      auto mk = ReadImage(split, im.mask, cv::IMREAD_GRAYSCALE);
      if (!mk.ok()) return mk.status();
      truth_mask = *mk;
    }
    ++m.images;
    pipeline::ShoeSession session = (*pipe)->NewSession();
    auto run = (*pipe)->Process(*frame, im.intrinsics, 0.0, &session);
    if (!run.ok()) return run.status();
    if (options.drawn_shoe.silhouette && HasSilhouettes(im)) {
      auto truth = TruthSilhouettes(split, im);
      if (!truth.ok()) return truth.status();
      const DrawnShoes drawn = DrawnSilhouettes(*run, options.drawn_shoe, im.intrinsics);
      const CoverMatch match = MatchCover(drawn.masks, truth->masks);
      m.cover.Add(match);
      for (size_t t = 0; options.cover_ceiling && t < truth->masks.size(); ++t) {
        std::vector<DrawnShoe> starts;
        const auto& shoe = im.shoes[truth->shoe[t]];
        if (shoe.has_pose) starts.push_back({shoe.CamFromModel(), shoe.side});
        if (match.truth_drawn[t] >= 0) starts.push_back(drawn.poses[match.truth_drawn[t]]);
        m.cover.ceiling.push_back(
            CoverCeiling(options.drawn_shoe, truth->masks[t], im.intrinsics, starts, options.ceiling));
      }
      const double score = FrameCoverScore(match);
      if (worst.Wants(score)) {
        worst.Add({score, im.file,
                   CoverTile(*frame, truth->masks, drawn.masks, match, absl::StrFormat("%s  cover %.2f", im.file, score))});
      }
    }
    for (const auto& s : run->shoes) {
      ++m.pipeline_shoes;
      m.pipeline_shown += s.display != pipeline::PoseDisplay::kHidden;
      if (s.display == pipeline::PoseDisplay::kHidden) {
        ++m.pipeline_hidden;
        ++m.pipeline_rejections[pipeline::PoseRejectionName(s.rejection)];
      }
    }
    auto d = det->Run({*frame});
    if (!d.ok()) return d.status();
    std::vector<geometry::Box2f> boxes, operating;
    for (const auto& x : (*d)[0]) {
      detections.push_back({i, x.box_px, x.score});
      if (x.score >= po.detector.score_threshold) operating.push_back(x.box_px);
    }
    for (const auto& s : im.shoes) {
      truths.push_back({i, s.box_px, 1});
      boxes.push_back(s.box_px);
    }
    const std::vector<int> matched = MatchBoxes(boxes, operating, 0.5f);
    const int hits = static_cast<int>(std::count_if(matched.begin(), matched.end(), [](int p) { return p >= 0; }));
    found += hits;
    false_positives += static_cast<int>(operating.size()) - hits;
    if (boxes.empty()) {
      ++m.negative_images;
      negative_false_positives += static_cast<int>(operating.size());
      continue;
    }
    auto sides = cls->Run(*frame, boxes);
    if (!sides.ok()) return sides.status();
    // The true side's labelling measures the network on its own, the pipeline's side's
    // labelling gives the pipeline's pose.
    const size_t n = boxes.size();
    auto kps = RunBothSides(*kpl, *frame, boxes);
    if (!kps.ok()) return kps.status();
    std::vector<inference::SidePrediction> own;  // each shoe's own side (classifier, + PnP when on)
    std::vector<std::optional<geometry::Rigid3d>> own_pose;
    std::vector<pipeline::SideFits> image_fits;
    for (size_t j = 0; j < n; ++j) {
      const auto& s = im.shoes[j];
      const auto& as_left = kps->as_left[j];
      const auto& as_right = kps->as_right[j];
      // Told the true side, or the classifier's where the side is not labelled.
      const shoe::Side told = s.side_known ? s.side : (*sides)[j].side;
      const auto& kp = told == shoe::Side::kLeft ? as_left : as_right;
      ++m.shoes;
      if (s.side_known) {
        ++m.side_shoes;
        side_pred.push_back((*sides)[j].side == shoe::Side::kRight);
        side_true.push_back(s.side == shoe::Side::kRight);
      }
      if (s.has_keypoints) ++m.keypoint_shoes;
      // MPJPE in px of a 160-px crop whatever the model's crop size (the cards' unit).
      const double to_crop = 160.0 / (kpl_options.crop_scale * std::max<double>({s.box_px.width, s.box_px.height, 1.0}));
      for (size_t k = 0; k < s.keypoints_px.size() && k < kp.keypoints.size(); ++k) {
        if (!s.visible[k]) continue;
        px_err += (kp.keypoints[k].px - s.keypoints_px[k]).norm() * to_crop;
        ++px_n;
      }
      if (!truth_mask.empty()) {
        const cv::Rect roi = CropFootprint(s.box_px, kpl_options, frame->size());
        if (roi.area() > 0) {
          auto iou = metrics::MaskIoU(kp.leg_mask.InFrame(frame->size())(roi), truth_mask(roi));
          if (!iou.ok()) return iou.status();
          ious.push_back(*iou);
          ++m.mask_shoes;
        }
      }
      const pipeline::SideFits fits = pipeline::FitBothSides(model_left, model_right, as_left, as_right, (*sides)[j],
                                                             im.intrinsics, po.session.pnp, po.session.side_pose_sigma_px);
      if (s.side_known) side_combined.push_back(fits.side.side == shoe::Side::kRight);
      own.push_back(po.session.side_from_pose ? fits.side : (*sides)[j]);
      const auto& fit_own = fits.For(own.back().side);
      own_pose.push_back(fit_own.ok() ? std::optional<geometry::Rigid3d>(fit_own->cam_from_model) : std::nullopt);
      image_fits.push_back(fits);
      if (!s.has_pose) continue;
      ++m.pose_shoes;
      const geometry::Rigid3d truth = s.CamFromModel();
      const auto& model_true = told == shoe::Side::kLeft ? model_left : model_right;
      const auto& fit_true = fits.For(told);
      opa_true.push_back(fit_true.ok() ? metrics::OpaDeg(fit_true->cam_from_model, truth) : kFailedOpaDeg);
      if (fit_true.ok()) {
        mm_err += metrics::MpjpeMm(model_true, fit_true->cam_from_model, truth);
        ++mm_n;
      } else {
        ++m.pnp_failures;
      }
      for (size_t a = 0; a < options.ablation_keypoints.size(); ++a) {
        const int jn = options.ablation_keypoints[a];
        const std::vector<Eigen::Vector3d> sub_model(model_true.begin(), model_true.begin() + jn);
        const std::vector<geometry::Keypoint2d> sub(kp.keypoints.begin(), kp.keypoints.begin() + jn);
        ablation[a].push_back(PoseOpa(sub_model, geometry::Positions(sub), geometry::Confidences(sub), im.intrinsics,
                                      po.session.pnp, truth));
      }
    }
    // The pipeline's side: the frame's decision (pair prior), and its pose.
    const auto decided = pipeline::DecideSides(own, own_pose, im.intrinsics, po.session.pair_log_odds, po.session.pair_max_distance_m);
    for (size_t j = 0; j < n; ++j) {
      if (im.shoes[j].side_known) side_final.push_back(decided[j].side == shoe::Side::kRight);
      if (!im.shoes[j].has_pose) continue;
      const auto& fit_used = image_fits[j].For(decided[j].side);
      opa.push_back(fit_used.ok() ? metrics::OpaDeg(fit_used->cam_from_model, im.shoes[j].CamFromModel())
                                  : kFailedOpaDeg);
    }
  }
  if (truths.empty()) return absl::InvalidArgumentError(absl::StrCat("split '", split.split, "' has no annotated shoes"));
  auto ap = metrics::AveragePrecision(detections, truths, 0.5);
  if (!ap.ok()) return ap.status();
  m.ap50 = *ap;
  m.recall = static_cast<double>(found) / truths.size();
  m.false_positives_per_image = static_cast<double>(false_positives) / std::max(1, m.images);
  m.false_positives_per_negative = static_cast<double>(negative_false_positives) / std::max(1, m.negative_images);
  if (m.side_shoes > 0) {
    auto acc = metrics::Accuracy(side_pred, side_true);
    if (!acc.ok()) return acc.status();
    m.side_acc = *acc;
    m.side_acc_with_pose = *metrics::Accuracy(side_combined, side_true);
    m.side_acc_pipeline = *metrics::Accuracy(side_final, side_true);
  }
  m.mpjpe_px_160 = px_n ? px_err / px_n : 0;
  m.mpjpe_mm = mm_n ? mm_err / mm_n : 0;
  m.leg_miou = Mean(ious);
  m.opa_mean_deg = Mean(opa);
  m.opa_median_deg = Median(opa);
  m.opa_true_side_mean_deg = Mean(opa_true);
  for (size_t a = 0; a < ablation.size(); ++a) {
    m.ablation.push_back({options.ablation_keypoints[a], Mean(ablation[a]), Median(ablation[a])});
  }
  m.worst = worst.frames();
  return m;
}

absl::StatusOr<ClipMetrics> EvaluateClips(const std::vector<dataset::Dataset>& clips,
                                          const shoe::CanonicalKeypoints& keypoints, const EvalOptions& options,
                                          StageTiming* stage_timing) {
  ClipMetrics out;
  out.clips = static_cast<int>(clips.size());
  struct Config {
    const char* name;
    bool smoothing, skip;
  };
  const Config configs[] = {{"no temporal modules, detector every frame", false, false},
                            {"temporal modules, detector every frame", true, false},
                            {"temporal modules, tracking skips detection", true, true}};
  // Frames (and the true silhouettes) are decoded once.
  std::vector<std::vector<cv::Mat>> frames(clips.size());
  // Per clip and frame: the true silhouettes (none: not measured) and the catalog shoe's
  // IoU at the true poses, the same for every configuration.
  std::vector<std::vector<std::optional<TrueShoes>>> truth(clips.size());
  std::vector<std::vector<std::vector<double>>> at_true_pose(clips.size());
  const bool cover = options.drawn_shoe.silhouette != nullptr;
  WorstFrames worst(options.worst_frames);
  for (size_t c = 0; c < clips.size(); ++c) {
    if (!(clips[c].fps > 0)) return absl::InvalidArgumentError(absl::StrCat("clip '", clips[c].root, "': fps = ", clips[c].fps));
    for (const auto& im : clips[c].images) {
      auto f = ReadImage(clips[c], im.file, cv::IMREAD_COLOR);
      if (!f.ok()) return f.status();
      frames[c].push_back(*f);
      truth[c].emplace_back();
      at_true_pose[c].emplace_back();
      if (cover && HasSilhouettes(im)) {
        auto t = TruthSilhouettes(clips[c], im);
        if (!t.ok()) return t.status();
        at_true_pose[c].back() = IoUAtTruePose(*t, im, options.drawn_shoe);
        truth[c].back() = std::move(*t);
      }
    }
  }
  for (const Config& cfg : configs) {
    pipeline::FramePipelineOptions po = options.pipeline;
    po.session.tracker.smoothing = cfg.smoothing;
    po.session.track_skips_detection = cfg.skip;
    auto p = pipeline::FramePipeline::Create(po, keypoints);
    if (!p.ok()) return p.status();
    ClipRow row;
    row.name = cfg.name;
    row.smoothing = cfg.smoothing;
    row.track_skips_detection = cfg.skip;
    std::vector<double> opa, frame_ms, det_ms, cls_ms, kp_ms, pose_ms;
    double accel_sum = 0, accel_truth_sum = 0, accel_weight = 0;
    int truth_shoes = 0, matched = 0, detector_runs = 0;
    std::vector<int> side_right, side_truth;  // the tracker's side of each matched shoe
    for (size_t c = 0; c < clips.size(); ++c) {
      const auto& clip = clips[c];
      pipeline::ShoeSession session = (*p)->NewSession();
      // Per ground-truth track: (frame, predicted keypoints, true keypoints).
      struct Sample {
        int frame;
        std::vector<Eigen::Vector2d> pred, truth;
      };
      std::map<int, std::vector<Sample>> tracks;
      for (size_t f = 0; f < clip.images.size(); ++f) {
        const auto& im = clip.images[f];
        auto r = (*p)->Process(frames[c][f], im.intrinsics, f / clip.fps, &session);
        if (!r.ok()) return r.status();
        ++row.frames;
        detector_runs += r->detector_ran;
        const auto& t = r->times;
        frame_ms.push_back((t.detect_us + t.classify_us + t.keypoints_us + t.pose_us) / 1e3);
        if (r->detector_ran) det_ms.push_back(t.detect_us / 1e3);
        if (!r->shoes.empty()) {
          cls_ms.push_back(t.classify_us / 1e3);
          kp_ms.push_back(t.keypoints_us / 1e3);
          pose_ms.push_back(t.pose_us / 1e3);
        }
        if (const std::optional<TrueShoes>& t = truth[c][f]) {
          const DrawnShoes drawn = DrawnSilhouettes(*r, options.drawn_shoe, im.intrinsics);
          const CoverMatch match = MatchCover(drawn.masks, t->masks);
          row.cover.Add(match);
          row.cover.ceiling.insert(row.cover.ceiling.end(), at_true_pose[c][f].begin(), at_true_pose[c][f].end());
          const double score = FrameCoverScore(match);
          if (cfg.skip && cfg.smoothing && worst.Wants(score)) {
            worst.Add({score, absl::StrCat("clip ", c, " ", im.file),
                       CoverTile(frames[c][f], t->masks, drawn.masks, match,
                                 absl::StrFormat("clip %d frame %d  cover %.2f", int(c), int(f), score))});
          }
        }
        std::vector<geometry::Box2f> truth_boxes, pred_boxes;
        for (const auto& s : im.shoes) truth_boxes.push_back(s.box_px);
        for (const auto& s : r->shoes) pred_boxes.push_back(s.box_px);
        const std::vector<int> match = MatchBoxes(truth_boxes, pred_boxes, 0.3f);
        for (size_t j = 0; j < im.shoes.size(); ++j) {
          ++truth_shoes;
          if (match[j] < 0) continue;
          ++matched;
          const auto& pred = r->shoes[match[j]];
          side_right.push_back(pred.side.side == shoe::Side::kRight);
          side_truth.push_back(im.shoes[j].side == shoe::Side::kRight);
          opa.push_back(pred.cam_from_model ? metrics::OpaDeg(*pred.cam_from_model, im.shoes[j].CamFromModel())
                                            : kFailedOpaDeg);
          tracks[im.shoes[j].track].push_back({int(f), geometry::Positions(pred.keypoints), im.shoes[j].keypoints_px});
        }
      }
      // Accel over each run of consecutive matched frames (3 or more).
      for (const auto& [id, samples] : tracks) {
        size_t start = 0;
        for (size_t i = 1; i <= samples.size(); ++i) {
          if (i < samples.size() && samples[i].frame == samples[i - 1].frame + 1) continue;
          if (i - start >= 3) {
            std::vector<std::vector<Eigen::Vector2d>> pred, truth;
            for (size_t k = start; k < i; ++k) pred.push_back(samples[k].pred), truth.push_back(samples[k].truth);
            auto a = metrics::Accel(pred, clip.fps);
            auto at = metrics::Accel(truth, clip.fps);
            if (!a.ok()) return a.status();
            if (!at.ok()) return at.status();
            const double w = double(i - start - 2);
            accel_sum += *a * w, accel_truth_sum += *at * w, accel_weight += w;
          }
          start = i;
        }
      }
    }
    row.recall = truth_shoes ? double(matched) / truth_shoes : 0;
    if (!side_truth.empty()) row.side_acc = *metrics::Accuracy(side_right, side_truth);
    row.accel_px_s2 = accel_weight > 0 ? accel_sum / accel_weight : 0;
    row.accel_truth_px_s2 = accel_weight > 0 ? accel_truth_sum / accel_weight : 0;
    row.opa_mean_deg = Mean(opa);
    row.opa_median_deg = Median(opa);
    row.detector_fraction = row.frames ? double(detector_runs) / row.frames : 0;
    row.ms_per_frame = Median(frame_ms);
    if (stage_timing && cfg.skip && cfg.smoothing) {
      *stage_timing = {Median(det_ms), Median(cls_ms), Median(kp_ms), Median(pose_ms)};
    }
    out.rows.push_back(row);
  }
  out.worst = worst.frames();
  return out;
}

absl::StatusOr<std::vector<NetworkTiming>> TimeNetworks(const dataset::Dataset& split, const EvalOptions& options,
                                                        const std::vector<int>& batches) {
  const auto& po = options.pipeline;
  const dataset::ImageAnnotation* im = nullptr;
  for (const auto& x : split.images) {
    if (!x.shoes.empty()) {
      im = &x;
      break;
    }
  }
  if (!im) return absl::InvalidArgumentError(absl::StrCat("split '", split.split, "' has no annotated shoes"));
  auto frame = ReadImage(split, im->file, cv::IMREAD_COLOR);
  if (!frame.ok()) return frame.status();
  auto networks = inference::LoadNetworks(po);
  if (!networks.ok()) return networks.status();
  auto& det = networks->detector;
  auto& cls = networks->classifier;
  auto& kpl = networks->keypointloc;
  const int repeats = std::max(3, options.timing_repeats);
  std::vector<NetworkTiming> out;
  auto time_it = [&](const std::string& name, int batch, const std::function<absl::Status()>& run) -> absl::Status {
    if (absl::Status s = run(); !s.ok()) return s;  // warm-up
    std::vector<double> ms;
    for (int r = 0; r < repeats; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      if (absl::Status s = run(); !s.ok()) return s;
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    const double med = Median(ms);
    out.push_back({name, batch, med, med / batch});
    return absl::OkStatus();
  };
  for (int b : batches) {
    const std::vector<cv::Mat> frames(b, *frame);
    std::vector<geometry::Box2f> boxes;
    std::vector<shoe::Side> sides;
    for (int i = 0; i < b; ++i) {
      boxes.push_back(im->shoes[i % im->shoes.size()].box_px);
      sides.push_back(im->shoes[i % im->shoes.size()].side);
    }
    absl::Status s = time_it("detector", b, [&] { return det->Run(frames).status(); });
    if (s.ok()) s = time_it("classifier", b, [&] { return cls->Run(*frame, boxes).status(); });
    if (s.ok()) s = time_it("keypointloc", b, [&] { return kpl->Run(*frame, boxes, sides).status(); });
    if (!s.ok()) return s;
  }
  std::stable_sort(out.begin(), out.end(), [](const NetworkTiming& a, const NetworkTiming& b) {
    return a.network < b.network;
  });
  return out;
}

absl::StatusOr<std::vector<dataset::Dataset>> LoadClips(const std::string& split_index_path) {
  const fs::path dir = fs::path(split_index_path).parent_path() / "clips";
  std::vector<std::string> paths;
  std::error_code ec;
  if (fs::is_directory(dir, ec)) {
    for (const auto& e : fs::directory_iterator(dir)) {
      if (fs::exists(e.path() / "index.json")) paths.push_back((e.path() / "index.json").string());
    }
  }
  std::sort(paths.begin(), paths.end());
  std::vector<dataset::Dataset> clips;
  for (const auto& p : paths) {
    auto ds = dataset::LoadDataset(p);
    if (!ds.ok()) return ds.status();
    clips.push_back(std::move(*ds));
  }
  return clips;
}

}  // namespace vton::core::evaluation
