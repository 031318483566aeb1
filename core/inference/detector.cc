#include "core/inference/detector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "absl/strings/str_cat.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {

absl::Status DetectorOptions::Validate() const {
  if ((input_size != 0 && input_size < 16) || max_shoes < 1 || !(nms_iou > 0 && nms_iou <= 1) ||
      !(nms_covered > 0) || !(score_threshold >= 0 && score_threshold < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "detector: input_size = ", input_size, ", max_shoes = ", max_shoes, ", nms_iou = ", nms_iou,
        ", nms_covered = ", nms_covered, ", score_threshold = ", score_threshold,
        " are invalid (need input_size 0 or >= 16, max_shoes >= 1, nms_iou in (0, 1], nms_covered > 0 (> 1 = off), "
        "score_threshold in [0, 1))"));
  }
  return absl::OkStatus();
}

std::vector<Detection> DecodeDetections(const cv::Mat& maps, const DetectorOptions& o) {
  if (o.input_size <= 0) return {};  // unresolved (0: "the model's"): ShoeDetector::Create resolves it
  const int g = maps.size[1];
  const float stride = float(o.input_size) / g;
  auto at = [&](int c, int y, int x) { return maps.at<float>(c, y, x); };
  struct Peak {
    float score;
    int x, y;
  };
  std::vector<Peak> peaks;
  for (int y = 0; y < g; ++y) {
    for (int x = 0; x < g; ++x) {
      const float s = 1.0f / (1.0f + std::exp(-at(0, y, x)));
      if (s < o.score_threshold) continue;
      bool is_max = true;
      for (int dy = -1; dy <= 1 && is_max; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int yy = y + dy, xx = x + dx;
          if (yy < 0 || xx < 0 || yy >= g || xx >= g || (dx == 0 && dy == 0)) continue;
          if (at(0, yy, xx) > at(0, y, x)) {
            is_max = false;
            break;
          }
        }
      }
      if (is_max) peaks.push_back({s, x, y});
    }
  }
  std::vector<geometry::Box2f> boxes;
  std::vector<float> scores;
  for (const Peak& p : peaks) {
    const float cx = (p.x + at(1, p.y, p.x)) * stride, cy = (p.y + at(2, p.y, p.x)) * stride;
    const float w = std::exp(at(3, p.y, p.x)) * 16, h = std::exp(at(4, p.y, p.x)) * 16;
    boxes.push_back({cx - w / 2, cy - h / 2, w, h});
    scores.push_back(p.score);
  }
  std::vector<Detection> out;
  for (size_t i : geometry::GreedyNms(boxes, scores, o.nms_iou, static_cast<size_t>(o.max_shoes), o.nms_covered)) {
    out.push_back({boxes[i], scores[i]});
  }
  return out;
}

absl::StatusOr<DetectorCodec> DetectorCodec::Create(const DetectorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (options.input_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("detector: input_size = ", options.input_size,
                                                   ": the codec needs the model's resolved size"));
  }
  return DetectorCodec(options);
}

absl::StatusOr<std::unique_ptr<ShoeDetector>> ShoeDetector::Create(const OnnxModelOptions& model,
                                                                   const DetectorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  // 0: the model's declared size; 128, the size of the first models, where it declares none.
  auto m = LoadSquareInputModel(model, "detector", options.input_size, 128);
  if (!m.ok()) return m.status();
  DetectorOptions resolved = options;
  resolved.input_size = m->input_size;
  auto codec = DetectorCodec::Create(resolved);
  if (!codec.ok()) return codec.status();
  return std::unique_ptr<ShoeDetector>(new ShoeDetector(std::move(*codec), std::move(m->model)));
}

absl::StatusOr<std::vector<std::vector<Detection>>> ShoeDetector::Run(const std::vector<cv::Mat>& frames) {
  std::vector<PreparedRow> prepared;
  std::vector<cv::Mat> inputs;
  for (size_t i = 0; i < frames.size(); ++i) {
    auto p = codec_.Prepare(frames[i]);
    if (!p.ok()) return absl::InvalidArgumentError(absl::StrCat("detector: frames[", i, "]: ", p.status().message()));
    inputs.push_back(p->input);
    prepared.push_back(std::move(*p));
  }
  auto out = Forward(inputs);
  if (!out.ok()) return out.status();
  std::vector<std::vector<Detection>> result;
  for (size_t i = 0; i < frames.size(); ++i) result.push_back(codec_.Decode((*out)[i], prepared[i]));
  return result;
}

absl::StatusOr<PreparedRow> DetectorCodec::Prepare(const cv::Mat& f) const {
  if (f.empty() || f.type() != CV_8UC3) {
    return absl::InvalidArgumentError(absl::StrCat("the frame must be 8-bit BGR, got type ", f.type()));
  }
  const int size = options_.input_size;
  // Letterbox, top-left aligned: area-average down first (warpAffine has no
  // INTER_AREA), as training/vton_train/dataset.py does. Halved (OpenCV's fast 2 x 2
  // path) while the rest of the way stays at least 2x, then area-averaged to the size:
  // a 640 x 480 frame to 144 x 108 costs 0.37 ms instead of 0.72 ms directly (an
  // area average by a non-integer factor is OpenCV's slow path).
  const double s = double(size) / std::max(f.cols, f.rows);
  const cv::Size target(std::max(1, int(std::lround(f.cols * s))), std::max(1, int(std::lround(f.rows * s))));
  cv::Mat src = f, small;
  while (src.cols / 2 >= 2 * target.width && src.rows / 2 >= 2 * target.height) {
    cv::Mat half;
    cv::resize(src, half, {src.cols / 2, src.rows / 2}, 0, 0, cv::INTER_AREA);
    src = half;
  }
  cv::resize(src, small, target, 0, 0, cv::INTER_AREA);
  PreparedRow p;
  p.input_from_frame = cv::Matx23d(s, 0, 0, 0, s, 0);
  p.frame_size = f.size();
  p.input = WarpToBlob(small, {cv::Matx23d(1, 0, 0, 0, 1, 0)}, size, cv::INTER_LINEAR);
  return p;
}

absl::StatusOr<std::vector<cv::Mat>> ShoeDetector::Forward(const std::vector<cv::Mat>& inputs) {
  auto out = model_->RunRows(inputs);
  if (!out.ok()) return out.status();
  const int size = options().input_size;
  for (const cv::Mat& o : *out) {
    const int g = o.dims == 4 ? o.size[2] : 0;
    if (o.dims != 4 || o.size[1] != 5 || g < 1 || o.size[3] != g || size % g != 0) {
      std::string shape;
      for (int d = 0; d < o.dims; ++d) absl::StrAppend(&shape, d ? "x" : "", o.size[d]);
      return absl::InternalError(
          absl::StrCat("detector: the model's output must be Nx5xGxG with G dividing ", size, ", got ", shape));
    }
  }
  return out;
}

std::vector<Detection> DetectorCodec::Decode(const cv::Mat& output_row, const PreparedRow& prepared) const {
  const int g = output_row.size[2];
  const int s3[] = {5, g, g};
  const cv::Mat maps(3, s3, CV_32F, const_cast<float*>(output_row.ptr<float>()));
  const float inv = static_cast<float>(1.0 / prepared.input_from_frame(0, 0));
  const float w = float(prepared.frame_size.width), h = float(prepared.frame_size.height);
  std::vector<Detection> result;
  for (Detection d : DecodeDetections(maps, options_)) {
    // Frame pixels, clipped to the frame (the training targets are clipped too).
    const float x0 = std::clamp(d.box_px.x * inv, 0.0f, w);
    const float y0 = std::clamp(d.box_px.y * inv, 0.0f, h);
    const float x1 = std::clamp((d.box_px.x + d.box_px.width) * inv, 0.0f, w);
    const float y1 = std::clamp((d.box_px.y + d.box_px.height) * inv, 0.0f, h);
    if (x1 - x0 < 1 || y1 - y0 < 1) continue;
    d.box_px = {x0, y0, x1 - x0, y1 - y0};
    result.push_back(d);
  }
  return result;
}

}  // namespace vton::core::inference
