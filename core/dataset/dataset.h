#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::dataset {

// The Diverse-Shoes-like dataset format of DESIGN.md: one JSON index per split plus
// image and mask files (paths relative to the index's folder). Synthetic data from
// vton-synth and real annotated data use the same format.
//
// index.json:
// {"format": "vton-dataset/1", "split": "train", "fps": 0 (30 for a clip),
//  "images": [{"file": "images/000000.jpg", "width": 640, "height": 480,
//              "intrinsics": [fx, fy, cx, cy], "mask": "masks/000000.png",
//              "shoes": [{"box": [x, y, w, h], "side": "left", "track": 0,
//                         "asset": "canonical", "variant": "white",
//                         "model": [16], "view": [16], "projection": [16],
//                         "keypoints": [[u, v, visible], ... 40],
//                         "hidden_by": "..........LL.S....." (per keypoint: '.' visible,
//                                      'L' leg, 'S' the other shoe, 's' itself (faces
//                                      away), 'o' outside the frame, 'x' off the rendered
//                                      shoe, whose shape differs from the canonical one)
//                        }]}]}
// model/view/projection are OpenGL 4x4 matrices, column-major, as the paper's
// annotation tool records them: view * model = gl_from_cv * cam_from_model and
// projection = core/pose/gl_camera.h's GlProjection. The mask is the leg silhouette
// (8-bit, 255 = leg) of the whole frame. Keypoints are in frame pixels (OpenCV).
//
// Real data labels what it can: a shoe's side may be "unknown", and "keypoints" and
// the three matrices may be left out (no keypoints, no pose); an image may hold no shoe
// (a hard negative) and may add "shoe_mask" (8-bit, 255 = shoe) and "source". The
// evaluation measures each metric on the shoes that carry its label.
//
// Shoe silhouettes (optional), what the cover IoU (core/evaluation/cover.h) measures a
// drawn shoe against; vton-synth writes both:
//  "shoe_silhouettes": 8-bit, bit j set where shoe j of "shoes" (j < 8) would be seen if
//    nothing stood in front of it: the true shoe rendered alone at its true pose;
//  "shoe_labels": 8-bit, pixel = 1 + the index in "shoes" of the shoe seen there (0 =
//    none): each shoe's visible part.
// Real data has "shoe_mask" (the visible shoes), split among the shoes by their boxes.
// A shoe marked "negative": true is no shoe: a false box for KeyPointLoc's training
// (training/mine_false_boxes.py writes indexes of them, with no shoe masks); the C++
// loader reads such an index as shoes, so do not evaluate on one.

struct ShoeAnnotation {
  geometry::Box2f box_px;
  shoe::Side side = shoe::Side::kLeft;
  // What this shoe is labelled with: synthetic data has everything; real data may lack
  // the side ("unknown"), the keypoints or the pose (the matrices).
  bool side_known = true, has_keypoints = true, has_pose = true;
  int track = 0;             // identity across the frames of a clip
  std::string asset, variant;
  Eigen::Matrix4d model = Eigen::Matrix4d::Identity();       // world_from_model (GL)
  Eigen::Matrix4d view = Eigen::Matrix4d::Identity();        // gl camera from world
  Eigen::Matrix4d projection = Eigen::Matrix4d::Identity();
  std::vector<Eigen::Vector2d> keypoints_px;
  std::vector<uint8_t> visible;
  std::string hidden_by;

  // cam_from_model (OpenCV) recovered from view * model.
  geometry::Rigid3d CamFromModel() const;
};

struct ImageAnnotation {
  std::string file;   // relative to the index's folder
  std::string mask;   // relative; may be empty
  std::string shoe_mask;    // relative; may be empty (255 = a shoe)
  std::string shoe_labels;  // relative; may be empty (1 + shoe index, 0 = none)
  std::string shoe_silhouettes;  // relative; may be empty (bit j: shoe j's whole silhouette)
  int width = 0, height = 0;
  geometry::Intrinsics intrinsics;
  std::vector<ShoeAnnotation> shoes;
};

struct Dataset {
  std::string split;
  double fps = 0;     // > 0 for a clip: images are consecutive frames
  std::string root;   // folder of the index (absolute when loaded)
  std::vector<ImageAnnotation> images;
};

absl::StatusOr<Dataset> LoadDataset(const std::string& index_path);
// JSON string contents: quotes, backslashes and control characters escaped (the index
// writer's; core/ has no JSON library, the tools use nlohmann/json).
std::string JsonEscape(const std::string& s);
absl::Status SaveDataset(const Dataset& dataset, const std::string& index_path);

}  // namespace vton::core::dataset
