#include "core/temporal/tracker.h"

#include <algorithm>
#include <tuple>

#include "absl/strings/str_cat.h"

namespace vton::core::temporal {

absl::Status TrackerOptions::Validate() const {
  if (!(match_iou > 0 && match_iou <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("tracker.match_iou = ", match_iou,
                                                   " (must be in (0, 1])"));
  }
  if (max_missed < 0 || max_tracks < 1) {
    return absl::InvalidArgumentError(absl::StrCat("tracker.max_missed = ", max_missed,
                                                   ", max_tracks = ", max_tracks,
                                                   " (need >= 0 and >= 1)"));
  }
  if (absl::Status s = box.Validate(); !s.ok()) return s;
  if (absl::Status s = side.Validate(); !s.ok()) return s;
  if (absl::Status s = keypoints.Validate(); !s.ok()) return s;
  return pose.Validate();
}

struct ShoeTracker::Track {
  Track(uint32_t id, const TrackerOptions& o)
      : box_smoother(o.box), side_filter(o.side), keypoint_filter(0, o.keypoints),
        pose_filter(o.pose) {
    state.track_id = id;
  }
  TrackedShoe state;
  BoxSmoother box_smoother;
  SideFilter side_filter;
  OneEuroVectorFilter keypoint_filter;
  PoseFilter pose_filter;
};

ShoeTracker::ShoeTracker(const TrackerOptions& options) : options_(options) {}
ShoeTracker::~ShoeTracker() = default;
ShoeTracker::ShoeTracker(ShoeTracker&&) noexcept = default;
ShoeTracker& ShoeTracker::operator=(ShoeTracker&&) noexcept = default;

int ShoeTracker::num_tracks() const { return static_cast<int>(tracks_.size()); }

void ShoeTracker::Reset() {
  tracks_.clear();
  next_id_ = 1;
}

std::vector<TrackedShoe> ShoeTracker::Update(const std::vector<ShoeObservation>& observations,
                                             double time_s) {
  // Greedy IoU matching: best pair first.
  std::vector<std::tuple<float, int, int>> pairs;  // iou, track, observation
  for (int t = 0; t < static_cast<int>(tracks_.size()); ++t) {
    for (int o = 0; o < static_cast<int>(observations.size()); ++o) {
      const float iou = geometry::IoU(tracks_[t]->state.box_px, observations[o].box_px);
      if (iou >= options_.match_iou) pairs.emplace_back(iou, t, o);
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const auto& a, const auto& b) {
    return std::get<0>(a) > std::get<0>(b);
  });
  std::vector<int> obs_of_track(tracks_.size(), -1);
  std::vector<bool> obs_used(observations.size(), false);
  for (const auto& [iou, t, o] : pairs) {
    if (obs_of_track[t] >= 0 || obs_used[o]) continue;
    obs_of_track[t] = o;
    obs_used[o] = true;
  }
  for (int o = 0; o < static_cast<int>(observations.size()); ++o) {
    if (obs_used[o] || static_cast<int>(tracks_.size()) >= options_.max_tracks) continue;
    tracks_.push_back(std::make_unique<Track>(next_id_++, options_));
    obs_of_track.push_back(o);
  }

  for (size_t t = 0; t < tracks_.size(); ++t) {
    Track& tr = *tracks_[t];
    TrackedShoe& s = tr.state;
    ++s.age;
    if (obs_of_track[t] < 0) {
      s.observed = false;
      s.observation = -1;
      ++s.missed;
      continue;
    }
    const ShoeObservation& ob = observations[obs_of_track[t]];
    s.observed = true;
    s.observation = obs_of_track[t];
    s.missed = 0;
    s.score = ob.score;
    s.box_px = options_.smoothing ? tr.box_smoother.Update(ob.box_px) : ob.box_px;
    if (ob.side_raw) {
      const shoe::Side before = s.side.side;
      s.side = options_.smoothing ? tr.side_filter.Update(*ob.side_raw, ob.side_confidence)
                                  : SideEstimate{*ob.side_raw, true, 1.0f};
      // A different side means a different (mirrored) model: its pose history does not
      // carry over.
      if (s.side.side != before) tr.pose_filter.Reset();
    }
    if (!ob.keypoints.empty()) {
      const int n = static_cast<int>(ob.keypoints.size());
      if (tr.keypoint_filter.size() != 2 * n) tr.keypoint_filter = OneEuroVectorFilter(2 * n, options_.keypoints);
      Eigen::VectorXd flat(2 * n);
      for (int i = 0; i < n; ++i) flat.segment<2>(2 * i) = ob.keypoints[i].px;
      const Eigen::VectorXd out = options_.smoothing ? tr.keypoint_filter.Filter(flat, time_s) : flat;
      s.keypoints = ob.keypoints;
      for (int i = 0; i < n; ++i) s.keypoints[i].px = out.segment<2>(2 * i);
    }
    if (ob.cam_from_model) {
      s.cam_from_model =
          options_.smoothing ? tr.pose_filter.Filter(*ob.cam_from_model, time_s) : *ob.cam_from_model;
      // Unsmoothed poses carry no velocity (zero): there is no filter to estimate it.
      s.pose_velocity = options_.smoothing ? tr.pose_filter.velocity() : PoseVelocity{};
    }
  }

  tracks_.erase(std::remove_if(tracks_.begin(), tracks_.end(),
                               [&](const auto& tr) { return tr->state.missed > options_.max_missed; }),
                tracks_.end());
  std::vector<TrackedShoe> out;
  for (const auto& tr : tracks_) out.push_back(tr->state);
  std::stable_sort(out.begin(), out.end(), [](const TrackedShoe& a, const TrackedShoe& b) {
    return std::make_tuple(!a.observed, a.track_id) < std::make_tuple(!b.observed, b.track_id);
  });
  return out;
}

}  // namespace vton::core::temporal
