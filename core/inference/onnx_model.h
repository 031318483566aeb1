#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace vton::core::inference {

// Which engine runs a model. XNNPACK (xnnpack_net.h) runs the shipped networks about
// twice as fast as OpenCV 4.6 DNN on the same thread and is the default; OpenCV DNN runs
// any model OpenCV imports. The interface leaves room for ONNX Runtime or TensorRT (the
// batch dimension of every model is dynamic).
enum class Backend { kXnnpack, kOpenCvDnn };

// "xnnpack" or "opencv"; an error names the value.
absl::StatusOr<Backend> ParseBackend(std::string_view name);
const char* BackendName(Backend backend);

struct OnnxModelOptions {
  std::string path;          // .onnx file
  Backend backend = Backend::kXnnpack;
  absl::Status Validate() const;
};

// A loaded network: NCHW float32 in, its first output out. It runs on the calling thread
// (XNNPACK), or on OpenCV's threads, whose count is process-wide (cv::setNumThreads), so
// it is not a model option: each program sets it once at start (the server from its
// configuration). Not thread-safe (both engines keep per-call state): one instance per
// worker thread; each instance reads the file. With XNNPACK the graph is compiled for
// its declared input size when it is created (an unsupported node is an error then), and
// once more for each other input size and batch size it is run at (the first call of a
// new batch size costs a compilation, about a millisecond).
class OnnxModel {
 public:
  static absl::StatusOr<std::unique_ptr<OnnxModel>> Create(const OnnxModelOptions& options);
  ~OnnxModel();
  // blob: N x C x H x W CV_32F (cv::dnn::blobFromImages layout). Returns the output blob.
  absl::StatusOr<cv::Mat> Run(const cv::Mat& blob);
  // The forward pass of a batcher: inputs[i] is one 1 x C x H x W row (all of one shape,
  // from any frames and sessions); they run as one N x C x H x W batch, and answer i is
  // row i of the output (1 x ..., sharing the batch's buffer).
  absl::StatusOr<std::vector<cv::Mat>> RunRows(const std::vector<cv::Mat>& inputs);
  const std::string& path() const { return path_; }
  Backend backend() const { return backend_; }
  // The shape the file declares for its first input (e.g. {-1, 3, 144, 144}: -1 for a
  // dynamic dimension such as the batch); empty when it declares none.
  const std::vector<int64_t>& declared_input_shape() const { return input_shape_; }

 private:
  OnnxModel() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_;
  Backend backend_ = Backend::kXnnpack;
  std::vector<int64_t> input_shape_;
};

// The declared shape of an ONNX file's first graph input, read from the file's protobuf
// (ModelProto.graph.input[0].type.tensor_type.shape): -1 for a dynamic dimension, empty
// when no shape is declared. An error names the file when it is not an ONNX model.
absl::StatusOr<std::vector<int64_t>> ReadOnnxInputShape(const std::string& path);

// What a network's Create starts with: its model file loaded, and the side of its square
// image input: `requested` when it is > 0 (the networks are fully convolutional), else the
// model's declared H = W, else `fallback` for a file that declares none. An error names
// the network and the file when the declared input is not square or not 16 to 4096 px.
struct SquareInputModel {
  std::unique_ptr<OnnxModel> model;
  int input_size = 0;
};
absl::StatusOr<SquareInputModel> LoadSquareInputModel(const OnnxModelOptions& options, const char* network,
                                                      int requested, int fallback);

}  // namespace vton::core::inference
