#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/dataset/dataset.h"
#include "core/evaluation/cover.h"
#include "core/pipeline/frame_pipeline.h"
#include "core/shoe/canonical_keypoints.h"

namespace vton::core::evaluation {

// KeyPointLoc's keypoints for real photos, from their shoe masks (issue 27: real labels
// for KeyPointLoc). Real photos have shoe masks but no keypoints. For each labelled shoe:
//
//  1. the networks as the pipeline runs them on the true box (classifier, KeyPointLoc as
//     either side, PnP of both, the side decided with the pair of feet, DecideSides): a
//     pose and a side, right or wrong. A shoe whose side is unsure is left out: a label of
//     the wrong side teaches KeyPointLoc a mirrored labelling, and the pipeline tells the
//     sides apart partly by which labelling fits (side_from_pose);
//  2. that pose refined to the shoe's mask (FitSilhouette, the side kept, the grid
//     narrowed to poses near it): the catalog shoe's pose that covers the real shoe best;
//  3. the 40 canonical keypoints projected at the refined pose. A keypoint is visible when
//     its surface faces the camera and it lands on the mask (within 3 px).
//
// The search keeps to poses within max_turn_deg of the networks' pose (a fit that turns
// far has found another reading of the outline, say toe for heel, more likely wrong than
// right), and the label is kept when the refined pose covers the mask well (min_iou).
// The teacher is judged where the truth is known: run on renders, the report gives the
// labels' keypoint error beside the network's own on the same shoes.
inline CeilingOptions NearStartFit() {
  CeilingOptions o;
  o.refine_best = 3;
  return o;
}
struct PseudoLabelOptions {
  pipeline::FramePipelineOptions pipeline;
  DrawnShoeModel drawn_shoe;  // the shape fitted to the masks (fine + coarse)
  // The search; side and max_turn_deg are set per shoe. Near one start, fewer grid poses
  // need refining than for the ceiling.
  CeilingOptions fit = NearStartFit();
  double min_iou = 0.7;
  double max_turn_deg = 30;
  double min_side_confidence = 0.8;  // the decided side's probability
  double min_box_px = 24;     // smaller shoes are left unlabelled
  int max_images = 0;         // 0: all
  absl::Status Validate() const;
};

struct PseudoLabelReport {
  int images = 0, shoes = 0;
  int no_mask = 0;      // shoes without a silhouette (or too small)
  int unsure_side = 0;  // the decided side's probability under min_side_confidence
  int no_pose = 0;      // PnP failed for the networks' side
  int low_iou = 0;      // the refined pose covers the mask less than min_iou
  int turned = 0;       // the refined pose turned more than max_turn_deg (a guard: the search keeps within it)
  int labelled = 0;
  std::vector<double> start_iou, fit_iou;  // labelled shoes: before and after the fit
  // Renders only (shoes with true keypoints), over the labelled shoes: mean error of the
  // true-visible keypoints, px of a 160 crop, of KeyPointLoc's own points, of the start
  // pose's projection and of the labels; and how often the label's side is the true one.
  int truth_shoes = 0, side_right = 0;
  double network_px = 0, start_px = 0, label_px = 0;
};

// Labels `split`'s shoes in place (keypoints, visibility, hidden_by, side); shoes not
// labelled are left as they were. Progress goes to `progress` (stderr) every 100 images
// when not null.
absl::StatusOr<PseudoLabelReport> PseudoLabel(const shoe::CanonicalKeypoints& keypoints,
                                              const PseudoLabelOptions& options, dataset::Dataset* split,
                                              std::FILE* progress = nullptr);

// The report for a person: counts, IoUs, and on renders the teacher's error.
std::string FormatPseudoLabelReport(const PseudoLabelReport& r);

}  // namespace vton::core::evaluation
