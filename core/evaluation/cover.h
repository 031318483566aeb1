#pragma once

#include <memory>
#include <optional>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/dataset/dataset.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/shoe/silhouette.h"

namespace vton::core::evaluation {

// What a user of a try-on sees: does the virtual shoe cover the real one? (DESIGN.md,
// "Cover IoU".) The drawn shoe's silhouette is the catalog shoe at the estimated pose
// (shoe::ShoeSilhouette, the compositor's cover scale included); the truth is the real
// shoe's: on renders the true shoe rendered alone at its true pose (vton-synth's
// shoe_silhouettes; the drawn shoe is whole too, and hides behind the leg where the leg
// mask says), on real photos the labelled shoe mask inside the shoe's box (what is seen
// of it; the ceiling says what that costs). Frame masks, CV_8U, 255 = shoe.

// The drawn catalog shoe: its silhouette for the figures, and a coarser one (fewer
// vertices) for the ceiling's pose search.
struct DrawnShoeModel {
  std::string asset_id;
  std::shared_ptr<const shoe::ShoeSilhouette> silhouette, coarse;
};

// Each annotated shoe's silhouette in the frame (one per im.shoes, same order): from
// im.shoe_silhouettes (whole), else im.shoe_labels (visible), else im.shoe_mask's pixels
// inside the shoe's box (a pixel in two boxes goes to the one whose centre is nearer); an
// empty vector when the split has none of them. A silhouette may be empty of pixels (a shoe the
// labels do not see). Errors name the file.
absl::StatusOr<std::vector<cv::Mat>> LoadShoeSilhouettes(const dataset::Dataset& split,
                                                        const dataset::ImageAnnotation& im);

// A drawn shoe of one frame: a pose the pipeline showed or held, and its side's model.
struct DrawnShoe {
  geometry::Rigid3d cam_from_model;
  shoe::Side side = shoe::Side::kLeft;
};

// One frame's drawn shoes against its true ones, matched one to one by IoU, best first.
struct CoverMatch {
  std::vector<double> truth_iou;   // per true shoe: the IoU with its drawn shoe (0: none)
  std::vector<int> truth_drawn;    // per true shoe: the drawn shoe matched to it, or -1
  std::vector<double> drawn_best;  // per drawn shoe: its best IoU with any true shoe
};
CoverMatch MatchCover(const std::vector<cv::Mat>& drawn, const std::vector<cv::Mat>& truth);

// The figure's ceiling: the catalog shoe's shape is not the real one's, so no pose covers
// a real shoe exactly. The best IoU a pose search finds: poses from `starts` (the true
// pose, the estimated one) and from a grid of views (every direction the camera may see
// a shoe from, and roll), each placed on the truth's box, then refined by coordinate
// descent in rotation, position and depth, in a window around the truth scaled to
// window_px (the coarse model's convex hull), and last by the fine model at twice that;
// the IoU is the frame's, at full resolution. A lower bound of the true ceiling: on shoes
// of the catalog shoe's own shape (where the ceiling is 1) it finds 0.90-0.92 blind and
// 0.97 told the pose (tests/core/cover_test.cc), ~0.1 s per shoe on this machine's CPU.
struct CeilingOptions {
  int window_px = 64;
  int view_directions = 64;  // on the sphere, those with the camera at most 15 deg below the sole
  int rolls = 16;
  int refine_best = 8;       // grid poses refined (besides the starts)
  // Fits (FitSilhouette) may narrow the search: to one side, and to poses that turn at
  // most max_turn_deg from a start of the same side (180: no limit). Both bound the
  // answer, not only the grid's seeds.
  std::optional<shoe::Side> side;
  double max_turn_deg = 180;
  absl::Status Validate() const;
};
// The search's best pose of the catalog shoe (OpenCV camera from model, k's pixels) and
// its IoU with the truth over the whole frame: the starts' own when no refined pose beats
// them; iou 0 and a default pose for an empty truth. Used by the ceiling (the IoU) and
// by the pseudo-labels (the pose, core/evaluation/pseudo_labels.h).
struct SilhouetteFit {
  DrawnShoe pose;
  double iou = 0;
};
SilhouetteFit FitSilhouette(const DrawnShoeModel& model, const cv::Mat& truth, const geometry::Intrinsics& k,
                            const std::vector<DrawnShoe>& starts, const CeilingOptions& options = {});
double CoverCeiling(const DrawnShoeModel& model, const cv::Mat& truth, const geometry::Intrinsics& k,
                    const std::vector<DrawnShoe>& starts, const CeilingOptions& options = {});

// The cover figures of a set of frames (a split's images, or a clip configuration's
// frames). Every true shoe with a silhouette counts, drawn or not (0 when not).
struct CoverStats {
  int truth_shoes = 0;
  int drawn_shoes = 0;        // shown or held poses
  int drawn_on_shoe = 0;      // true shoes whose cover IoU is at least 0.5
  int drawn_on_nothing = 0;   // drawn shoes with IoU under 0.1 against every true shoe
  std::vector<double> cover;  // per true shoe
  // Single frames: the ceiling of each true shoe (the same order as `cover`). Clips: the
  // IoU of the catalog shoe at the true pose, for the true shoes that have one (not a
  // ceiling: the best pose for another shape is not the true one).
  std::vector<double> ceiling;
  void Add(const CoverMatch& m);
  double drawn_on_shoe_rate() const { return truth_shoes ? double(drawn_on_shoe) / truth_shoes : 0; }
  double median_cover() const;        // over every true shoe
  double median_cover_drawn() const;  // over the true shoes with a drawn shoe on them
  double mean_cover() const;
  double mean_ceiling() const;
  double median_ceiling() const;
  // The share of `ceiling` at least 0.5: the drawn-on-shoe rate a perfect pose would give
  // (single frames: at best; clips: at the true pose).
  double ceiling_over_half() const;
};

// A frame for a person to look at: the frame with the true silhouettes outlined (green)
// and the drawn ones filled (red), each true shoe's cover IoU written by it, scaled to
// fit into a tile of tile_size (letterboxed). `title` goes at the top.
cv::Mat CoverTile(const cv::Mat& frame_bgr, const std::vector<cv::Mat>& truth, const std::vector<cv::Mat>& drawn,
                  const CoverMatch& match, const std::string& title, cv::Size tile_size = {320, 258});

// The worst frames of a split, kept while it is evaluated: a frame's score is the mean
// cover IoU of its true shoes, less 0.5 per shoe drawn on nothing.
struct WorstFrame {
  double score = 0;
  std::string name;  // the image file
  cv::Mat tile;
};
class WorstFrames {
 public:
  explicit WorstFrames(int keep) : keep_(keep) {}
  // Whether a frame of this score would be kept (tiles are made only then).
  bool Wants(double score) const;
  void Add(WorstFrame f);
  const std::vector<WorstFrame>& frames() const { return frames_; }  // worst first

 private:
  int keep_;
  std::vector<WorstFrame> frames_;
};
double FrameCoverScore(const CoverMatch& m);
// Frames' tiles side by side, rows of `per_row`, in their order (empty when none).
cv::Mat Strip(const std::vector<WorstFrame>& frames, int per_row = 4);

}  // namespace vton::core::evaluation
