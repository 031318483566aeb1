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

absl::StatusOr<std::vector<cv::Mat>> OnnxModel::RunRows(const std::vector<cv::Mat>& inputs) {
  if (inputs.empty()) return std::vector<cv::Mat>{};
  const cv::Mat& first = inputs.front();
  if (first.dims != 4 || first.type() != CV_32F || first.size[0] != 1) {
    return absl::InvalidArgumentError(absl::StrCat("model input rows must be 1 x C x H x W float blobs (", path_, ")"));
  }
  const int n = static_cast<int>(inputs.size());
  const int shape[] = {n, first.size[1], first.size[2], first.size[3]};
  const size_t row_floats = first.total();
  cv::Mat blob;
  if (n == 1) {
    blob = first;  // a batch of one runs its row as it is
  } else {
    blob.create(4, shape, CV_32F);  // more rows are stacked into one blob
    for (int i = 0; i < n; ++i) {
      const cv::Mat& r = inputs[i];
      if (r.dims != 4 || r.type() != CV_32F || r.size[0] != 1 || r.size[1] != shape[1] || r.size[2] != shape[2] ||
          r.size[3] != shape[3] || !r.isContinuous()) {
        return absl::InvalidArgumentError(
            absl::StrCat("model input row ", i, " differs in shape from row 0 (", path_, ")"));
      }
      std::copy(r.ptr<float>(), r.ptr<float>() + row_floats, blob.ptr<float>(i));
    }
  }
  auto out = Run(blob);
  if (!out.ok()) return out.status();
  if (out->dims < 2 || out->size[0] != n) {
    return absl::InternalError(absl::StrCat("running '", path_, "': the output's first dimension is not the batch"));
  }
  std::vector<cv::Mat> rows;
  std::vector<cv::Range> ranges(out->dims, cv::Range::all());
  for (int i = 0; i < n; ++i) {
    ranges[0] = cv::Range(i, i + 1);
    rows.push_back((*out)(ranges));
  }
  return rows;
}

}  // namespace vton::core::inference
