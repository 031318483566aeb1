#include "core/inference/side_classifier.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "core/inference/keypointloc.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {

absl::StatusOr<SideClassifierCodec> SideClassifierCodec::Create(const SideClassifierOptions& options) {
  if (options.input_size < 16 || !(options.crop_scale > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("side classifier: input_size = ", options.input_size,
                                                   ", crop_scale = ", options.crop_scale, " are invalid"));
  }
  return SideClassifierCodec(options);
}

absl::StatusOr<std::unique_ptr<SideClassifier>> SideClassifier::Create(const OnnxModelOptions& model,
                                                                    const SideClassifierOptions& options) {
  auto codec = SideClassifierCodec::Create(options);
  if (!codec.ok()) return codec.status();
  auto m = OnnxModel::Create(model);
  if (!m.ok()) return m.status();
  return std::unique_ptr<SideClassifier>(new SideClassifier(std::move(*codec), std::move(*m)));
}

absl::StatusOr<std::vector<SidePrediction>> SideClassifier::Run(const cv::Mat& frame,
                                                                const std::vector<geometry::Box2f>& boxes) {
  std::vector<CropRow> rows;
  for (const auto& b : boxes) rows.push_back({frame, b});
  return Run(rows);
}

absl::StatusOr<std::vector<SidePrediction>> SideClassifier::Run(const std::vector<CropRow>& rows) {
  if (absl::Status s = ValidateRows(rows, "side classifier"); !s.ok()) return s;
  std::vector<cv::Mat> inputs;
  for (const CropRow& r : rows) {
    auto p = codec_.Prepare(r);
    if (!p.ok()) return p.status();
    inputs.push_back(p->input);
  }
  auto out = Forward(inputs);
  if (!out.ok()) return out.status();
  std::vector<SidePrediction> result;
  for (const cv::Mat& o : *out) result.push_back(SideClassifierCodec::Decode(o));
  return result;
}

cv::Matx23d SideClassifierCodec::CropTransform(const CropRow& row) const {
  return CropFromFrame(row.box_px, options_.input_size, options_.crop_scale);
}

cv::Rect SideClassifierCodec::SourceRect(const CropRow& row, cv::Size frame_size) const {
  return CropSourceRect(CropTransform(row), options_.input_size, frame_size);
}

absl::StatusOr<PreparedRow> SideClassifierCodec::Prepare(const CropRow& row) const {
  return PrepareCrop(row, CropTransform(row), options_.input_size,
                     "side classifier");
}

absl::StatusOr<std::vector<cv::Mat>> SideClassifier::Forward(const std::vector<cv::Mat>& inputs) {
  auto out = model_->RunRows(inputs);
  if (!out.ok()) return out.status();
  for (const cv::Mat& o : *out) {
    if (o.total() != 2) return absl::InternalError("side classifier: unexpected output size (expected N x 2)");
  }
  return out;
}

SidePrediction SideClassifierCodec::Decode(const cv::Mat& output_row) {
  const float l = output_row.ptr<float>()[0], r = output_row.ptr<float>()[1];
  const float p_right = 1.0f / (1.0f + std::exp(l - r));
  return p_right > 0.5f ? SidePrediction{shoe::Side::kRight, p_right} : SidePrediction{shoe::Side::kLeft, 1.0f - p_right};
}

}  // namespace vton::core::inference
