#pragma once

#include <opencv2/core/mat.hpp>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::inference {

// One row of a crop network's batch: a box of a frame (CV_8UC3 BGR; the row shares the
// frame's pixels, as cv::Mat headers do, so it stays valid however long the row lives) and,
// for KeyPointLoc, the side the box is taken for. Rows of one batch may come from any
// number of frames and sessions.
struct CropRow {
  cv::Mat frame;
  geometry::Box2f box_px;
  shoe::Side side = shoe::Side::kRight;
};

// One network input row after the network's `const` preparation step (crop or
// letterbox, normalize), which a server runs on the session's worker: a 1 x 3 x S x S
// CV_32F blob, and what the network's `const` decoding step needs to map its output
// back to the frame. Rows of one shape stack into a batch (OnnxModel::RunRows).
struct PreparedRow {
  cv::Mat input;
  cv::Matx23d input_from_frame = cv::Matx23d(1, 0, 0, 0, 1, 0);
  cv::Size frame_size;
};

// Checks the rows of a batch (frames 8-bit BGR, boxes finite with an area); `who` names
// the network in the error.
absl::Status ValidateRows(const std::vector<CropRow>& rows, const char* who);

// Network input of the project's models (training/vton_train/dataset.py): each 2x3
// `input_from_frame` warps the BGR frame (CV_8UC3) to size x size (grey 114 outside the frame),
// normalized as (x / 255 - 0.5) / 0.25, stacked into an N x 3 x size x size CV_32F blob.
cv::Mat WarpToBlob(const cv::Mat& frame_bgr, const std::vector<cv::Matx23d>& input_from_frame, int size,
                   int interpolation);

// The frame pixels that WarpToBlob (bilinear) reads for a size x size crop through
// input_from_frame, clipped to frame_size: the bounding box of the crop's pixel centres
// mapped back to the frame, one pixel more on each side. Empty when the crop misses the
// frame. A server that decodes only part of a frame decodes the union of these.
cv::Rect CropSourceRect(const cv::Matx23d& input_from_frame, int size, cv::Size frame_size);

// The preparation step of a crop network: the row checked (`who` names the network), its
// frame warped by input_from_frame to one 1 x 3 x size x size input.
absl::StatusOr<PreparedRow> PrepareCrop(const CropRow& row, const cv::Matx23d& input_from_frame, int size,
                                        const char* who);

}  // namespace vton::core::inference
