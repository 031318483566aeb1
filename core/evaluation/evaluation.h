#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/dataset/dataset.h"
#include "core/evaluation/cover.h"
#include "core/inference/keypointloc.h"
#include "core/pipeline/frame_pipeline.h"
#include "core/shoe/canonical_keypoints.h"

namespace vton::core::evaluation {

// The paper's accuracy tables (Tables 3, 4, 5/8) on a held-out split in the DESIGN.md
// dataset format, with the shipped (or any) ONNX models. vton-eval prints them; tests
// hold them to regression thresholds.

struct EvalOptions {
  pipeline::FramePipelineOptions pipeline;  // model paths and every stage's options
  int max_images = 0;                       // 0 = every image of the split
  std::vector<int> ablation_keypoints = {8, 20, 40};  // Table 3: PnP on the first J
  int timing_repeats = 20;                  // per-network timing runs
  // AP is the area under the whole precision-recall curve, so detections are kept down
  // to this score for AP50 (the pipeline's operating threshold is options.detector's).
  float ap_score_threshold = 0.05f;
  // The cover figures (cover.h): the drawn catalog shoe (none: not measured), whether to
  // search each true shoe's ceiling (single frames; clips give the IoU at the true pose),
  // and how many of the worst frames to keep as tiles.
  DrawnShoeModel drawn_shoe;
  bool cover_ceiling = true;
  CeilingOptions ceiling;
  int worst_frames = 8;
};

// Per-image metrics. Detection runs on whole frames; the per-shoe stages run on the
// ground-truth boxes so that each network is measured on its own (as in the paper).
// Real data labels only some things (dataset.h): each metric is over the shoes that carry
// its label, and the *_shoes counts say how many that was (0: not measured).
struct ImageMetrics {
  int images = 0, shoes = 0;
  int side_shoes = 0, keypoint_shoes = 0, pose_shoes = 0, mask_shoes = 0;
  int negative_images = 0;      // images with no shoe (hard negatives)
  double ap50 = 0;              // detector, IoU 0.5, all-point interpolation
  // At the detector's operating threshold (options.pipeline.detector.score_threshold):
  double recall = 0;            // true boxes found at IoU 0.5
  double false_positives_per_image = 0;  // detections matching no true box at IoU 0.5
  double false_positives_per_negative = 0;  // the same, on the images with no shoe
  double side_acc = 0;          // classifier on ground-truth boxes
  double side_acc_with_pose = 0;  // classifier + PnP of both sides' labellings (CombineSide)
  double side_acc_pipeline = 0;   // the pipeline's side: its own evidence + the pair prior (DecideSides)
  // KeyPointLoc on its own: told the true side (it labels a crop as the side it is told).
  double mpjpe_px_160 = 0;      // visible keypoints, pixels of the 160 x 160 crop
  double mpjpe_mm = 0;          // the 40 model keypoints placed by estimated vs true pose
  double leg_miou = 0;          // leg mask IoU inside each crop, averaged over shoes
  double opa_mean_deg = 0, opa_median_deg = 0;  // the pipeline's side: its labelling and model
  double opa_true_side_mean_deg = 0;            // the true side's labelling and model
  int pnp_failures = 0;         // shoes where PnP gave no pose (OPA counts them as 90 deg)
  struct Ablation {
    int keypoints = 0;
    double opa_mean_deg = 0, opa_median_deg = 0;
  };
  std::vector<Ablation> ablation;  // Table 3 (true side, the first J keypoints)
  // The whole pipeline on each image (a fresh session each): what it would draw. Every
  // shoe it finds is shown, held or hidden by the plausibility rules, hidden ones with
  // a reason (PoseRejectionName -> count).
  int pipeline_shoes = 0, pipeline_shown = 0, pipeline_hidden = 0;
  std::map<std::string, int> pipeline_rejections;
  // ... and what it drew against the true shoes' silhouettes (images that have them).
  CoverStats cover;
  std::vector<WorstFrame> worst;  // the frames that cover worst, worst first, as tiles
};

// Temporal metrics on clips (Table 4 style), one row per pipeline configuration.
struct ClipRow {
  std::string name;
  bool smoothing = true, track_skips_detection = true;
  int frames = 0;
  double recall = 0;            // ground-truth shoes matched by a predicted one (IoU >= 0.3)
  double side_acc = 0;          // the emitted (filtered) side of the matched shoes
  double accel_px_s2 = 0;       // predicted keypoints, over matched runs of frames
  double accel_truth_px_s2 = 0; // the ground truth's own, over the same frames
  double opa_mean_deg = 0, opa_median_deg = 0;
  double detector_fraction = 0; // frames on which the detector ran
  double ms_per_frame = 0;      // median of the pipeline's stage times summed
  // Cover IoU of every frame's drawn shoes (ceiling: the catalog shoe at the true pose).
  CoverStats cover;
};

struct ClipMetrics {
  int clips = 0;
  std::vector<ClipRow> rows;
  std::vector<WorstFrame> worst;  // the tracked configuration's worst frames, worst first
};

// Median per-image milliseconds of each network, one image per call and batched.
struct NetworkTiming {
  std::string network;
  int batch = 1;
  double ms_per_call = 0, ms_per_image = 0;
};

struct StageTiming {  // medians over the clip frames of the default configuration
  double detect_ms = 0, classify_ms = 0, keypoints_ms = 0, pose_ms = 0;
};

// KeyPointLoc on each box labelled as a left shoe and as a right one, in one batch: the
// evaluation measures the true side's labelling, PnP of both decides the side.
struct KeypointsBothSides {
  std::vector<inference::ShoeKeypoints> as_left, as_right;  // one per box
};
absl::StatusOr<KeypointsBothSides> RunBothSides(inference::KeyPointLoc& kpl, const cv::Mat& frame_bgr,
                                                const std::vector<geometry::Box2f>& boxes_px);

absl::StatusOr<ImageMetrics> EvaluateImages(const dataset::Dataset& split, const shoe::CanonicalKeypoints& keypoints,
                                            const EvalOptions& options);

// clips: one dataset per clip (fps > 0, consecutive frames with track ids).
absl::StatusOr<ClipMetrics> EvaluateClips(const std::vector<dataset::Dataset>& clips,
                                          const shoe::CanonicalKeypoints& keypoints, const EvalOptions& options,
                                          StageTiming* stage_timing = nullptr);

// Times each network on real crops of the split's first image (one thread, as set by
// the options' model threads).
absl::StatusOr<std::vector<NetworkTiming>> TimeNetworks(const dataset::Dataset& split, const EvalOptions& options,
                                                        const std::vector<int>& batches = {1, 2, 8});

// Loads DIR/clips/clip_*/index.json next to a split's index (sorted); none is not an error.
absl::StatusOr<std::vector<dataset::Dataset>> LoadClips(const std::string& split_index_path);

}  // namespace vton::core::evaluation
