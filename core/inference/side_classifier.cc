#include "core/inference/side_classifier.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "core/inference/keypointloc.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {

absl::StatusOr<std::unique_ptr<SideClassifier>> SideClassifier::Create(const OnnxModelOptions& model,
                                                                    const SideClassifierOptions& options) {
  if (options.input_size < 16 || !(options.crop_scale > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("side classifier: input_size = ", options.input_size,
                                                   ", crop_scale = ", options.crop_scale, " are invalid"));
  }
  auto m = OnnxModel::Create(model);
  if (!m.ok()) return m.status();
  std::unique_ptr<SideClassifier> c(new SideClassifier());
  c->options_ = options;
  c->model_ = std::move(*m);
  return c;
}

absl::StatusOr<std::vector<SidePrediction>> SideClassifier::Run(const cv::Mat& frame,
                                                                const std::vector<geometry::Box2f>& boxes) {
  std::vector<CropRow> rows;
  for (const auto& b : boxes) rows.push_back({&frame, b});
  return Run(rows);
}

absl::StatusOr<std::vector<SidePrediction>> SideClassifier::Run(const std::vector<CropRow>& rows) {
  if (absl::Status s = ValidateRows(rows, "side classifier"); !s.ok()) return s;
  if (rows.empty()) return std::vector<SidePrediction>{};
  std::vector<const cv::Mat*> frames;
  std::vector<cv::Matx23d> transforms;
  for (const CropRow& r : rows) {
    frames.push_back(r.frame);
    transforms.push_back(CropFromFrame(r.box_px, options_.input_size, options_.crop_scale));
  }
  auto out = model_->Run(WarpToBlob(frames, transforms, options_.input_size, cv::INTER_LINEAR));
  if (!out.ok()) return out.status();
  if (out->total() != 2 * rows.size()) return absl::InternalError("side classifier: unexpected output size");
  return Decode(*out, rows.size());
}

std::vector<SidePrediction> SideClassifier::Decode(const cv::Mat& logits, size_t rows) {
  std::vector<SidePrediction> result;
  for (size_t i = 0; i < rows; ++i) {
    const float l = logits.ptr<float>()[2 * i], r = logits.ptr<float>()[2 * i + 1];
    const float p_right = 1.0f / (1.0f + std::exp(l - r));
    result.push_back(p_right > 0.5f ? SidePrediction{shoe::Side::kRight, p_right}
                                    : SidePrediction{shoe::Side::kLeft, 1.0f - p_right});
  }
  return result;
}

}  // namespace vton::core::inference
