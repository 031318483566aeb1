#include "core/inference/onnx_model.h"

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "absl/strings/str_cat.h"

namespace vton::core::inference {

struct OnnxModel::Impl {
  cv::dnn::Net net;
};

absl::Status OnnxModelOptions::Validate() const {
  if (path.empty()) return absl::InvalidArgumentError("model path is empty");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<OnnxModel>> OnnxModel::Create(const OnnxModelOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!std::filesystem::exists(options.path)) {
    return absl::NotFoundError(absl::StrCat("model '", options.path, "' does not exist"));
  }
  std::unique_ptr<OnnxModel> m(new OnnxModel());
  m->impl_ = std::make_unique<Impl>();
  m->path_ = options.path;
  try {
    m->impl_->net = cv::dnn::readNetFromONNX(options.path);
    m->impl_->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    m->impl_->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("model '", options.path, "' cannot be loaded by OpenCV DNN: ", e.what()));
  }
  if (m->impl_->net.empty()) return absl::InvalidArgumentError(absl::StrCat("model '", options.path, "' is empty"));
  return m;
}

OnnxModel::~OnnxModel() = default;

absl::StatusOr<cv::Mat> OnnxModel::Run(const cv::Mat& blob) {
  if (blob.dims != 4 || blob.type() != CV_32F || blob.size[0] < 1) {
    return absl::InvalidArgumentError(absl::StrCat("model input must be an N x C x H x W float blob, got ", blob.dims,
                                                   " dims of type ", blob.type()));
  }
  try {
    impl_->net.setInput(blob);
    return impl_->net.forward().clone();
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("running '", path_, "': ", e.what()));
  }
}

}  // namespace vton::core::inference
