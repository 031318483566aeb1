#pragma once

#include <algorithm>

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

// Intersection over union, 0 when either box is empty.
inline float IoU(const Box2f& a, const Box2f& b) {
  const float ix = std::max(0.0f, std::min(a.x + a.width, b.x + b.width) - std::max(a.x, b.x));
  const float iy = std::max(0.0f, std::min(a.y + a.height, b.y + b.height) - std::max(a.y, b.y));
  const float inter = ix * iy;
  const float uni = a.Area() + b.Area() - inter;
  return uni > 0 ? inter / uni : 0.0f;
}

}  // namespace vton::core::geometry
