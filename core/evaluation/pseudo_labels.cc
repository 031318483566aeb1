#include "core/evaluation/pseudo_labels.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/evaluation/evaluation.h"
#include "core/geometry/camera.h"
#include "core/inference/keypointloc.h"
#include "core/inference/side_classifier.h"
#include "core/metrics/metrics.h"
#include "core/pipeline/shoe_session.h"

namespace vton::core::evaluation {
namespace {

// Mean distance over the keypoints visible in `truth`, scaled by `to_crop`; adds to sum/n.
void AddError(const std::vector<Eigen::Vector2d>& points, const dataset::ShoeAnnotation& truth, double to_crop,
              double* sum, int* n) {
  for (size_t k = 0; k < truth.keypoints_px.size() && k < points.size(); ++k) {
    if (!truth.visible[k]) continue;
    *sum += (points[k] - truth.keypoints_px[k]).norm() * to_crop;
    ++*n;
  }
}

}  // namespace

absl::Status PseudoLabelOptions::Validate() const {
  if (absl::Status s = pipeline.Validate(); !s.ok()) return s;
  if (absl::Status s = fit.Validate(); !s.ok()) return s;
  if (!drawn_shoe.silhouette) return absl::InvalidArgumentError("drawn_shoe.silhouette: none (the fine model)");
  if (!drawn_shoe.coarse) return absl::InvalidArgumentError("drawn_shoe.coarse: none (the search's model)");
  if (!(min_iou >= 0 && min_iou <= 1)) return absl::InvalidArgumentError(absl::StrCat("min_iou = ", min_iou, " (0..1)"));
  if (!(max_turn_deg > 0 && max_turn_deg <= 180)) {
    return absl::InvalidArgumentError(absl::StrCat("max_turn_deg = ", max_turn_deg, " (0..180]"));
  }
  if (!(min_side_confidence >= 0 && min_side_confidence <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("min_side_confidence = ", min_side_confidence, " (0..1)"));
  }
  if (!(min_box_px >= 0)) return absl::InvalidArgumentError(absl::StrCat("min_box_px = ", min_box_px));
  if (max_images < 0) return absl::InvalidArgumentError(absl::StrCat("max_images = ", max_images));
  return absl::OkStatus();
}

absl::StatusOr<PseudoLabelReport> PseudoLabel(const shoe::CanonicalKeypoints& keypoints,
                                              const PseudoLabelOptions& o, dataset::Dataset* split, std::FILE* progress) {
  if (absl::Status s = o.Validate(); !s.ok()) return s;
  const auto& po = o.pipeline;
  auto cls = inference::SideClassifier::Create(po.classifier_model, po.classifier);
  if (!cls.ok()) return cls.status();
  auto kpl = inference::KeyPointLoc::Create(po.keypointloc_model, po.keypointloc);
  if (!kpl.ok()) return kpl.status();
  const inference::KeyPointLocOptions& kpl_options = (*kpl)->options();
  const pipeline::ShoeModelPoints model(keypoints);
  PseudoLabelReport r;
  double network_sum = 0, start_sum = 0, label_sum = 0;
  int network_n = 0, start_n = 0, label_n = 0;
  const int n = o.max_images > 0 ? std::min<int>(o.max_images, split->images.size()) : split->images.size();
  for (int i = 0; i < n; ++i) {
    dataset::ImageAnnotation& im = split->images[i];
    ++r.images;
    if (progress && i % 100 == 0) {
      absl::FPrintF(progress, "pseudo-labels: image %d of %d, %d of %d shoes labelled so far\n", i, n, r.labelled,
                    r.shoes);
    }
    if (im.shoes.empty()) continue;
    const std::string path = split->root + "/" + im.file;
    const cv::Mat frame = cv::imread(path, cv::IMREAD_COLOR);
    if (frame.empty()) return absl::NotFoundError(absl::StrCat("cannot read image '", path, "'"));
    if (frame.cols != im.width || frame.rows != im.height) {
      return absl::InvalidArgumentError(absl::StrCat("image '", path, "' is ", frame.cols, "x", frame.rows,
                                                     ", its annotation says ", im.width, "x", im.height));
    }
    auto silhouettes = LoadShoeSilhouettes(*split, im);
    if (!silhouettes.ok()) return silhouettes.status();
    std::vector<geometry::Box2f> boxes;
    for (const auto& s : im.shoes) boxes.push_back(s.box_px);
    auto sides = (*cls)->Run(frame, boxes);
    if (!sides.ok()) return sides.status();
    const size_t m = boxes.size();
    auto kps = RunBothSides(**kpl, frame, boxes);
    if (!kps.ok()) return kps.status();
    // Each shoe's side as the pipeline decides it on a frame: its own evidence, then the
    // pair of feet (DecideSides); the labels take that side's keypoints.
    std::vector<pipeline::SideFits> fits;
    std::vector<inference::SidePrediction> own;
    std::vector<std::optional<geometry::Rigid3d>> own_pose;
    for (size_t j = 0; j < m; ++j) {
      fits.push_back(pipeline::FitBothSides(model.left, model.right, kps->as_left[j], kps->as_right[j], (*sides)[j],
                                            im.intrinsics, po.session.pnp, po.session.side_pose_sigma_px));
      own.push_back(po.session.side_from_pose ? fits.back().side : (*sides)[j]);
      const auto& f = fits.back().For(own.back().side);
      own_pose.push_back(f.ok() ? std::optional<geometry::Rigid3d>(f->cam_from_model) : std::nullopt);
    }
    const auto decided =
        pipeline::DecideSides(own, own_pose, im.intrinsics, po.session.pair_log_odds, po.session.pair_max_distance_m);
    for (size_t j = 0; j < m; ++j) {
      dataset::ShoeAnnotation& shoe = im.shoes[j];
      ++r.shoes;
      const cv::Mat truth = j < silhouettes->size() ? (*silhouettes)[j] : cv::Mat();
      if (truth.empty() || std::max(shoe.box_px.width, shoe.box_px.height) < o.min_box_px ||
          cv::countNonZero(truth) == 0) {
        ++r.no_mask;
        continue;
      }
      if (decided[j].confidence < o.min_side_confidence) {
        ++r.unsure_side;
        continue;
      }
      const shoe::Side side = decided[j].side;
      const auto& start_fit = fits[j].For(side);
      if (!start_fit.ok()) {
        ++r.no_pose;
        continue;
      }
      const DrawnShoe start{start_fit->cam_from_model, side};
      CeilingOptions fo = o.fit;
      fo.side = side;
      fo.max_turn_deg = o.max_turn_deg;
      const SilhouetteFit fit = FitSilhouette(o.drawn_shoe, truth, im.intrinsics, {start}, fo);
      if (fit.iou < o.min_iou) {
        ++r.low_iou;
        continue;
      }
      const double turn_deg =
          start.cam_from_model.rotation.angularDistance(fit.pose.cam_from_model.rotation) * 180 / M_PI;
      if (turn_deg > o.max_turn_deg) {
        ++r.turned;
        continue;
      }
      r.start_iou.push_back(MatchCover({o.drawn_shoe.silhouette->Draw(start.cam_from_model, side, im.intrinsics)},
                                       {truth})
                                .truth_iou[0]);
      r.fit_iou.push_back(fit.iou);
      // The labels: the canonical keypoints at the fitted pose.
      const auto positions = keypoints.PositionsFor(side);
      const auto normals = keypoints.NormalsFor(side);
      cv::Mat near_mask;
      cv::dilate(truth, near_mask, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(7, 7)));
      std::vector<Eigen::Vector2d> points, start_points;
      std::vector<uint8_t> visible;
      std::string hidden_by;
      for (int k = 0; k < keypoints.size(); ++k) {
        const Eigen::Vector3d pc = fit.pose.cam_from_model * positions[k];
        const Eigen::Vector3d ps = start.cam_from_model * positions[k];
        start_points.push_back(ps.z() > 1e-6 ? geometry::Project(im.intrinsics, ps) : Eigen::Vector2d::Zero());
        const Eigen::Vector2d px = pc.z() > 1e-6 ? geometry::Project(im.intrinsics, pc) : Eigen::Vector2d::Zero();
        const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
        char why = '.';
        if (pc.z() <= 1e-6 || u < 0 || v < 0 || u >= frame.cols || v >= frame.rows) {
          why = 'o';
        } else if ((fit.pose.cam_from_model.rotation * normals[k]).dot(-pc.normalized()) < 0.05) {
          why = 's';
        } else if (near_mask.at<uint8_t>(v, u) == 0) {
          why = 'x';
        }
        points.push_back(px);
        visible.push_back(why == '.');
        hidden_by.push_back(why);
      }
      if (shoe.has_keypoints && shoe.keypoints_px.size() == points.size()) {
        ++r.truth_shoes;
        r.side_right += shoe.side_known && shoe.side == side;
        const double to_crop =
            160.0 / (kpl_options.crop_scale * std::max<double>({shoe.box_px.width, shoe.box_px.height, 1.0}));
        const auto& network = side == shoe::Side::kLeft ? kps->as_left[j] : kps->as_right[j];
        AddError(geometry::Positions(network.keypoints), shoe, to_crop, &network_sum, &network_n);
        AddError(start_points, shoe, to_crop, &start_sum, &start_n);
        AddError(points, shoe, to_crop, &label_sum, &label_n);
      }
      shoe.keypoints_px = std::move(points);
      shoe.visible = std::move(visible);
      shoe.hidden_by = std::move(hidden_by);
      shoe.side = side;
      shoe.side_known = true;
      shoe.has_keypoints = true;
      ++r.labelled;
    }
  }
  r.network_px = network_n ? network_sum / network_n : 0;
  r.start_px = start_n ? start_sum / start_n : 0;
  r.label_px = label_n ? label_sum / label_n : 0;
  return r;
}

std::string FormatPseudoLabelReport(const PseudoLabelReport& r) {
  std::string out = absl::StrFormat(
      "%d images, %d shoes: %d labelled (%.0f %%); left out: %d without a mask (or too small), %d of unsure side, "
      "%d without a pose, %d covered less than the minimum IoU, %d turned too far\n",
      r.images, r.shoes, r.labelled, r.shoes ? 100.0 * r.labelled / r.shoes : 0.0, r.no_mask, r.unsure_side, r.no_pose,
      r.low_iou, r.turned);
  if (!r.fit_iou.empty()) {
    absl::StrAppendFormat(&out, "cover IoU of the labelled shoes' poses, median: the networks' %.3f -> fitted %.3f\n",
                          metrics::Median(r.start_iou), metrics::Median(r.fit_iou));
  }
  if (r.truth_shoes > 0) {
    absl::StrAppendFormat(&out,
                          "against the true keypoints (%d labelled shoes, visible keypoints, px of a 160 crop): "
                          "KeyPointLoc %.2f, its PnP pose %.2f, the labels %.2f; label side right %.1f %%\n",
                          r.truth_shoes, r.network_px, r.start_px, r.label_px, 100.0 * r.side_right / r.truth_shoes);
  }
  return out;
}

}  // namespace vton::core::evaluation
