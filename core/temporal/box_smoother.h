#pragma once

#include <deque>

#include "absl/status/status.h"
#include "core/geometry/box.h"

namespace vton::core::temporal {

struct BoxSmootherOptions {
  int window = 8;  // T of paper eq. 1
  absl::Status Validate() const;
};

// ROI stabilization by exponential weights decay (paper §3.2, eq. 1): the output box is
// sum_i P_i e^{-|i-t|} / sum_k e^{-|k-t|} over the last T boxes, t the current frame,
// so the newest box weighs 1, the one before e^-1, and so on. Until T boxes have been
// seen, the sums run over those there are. Box coordinates in pixels. One per track.
class BoxSmoother {
 public:
  explicit BoxSmoother(const BoxSmootherOptions& options = {}) : options_(options) {}
  geometry::Box2f Update(const geometry::Box2f& box_px);
  void Reset() { history_.clear(); }
  int size() const { return static_cast<int>(history_.size()); }

 private:
  BoxSmootherOptions options_;
  std::deque<geometry::Box2f> history_;  // newest last
};

}  // namespace vton::core::temporal
