#pragma once

#include <deque>

#include "absl/status/status.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::temporal {

struct SideFilterOptions {
  int window = 12;    // most recent raw predictions looked at
  int threshold = 5;  // a run must be at least this long to set or change the side
  // A raw side less sure than this is no evidence: it does not enter the window (until
  // the first sure one, it is passed through unsettled). An unsure classifier's guesses
  // would otherwise make runs of their own: 5 coin flips in a row come every 16 frames.
  float min_confidence = 0.6f;
  absl::Status Validate() const;
};

struct SideEstimate {
  shoe::Side side = shoe::Side::kLeft;
  bool settled = false;    // false until one run reached `threshold`
  float agreement = 0;     // fraction of the window that agrees with `side`
};

// Left/right optimization by the longest continuous invariant subarray (paper §3.3):
// of the last `window` raw predictions, take the longest run of one side; the emitted
// side becomes that run's side only when the run is at least `threshold` long. Isolated
// misclassifications therefore never switch the shoe model, and a real change comes
// through once the new side's run outgrows the old one's in the window. Before any run
// is long enough, the newest raw side is passed through with settled = false. Raw sides
// below min_confidence are left out.
class SideFilter {
 public:
  explicit SideFilter(const SideFilterOptions& options = {}) : options_(options) {}
  SideEstimate Update(shoe::Side raw, float confidence = 1.0f);
  void Reset();

 private:
  SideFilterOptions options_;
  std::deque<shoe::Side> history_;  // newest last
  SideEstimate current_;
};

}  // namespace vton::core::temporal
