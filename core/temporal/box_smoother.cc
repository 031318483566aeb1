#include "core/temporal/box_smoother.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace vton::core::temporal {

absl::Status BoxSmootherOptions::Validate() const {
  if (window < 1 || window > 1000) {
    return absl::InvalidArgumentError(absl::StrCat("box_window = ", window, " (must be 1..1000)"));
  }
  return absl::OkStatus();
}

geometry::Box2f BoxSmoother::Update(const geometry::Box2f& box) {
  history_.push_back(box);
  while (static_cast<int>(history_.size()) > std::max(1, options_.window)) history_.pop_front();
  // Paper eq. 1: weight of frame i is e^{-|i - t|}, normalized over the window.
  double sx = 0, sy = 0, sw = 0, sh = 0, norm = 0;
  const int t = static_cast<int>(history_.size()) - 1;
  for (int i = 0; i <= t; ++i) {
    const double w = std::exp(-std::abs(i - t));
    sx += w * history_[i].x;
    sy += w * history_[i].y;
    sw += w * history_[i].width;
    sh += w * history_[i].height;
    norm += w;
  }
  return {static_cast<float>(sx / norm), static_cast<float>(sy / norm),
          static_cast<float>(sw / norm), static_cast<float>(sh / norm)};
}

}  // namespace vton::core::temporal
