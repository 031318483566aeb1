#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/inference/onnx_graph.h"

namespace vton::core::inference {

// An ONNX graph compiled for XNNPACK's CPU operators (NHWC float32, the calling thread
// only: no thread pool). It runs the convolutional networks of this project about twice
// as fast as OpenCV 4.6 DNN on an AVX-512 machine (`assets/models/README.md`).
//
// Supported: Conv (any group count, with implicit or Pad-node zero padding; a Slice that
// only drops right-hand columns of its output shrinks its right padding), Relu (fused
// into the Conv or Add before it), Add, Sub and Mul of equal shapes or with a constant of
// one value or one per channel, Sigmoid, Log, Resize "nearest" by integer scales, Slice on
// the channel and spatial axes with step 1, Concat on channels, GlobalAveragePool, Flatten
// of N x C x 1 x 1, Gemm with a constant B. Anything else is an error naming the node, so a
// model either runs here exactly or not at all.
//
// The spatial size is fixed when the graph is compiled; the batch is not. Not thread-safe:
// one instance per worker thread, like OnnxModel.
class XnnpackNet {
 public:
  // `label` (the file) is in every error. channels/height/width: the input's N x C x H x W.
  static absl::StatusOr<std::unique_ptr<XnnpackNet>> Create(const OnnxGraph& graph, int channels, int height,
                                                            int width, const std::string& label);
  ~XnnpackNet();
  XnnpackNet(const XnnpackNet&) = delete;
  XnnpackNet& operator=(const XnnpackNet&) = delete;

  // blob: N x C x H x W float32 (cv::dnn's layout). Returns the graph's first output as
  // N x C' x H' x W' float32, a fresh Mat.
  absl::StatusOr<cv::Mat> Run(const cv::Mat& blob);
  // The same for a batch of separate rows, each C x H x W float32 as Create was told (the
  // caller checked them): read where they lie, not stacked into one blob first.
  absl::StatusOr<cv::Mat> Run(const std::vector<const float*>& rows);

  struct Impl;  // the compiled graph (xnnpack_net.cc)

 private:
  XnnpackNet() = default;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vton::core::inference
