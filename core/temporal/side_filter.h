#pragma once

#include <deque>

#include "absl/status/status.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::temporal {

struct SideFilterOptions {
  int window = 12;    // most recent raw predictions looked at
  int threshold = 5;  // a run must be at least this long to set or change the side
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
// is long enough, the newest raw side is passed through with settled = false.
class SideFilter {
 public:
  explicit SideFilter(const SideFilterOptions& options = {}) : options_(options) {}
  SideEstimate Update(shoe::Side raw);
  void Reset();

 private:
  SideFilterOptions options_;
  std::deque<shoe::Side> history_;  // newest last
  SideEstimate current_;
};

}  // namespace vton::core::temporal
