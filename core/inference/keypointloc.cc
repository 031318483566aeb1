#include "core/inference/keypointloc.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {

absl::Status KeyPointLocOptions::Validate() const {
  if ((input_size != 0 && input_size < 16) || stride < 1 || input_size % stride != 0 || !(crop_scale > 0) || num_keypoints < 1) {
    return absl::InvalidArgumentError(absl::StrCat("keypointloc: input_size = ", input_size, ", stride = ", stride,
                                                   ", crop_scale = ", crop_scale, " are invalid"));
  }
  return absl::OkStatus();
}

cv::Matx23d CropFromFrame(const geometry::Box2f& b, int size, double scale, bool mirror) {
  const double side = std::max({double(b.width), double(b.height), 1.0}) * scale;
  const double cx = b.x + b.width / 2.0, cy = b.y + b.height / 2.0, s = size / side;
  const cv::Matx23d m(s, 0, size / 2.0 - s * cx, 0, s, size / 2.0 - s * cy);
  if (!mirror) return m;
  return cv::Matx23d(-m(0, 0), -m(0, 1), size - 1 - m(0, 2), m(1, 0), m(1, 1), m(1, 2));  // x -> size - 1 - x
}

std::vector<geometry::Keypoint2d> DecodeHeatmaps(const cv::Mat& hm) {
  const int k = hm.size[0], h = hm.size[1], w = hm.size[2];
  std::vector<geometry::Keypoint2d> points(k);
  for (int i = 0; i < k; ++i) {
    const cv::Mat m(h, w, CV_32F, const_cast<float*>(hm.ptr<float>(i)));
    double peak;
    cv::Point at;
    cv::minMaxLoc(m, nullptr, &peak, nullptr, &at);
    auto refine = [](double c, double prev, double next) {
      const double d = prev - 2 * c + next;
      return std::abs(d) > 1e-6 ? std::clamp(0.5 * (prev - next) / d, -0.5, 0.5) : 0.0;
    };
    const double c = m.at<float>(at);
    const double dx = refine(c, m.at<float>(at.y, std::max(at.x - 1, 0)), m.at<float>(at.y, std::min(at.x + 1, w - 1)));
    const double dy = refine(c, m.at<float>(std::max(at.y - 1, 0), at.x), m.at<float>(std::min(at.y + 1, h - 1), at.x));
    points[i] = {{at.x + dx, at.y + dy}, std::clamp(peak, 0.0, 1.0)};
  }
  return points;
}

absl::StatusOr<KeyPointLocCodec> KeyPointLocCodec::Create(const KeyPointLocOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (options.input_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("keypointloc: input_size = ", options.input_size,
                                                   ": the codec needs the model's resolved size"));
  }
  return KeyPointLocCodec(options);
}

absl::StatusOr<std::unique_ptr<KeyPointLoc>> KeyPointLoc::Create(const OnnxModelOptions& model,
                                                                 const KeyPointLocOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  auto m = LoadSquareInputModel(model, "keypointloc", options.input_size, 160);
  if (!m.ok()) return m.status();
  if (m->input_size % options.stride != 0) {
    return absl::InvalidArgumentError(absl::StrCat("keypointloc: model '", model.path, "' takes a ", m->input_size,
                                                   "-px crop, not a multiple of the heatmap stride ", options.stride));
  }
  KeyPointLocOptions resolved = options;
  resolved.input_size = m->input_size;
  auto codec = KeyPointLocCodec::Create(resolved);
  if (!codec.ok()) return codec.status();
  return std::unique_ptr<KeyPointLoc>(new KeyPointLoc(std::move(*codec), std::move(m->model)));
}

cv::Mat LegMaskCrop::InFootprint() const {
  if (empty() || footprint_px.area() <= 0) return cv::Mat();
  const cv::Matx23d& t = heatmap_from_frame;
  const int w = footprint_px.width, h = footprint_px.height;
  if (t(0, 1) != 0 || t(1, 0) != 0) {  // a rotated crop: OpenCV's warp
    cv::Matx23d hm_from_roi = t;       // ROI pixel (x, y) is frame (x + x0, y + y0)
    hm_from_roi(0, 2) += t(0, 0) * footprint_px.x + t(0, 1) * footprint_px.y;
    hm_from_roi(1, 2) += t(1, 0) * footprint_px.x + t(1, 1) * footprint_px.y;
    cv::Mat prob;
    cv::warpAffine(logits, prob, cv::Mat(hm_from_roi), footprint_px.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT, cv::Scalar(-kOutsideLogit));
    return prob > 0;
  }
  // The crops are axis-aligned (CropFromFrame), so bilinear sampling is separable: each
  // heatmap row interpolated along x once, then each footprint row a blend of two of them.
  // warpAffine on the float logits was 8 % of the server's CPU on real frames.
  const int hw = logits.cols, hh = logits.rows;
  std::vector<int> col(w);
  std::vector<float> wx(w);
  for (int x = 0; x < w; ++x) {
    const double u = t(0, 0) * (x + footprint_px.x) + t(0, 2);
    const double u0 = std::floor(u);
    col[x] = static_cast<int>(std::clamp(u0, -2.0, double(hw)));  // past the edges: the border
    wx[x] = static_cast<float>(u - u0);
  }
  auto logit = [&](int r, int c) {
    return r < 0 || r >= hh || c < 0 || c >= hw ? -kOutsideLogit : logits.at<float>(r, c);
  };
  // Rows -1 .. hh: the heatmap's and a border row each side.
  std::vector<float> across(static_cast<size_t>(hh + 2) * w);
  for (int r = -1; r <= hh; ++r) {
    float* a = &across[static_cast<size_t>(r + 1) * w];
    for (int x = 0; x < w; ++x) a[x] = logit(r, col[x]) * (1 - wx[x]) + logit(r, col[x] + 1) * wx[x];
  }
  cv::Mat out(h, w, CV_8U, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    const double v = t(1, 1) * (y + footprint_px.y) + t(1, 2);
    const double v0 = std::floor(v);
    if (v0 < -1 || v0 >= hh) continue;  // both rows are border: no leg
    const float wy = static_cast<float>(v - v0);
    const float* a = &across[static_cast<size_t>(v0 + 1) * w];
    const float* b = a + w;
    uchar* o = out.ptr<uchar>(y);
    for (int x = 0; x < w; ++x) o[x] = a[x] * (1 - wy) + b[x] * wy > 0 ? 255 : 0;
  }
  return out;
}

void LegMaskCrop::PasteInto(cv::Mat* frame_mask) const {
  if (empty() || footprint_px.area() <= 0) return;
  (*frame_mask)(footprint_px).setTo(255, InFootprint());
}

cv::Mat LegMaskCrop::InFrame(cv::Size frame_size) const {
  cv::Mat m = cv::Mat::zeros(frame_size, CV_8U);
  PasteInto(&m);
  return m;
}

cv::Matx23d KeyPointLocCodec::CropTransform(const CropRow& row) const {
  return CropFromFrame(row.box_px, options_.input_size, options_.crop_scale, row.side == shoe::Side::kLeft);
}

absl::StatusOr<std::vector<ShoeKeypoints>> KeyPointLoc::Run(const cv::Mat& frame,
                                                            const std::vector<geometry::Box2f>& boxes,
                                                            const std::vector<shoe::Side>& sides) {
  if (sides.size() != boxes.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("keypointloc: ", sides.size(), " sides for ", boxes.size(), " boxes (one each)"));
  }
  std::vector<CropRow> rows;
  for (size_t i = 0; i < boxes.size(); ++i) rows.push_back({frame, boxes[i], sides[i]});
  return Run(rows);
}

absl::StatusOr<std::vector<ShoeKeypoints>> KeyPointLoc::Run(const std::vector<CropRow>& rows) {
  if (absl::Status s = ValidateRows(rows, "keypointloc"); !s.ok()) return s;
  std::vector<PreparedRow> prepared;
  std::vector<cv::Mat> inputs;
  for (const CropRow& r : rows) {
    auto p = codec_.Prepare(r);
    if (!p.ok()) return p.status();
    inputs.push_back(p->input);
    prepared.push_back(std::move(*p));
  }
  auto out = Forward(inputs);
  if (!out.ok()) return out.status();
  std::vector<ShoeKeypoints> results;
  for (size_t i = 0; i < rows.size(); ++i) results.push_back(codec_.Decode((*out)[i], prepared[i]));
  return results;
}

cv::Rect KeyPointLocCodec::SourceRect(const CropRow& row, cv::Size frame_size) const {
  return CropSourceRect(CropTransform(row), options_.input_size, frame_size);
}

absl::StatusOr<PreparedRow> KeyPointLocCodec::Prepare(const CropRow& row) const {
  return PrepareCrop(row, CropTransform(row), options_.input_size, "keypointloc");
}

absl::StatusOr<std::vector<cv::Mat>> KeyPointLoc::Forward(const std::vector<cv::Mat>& inputs) {
  auto out = model_->RunRows(inputs);
  if (!out.ok()) return out.status();
  const int k = options().num_keypoints, hm = options().input_size / options().stride;
  for (const cv::Mat& o : *out) {
    if (o.dims != 4 || o.size[1] != k + 1 || o.size[2] != hm || o.size[3] != hm) {
      return absl::InternalError(absl::StrCat("keypointloc: model output has an unexpected shape (expected Nx", k + 1,
                                              "x", hm, "x", hm, ")"));
    }
  }
  return out;
}

ShoeKeypoints KeyPointLocCodec::Decode(const cv::Mat& row, const PreparedRow& prepared) const {
  const cv::Matx23d& crop_from_frame = prepared.input_from_frame;
  const cv::Size frame_size = prepared.frame_size;
  const int k = options_.num_keypoints, hm = options_.input_size / options_.stride, size = options_.input_size;
  ShoeKeypoints result;
  const int shape[] = {k, hm, hm};
  // The row's (k + 1) x hm x hm floats, whatever its leading dimensions (a batch's row).
  const float* data = row.ptr<float>();
  const cv::Mat heat(3, shape, CV_32F, const_cast<float*>(data));
  result.keypoints = DecodeHeatmaps(heat);
  cv::Matx23d inv;
  cv::invertAffineTransform(crop_from_frame, inv);
  for (geometry::Keypoint2d& p : result.keypoints) {
    // Heatmap pixel h -> crop pixel (h + 0.5) * stride - 0.5 -> frame pixel.
    const double cx = (p.px.x() + 0.5) * options_.stride - 0.5, cy = (p.px.y() + 0.5) * options_.stride - 0.5;
    p.px = {inv(0, 0) * cx + inv(0, 1) * cy + inv(0, 2), inv(1, 0) * cx + inv(1, 1) * cy + inv(1, 2)};
  }
  // The leg logits stay in the crop (copied out of the batch's output), with the
  // heatmap_from_frame transform and the crop's footprint in the frame.
  LegMaskCrop& leg = result.leg_mask;
  cv::Mat(hm, hm, CV_32F, const_cast<float*>(data + static_cast<size_t>(k) * hm * hm)).copyTo(leg.logits);
  leg.heatmap_from_frame = crop_from_frame * (1.0 / options_.stride);
  leg.heatmap_from_frame(0, 2) += 0.5 / options_.stride - 0.5;
  leg.heatmap_from_frame(1, 2) += 0.5 / options_.stride - 0.5;
  // The crop's square in the frame (mirrored or not): from its corner nearest the origin.
  const double side = size / std::abs(crop_from_frame(0, 0));  // crop side in frame pixels
  const double x0 = std::min(inv(0, 2), inv(0, 0) * (size - 1) + inv(0, 2)), y0 = inv(1, 2);
  leg.footprint_px = cv::Rect(static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0)),
                              static_cast<int>(std::ceil(side)) + 2, static_cast<int>(std::ceil(side)) + 2) &
                     cv::Rect(0, 0, frame_size.width, frame_size.height);
  return result;
}

}  // namespace vton::core::inference
