#pragma once

#include <algorithm>
#include <cstddef>
#include <numeric>
#include <vector>

namespace vton::core::geometry {

// Axis-aligned box in pixels: top-left corner (x, y) and size. Same as the wire Box.
struct Box2f {
  float x = 0;
  float y = 0;
  float width = 0;
  float height = 0;

  float Area() const { return std::max(0.0f, width) * std::max(0.0f, height); }
  float CenterX() const { return x + 0.5f * width; }
  float CenterY() const { return y + 0.5f * height; }
};

// The area the two boxes share.
inline float IntersectionArea(const Box2f& a, const Box2f& b) {
  const float ix = std::max(0.0f, std::min(a.x + a.width, b.x + b.width) - std::max(a.x, b.x));
  const float iy = std::max(0.0f, std::min(a.y + a.height, b.y + b.height) - std::max(a.y, b.y));
  return ix * iy;
}

// Intersection over union, 0 when either box is empty.
inline float IoU(const Box2f& a, const Box2f& b) {
  const float inter = IntersectionArea(a, b);
  const float uni = a.Area() + b.Area() - inter;
  return uni > 0 ? inter / uni : 0.0f;
}

// The share of the smaller box's area that lies inside the other box (1: one box
// contains the other), 0 when either box is empty.
inline float CoveredShare(const Box2f& a, const Box2f& b) {
  const float smaller = std::min(a.Area(), b.Area());
  return smaller > 0 ? IntersectionArea(a, b) / smaller : 0.0f;
}

// The part of the box (x0, y0)-(x1, y1) inside a width x height frame (empty when outside).
inline Box2f ClippedBox(double x0, double y0, double x1, double y1, double width, double height) {
  const double cx0 = std::clamp(x0, 0.0, width), cx1 = std::clamp(x1, 0.0, width);
  const double cy0 = std::clamp(y0, 0.0, height), cy1 = std::clamp(y1, 0.0, height);
  return Box2f{float(cx0), float(cy0), float(cx1 - cx0), float(cy1 - cy0)};
}

// Greedy non-maximum suppression: the indices of the boxes kept, best score first; a
// box is dropped when it overlaps a kept one by IoU >= iou, or when the smaller of the
// two lies inside the other by CoveredShare >= max_covered (> 1: never; a box nested
// in another has a low IoU). At most max_keep are kept.
inline std::vector<size_t> GreedyNms(const std::vector<Box2f>& boxes, const std::vector<float>& scores, float iou,
                                     size_t max_keep = static_cast<size_t>(-1), float max_covered = 2.0f) {
  std::vector<size_t> order(boxes.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return scores[a] > scores[b]; });
  std::vector<size_t> kept;
  for (size_t i : order) {
    if (kept.size() >= max_keep) break;
    if (std::none_of(kept.begin(), kept.end(), [&](size_t k) {
          return IoU(boxes[k], boxes[i]) >= iou || (max_covered <= 1 && CoveredShare(boxes[k], boxes[i]) >= max_covered);
        })) {
      kept.push_back(i);
    }
  }
  return kept;
}

}  // namespace vton::core::geometry
