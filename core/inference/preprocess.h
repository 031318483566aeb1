#pragma once

#include <opencv2/core/mat.hpp>
#include <vector>

namespace vton::core::inference {

// Network input of the project's models (training/vton_train/dataset.py): each 2x3
// `input_from_frame` warps the BGR frame to size x size (grey 114 outside the frame),
// normalized as (x / 255 - 0.5) / 0.25, stacked into an N x 3 x size x size CV_32F blob.
cv::Mat WarpToBlob(const cv::Mat& frame_bgr, const std::vector<cv::Matx23d>& input_from_frame, int size,
                   int interpolation);

}  // namespace vton::core::inference
