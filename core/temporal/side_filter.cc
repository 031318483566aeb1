#include "core/temporal/side_filter.h"

#include "absl/strings/str_cat.h"

namespace vton::core::temporal {

absl::Status SideFilterOptions::Validate() const {
  if (!(min_confidence >= 0 && min_confidence <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("side_min_confidence = ", min_confidence, " (must be in [0, 1])"));
  }
  if (threshold < 1 || window < threshold || window > 1000) {
    return absl::InvalidArgumentError(absl::StrCat("side_window = ", window, ", side_threshold = ",
                                                   threshold,
                                                   " (need 1 <= threshold <= window <= 1000)"));
  }
  return absl::OkStatus();
}

void SideFilter::Reset() {
  history_.clear();
  current_ = {};
}

SideEstimate SideFilter::Update(shoe::Side raw, float confidence) {
  if (confidence < options_.min_confidence) {
    if (history_.empty()) current_.side = raw;  // nothing better yet
    return current_;
  }
  history_.push_back(raw);
  while (static_cast<int>(history_.size()) > options_.window) history_.pop_front();

  // Longest invariant (constant) subarray; on a tie the newer run wins.
  int best_len = 0, run = 0;
  shoe::Side best_side = raw;
  for (size_t i = 0; i < history_.size(); ++i) {
    run = (i > 0 && history_[i] == history_[i - 1]) ? run + 1 : 1;
    if (run >= best_len) {
      best_len = run;
      best_side = history_[i];
    }
  }
  if (best_len >= options_.threshold) {
    current_.side = best_side;
    current_.settled = true;
  } else if (!current_.settled) {
    current_.side = raw;
  }
  int agree = 0;
  for (shoe::Side s : history_) agree += s == current_.side;
  current_.agreement = static_cast<float>(agree) / history_.size();
  return current_;
}

}  // namespace vton::core::temporal
