#include "core/inference/onnx_model.h"

#include <array>
#include <filesystem>
#include <map>
#include <fstream>
#include <iterator>
#include <optional>
#include <string_view>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "absl/strings/str_cat.h"
#include "core/inference/onnx_graph.h"
#include "core/inference/xnnpack_net.h"

namespace vton::core::inference {

absl::StatusOr<std::vector<int64_t>> ReadOnnxInputShape(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("model '", path, "' cannot be read"));
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto shape = ParseOnnxInputShape(bytes);
  if (!shape.ok()) return absl::InvalidArgumentError(absl::StrCat("model '", path, "': ", shape.status().message()));
  return shape;
}

absl::StatusOr<Backend> ParseBackend(std::string_view name) {
  if (name == "xnnpack") return Backend::kXnnpack;
  if (name == "opencv") return Backend::kOpenCvDnn;
  return absl::InvalidArgumentError(absl::StrCat("inference backend '", std::string(name), "' is not one of: xnnpack, opencv"));
}

const char* BackendName(Backend backend) { return backend == Backend::kXnnpack ? "xnnpack" : "opencv"; }

struct OnnxModel::Impl {
  cv::dnn::Net net;  // kOpenCvDnn
  // kXnnpack: the graph, and its compilation per batch size and input C x H x W. Each
  // batch size has its own operators and buffers, set up once: setting XNNPACK's
  // operators up again for another batch size cost KeyPointLoc 0.1-0.3 ms each time, and
  // the server's batches change size from one call to the next. Batches of over
  // kMaxCachedBatch rows share one compilation that is set up again per call.
  static constexpr int kMaxCachedBatch = 16;
  OnnxGraph graph;
  std::map<std::array<int, 4>, std::unique_ptr<XnnpackNet>> compiled;

  absl::StatusOr<XnnpackNet*> Compiled(int n, int c, int h, int w, const std::string& path) {
    const std::array<int, 4> key{n <= kMaxCachedBatch ? n : 0, c, h, w};
    auto& slot = compiled[key];
    if (!slot) {
      auto net = XnnpackNet::Create(graph, c, h, w, path);
      if (!net.ok()) {
        compiled.erase(key);
        return net.status();
      }
      slot = std::move(*net);
    }
    return slot.get();
  }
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
  m->backend_ = options.backend;
  auto shape = ReadOnnxInputShape(options.path);
  if (!shape.ok()) return shape.status();
  m->input_shape_ = std::move(*shape);
  if (options.backend == Backend::kXnnpack) {
    std::ifstream in(options.path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto graph = ParseOnnxGraph(bytes);
    if (!graph.ok()) return absl::InvalidArgumentError(absl::StrCat("model '", options.path, "': ", graph.status().message()));
    m->impl_->graph = std::move(*graph);
    const std::vector<int64_t>& s = m->input_shape_;
    const auto fits = [](int64_t d) { return d > 0 && d <= (1 << 14); };
    if (s.size() == 4 && fits(s[1]) && fits(s[2]) && fits(s[3])) {  // compile now: an unsupported node fails here
      auto net = m->impl_->Compiled(1, static_cast<int>(s[1]), static_cast<int>(s[2]), static_cast<int>(s[3]), options.path);
      if (!net.ok()) return net.status();
    }
    return m;
  }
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
  if (backend_ == Backend::kXnnpack) {
    auto net = impl_->Compiled(blob.size[0], blob.size[1], blob.size[2], blob.size[3], path_);
    if (!net.ok()) return net.status();
    return (*net)->Run(blob);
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
  for (int i = 0; i < n; ++i) {
    const cv::Mat& r = inputs[i];
    if (r.dims != 4 || r.type() != CV_32F || r.size[0] != 1 || r.size[1] != shape[1] || r.size[2] != shape[2] ||
        r.size[3] != shape[3] || !r.isContinuous()) {
      return absl::InvalidArgumentError(absl::StrCat("model input row ", i, " differs in shape from row 0 (", path_, ")"));
    }
  }
  absl::StatusOr<cv::Mat> out;
  if (backend_ == Backend::kXnnpack) {
    // XNNPACK reads each row where it lies (into its own NHWC input).
    auto net = impl_->Compiled(n, shape[1], shape[2], shape[3], path_);
    if (!net.ok()) return net.status();
    std::vector<const float*> rows;
    for (const cv::Mat& r : inputs) rows.push_back(r.ptr<float>());
    out = (*net)->Run(rows);
  } else if (n == 1) {
    out = Run(first);  // a batch of one runs its row as it is
  } else {
    cv::Mat blob(4, shape, CV_32F);  // OpenCV DNN takes the rows stacked into one blob
    for (int i = 0; i < n; ++i) std::copy(inputs[i].ptr<float>(), inputs[i].ptr<float>() + first.total(), blob.ptr<float>(i));
    out = Run(blob);
  }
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

absl::StatusOr<SquareInputModel> LoadSquareInputModel(const OnnxModelOptions& options, const char* network,
                                                      int requested, int fallback) {
  auto model = OnnxModel::Create(options);
  if (!model.ok()) return model.status();
  if (requested > 0) return SquareInputModel{std::move(*model), requested};
  const std::vector<int64_t>& shape = (*model)->declared_input_shape();
  if (shape.size() != 4 || shape[2] <= 0) return SquareInputModel{std::move(*model), fallback};
  if (shape[2] != shape[3] || shape[2] < 16 || shape[2] > 4096) {
    return absl::InvalidArgumentError(absl::StrCat(network, ": model '", (*model)->path(), "' declares a ", shape[2],
                                                   " x ", shape[3], " input (must be square, 16 to 4096)"));
  }
  return SquareInputModel{std::move(*model), static_cast<int>(shape[2])};
}

}  // namespace vton::core::inference
