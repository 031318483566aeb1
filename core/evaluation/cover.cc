#include "core/evaluation/cover.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/metrics/metrics.h"

namespace vton::core::evaluation {
namespace {

using geometry::Rigid3d;

using metrics::Mean;
using metrics::Median;

double MaskIoU(const cv::Mat& a, const cv::Mat& b) {
  const int inter = cv::countNonZero(a & b);
  if (inter == 0) return 0;
  return double(inter) / cv::countNonZero(a | b);
}

// A rotation whose camera looks at the model along -view (view: unit vector from the
// shoe toward the camera, model space), turned by `roll` about the line of sight.
Eigen::Quaterniond LookFrom(const Eigen::Vector3d& view, double roll) {
  const Eigen::Vector3d z = -view.normalized();  // the camera's optical axis, in the model
  const Eigen::Vector3d ref = std::abs(z.y()) > 0.95 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  Eigen::Vector3d x = ref.cross(z).normalized();
  Eigen::Vector3d y = z.cross(x);
  const double c = std::cos(roll), s = std::sin(roll);
  const Eigen::Vector3d xr = c * x + s * y, yr = -s * x + c * y;
  Eigen::Matrix3d cam_from_model;
  cam_from_model.row(0) = xr.transpose();
  cam_from_model.row(1) = yr.transpose();
  cam_from_model.row(2) = z.transpose();
  return Eigen::Quaterniond(cam_from_model).normalized();
}

// The search of CoverCeiling: poses scored by IoU in a small window around the truth.
class CeilingSearch {
 public:
  CeilingSearch(const DrawnShoeModel& model, const cv::Mat& truth, const geometry::Intrinsics& k, int window_px)
      : model_(model), k_(k), truth_(truth) {
    box_ = cv::boundingRect(truth);
    if (box_.area() == 0) return;
    const int gx = box_.width / 2, gy = box_.height / 2;
    window_ = cv::Rect(box_.x - gx, box_.y - gy, box_.width + 2 * gx, box_.height + 2 * gy) &
              cv::Rect(0, 0, truth.cols, truth.rows);
    scale_ = double(window_px) / std::max(window_.width, window_.height);
    cv::Mat small;
    cv::resize(truth(window_), small, cv::Size(std::max(1, int(std::lround(window_.width * scale_))),
                                               std::max(1, int(std::lround(window_.height * scale_)))),
               0, 0, cv::INTER_AREA);
    truth_small_ = small > 127;
  }

  bool empty() const { return box_.area() == 0 || cv::countNonZero(truth_small_) == 0; }

  // IoU of a pose in the window: the convex hull of the coarse model (fast), or the fine
  // model's triangles.
  double Score(const DrawnShoe& d, bool fine) const {
    const cv::Mat m = fine ? model_.silhouette->Draw(d.cam_from_model, d.side, k_, window_, scale_)
                           : model_.coarse->DrawHull(d.cam_from_model, d.side, k_, window_, scale_);
    return MaskIoU(m, truth_small_);
  }
  // The figure itself: the fine model over the whole frame, as the cover IoU is measured.
  double ScoreFull(const DrawnShoe& d) const {
    return MaskIoU(model_.silhouette->Draw(d.cam_from_model, d.side, k_), truth_ > 127);
  }

  // A pose of this rotation placed on the truth's box: its centre on the box's centre and
  // its size the box's (two corrections from a 27 cm shoe's depth).
  DrawnShoe Place(const Eigen::Quaterniond& rotation, shoe::Side side) const {
    const double u = box_.x + box_.width / 2.0, v = box_.y + box_.height / 2.0;
    double depth = k_.fx * 0.27 / std::max(box_.width, box_.height);
    DrawnShoe d{Rigid3d(rotation, depth * Eigen::Vector3d((u - k_.cx) / k_.fx, (v - k_.cy) / k_.fy, 1)), side};
    for (int pass = 0; pass < 2; ++pass) {
      const cv::Rect drawn = cv::boundingRect(model_.coarse->DrawHull(d.cam_from_model, side, k_, window_, scale_));
      if (drawn.area() == 0) break;  // drawn outside the window: left where it was placed
      const double size_ratio = std::sqrt(double(drawn.width) * drawn.height /
                                          std::max(1.0, scale_ * scale_ * box_.width * box_.height));
      const double du = (drawn.x + drawn.width / 2.0) / scale_ + window_.x - u;
      const double dv = (drawn.y + drawn.height / 2.0) / scale_ + window_.y - v;
      Eigen::Vector3d& t = d.cam_from_model.translation;
      t.x() -= du * t.z() / k_.fx;
      t.y() -= dv * t.z() / k_.fy;
      t *= size_ratio;  // along the ray: a larger drawing goes further away
    }
    return d;
  }

  // Coordinate descent: small turns about the camera's axes, moves across the line of
  // sight (in pixels of the frame) and along it (a share of the depth), halving the steps
  // when no move helps.
  std::pair<DrawnShoe, double> Refine(DrawnShoe d, bool fine, int levels, double first_step = 1.0) const {
    double best = Score(d, fine);
    double rot = first_step * 8.0 * M_PI / 180, px = first_step * 0.06 * std::max(box_.width, box_.height),
           depth = first_step * 0.06;
    for (int level = 0; level < levels; ++level) {
      for (int round = 0; round < 8; ++round) {
        bool moved = false;
        for (int p = 0; p < 6; ++p) {
          for (double sign : {1.0, -1.0}) {
            DrawnShoe c = d;
            Eigen::Vector3d& t = c.cam_from_model.translation;
            if (p < 3) {
              const Eigen::Quaterniond turn(Eigen::AngleAxisd(sign * rot, Eigen::Vector3d::Unit(p)));
              // About the shoe's origin: rotate the rotation, keep where the shoe is.
              c.cam_from_model.rotation = (turn * c.cam_from_model.rotation).normalized();
            } else if (p < 5) {
              t[p - 3] += sign * px * t.z() / (p == 3 ? k_.fx : k_.fy);
            } else {
              t *= 1 + sign * depth;
            }
            const double s = Score(c, fine);
            if (s > best + 1e-6) best = s, d = c, moved = true;
          }
        }
        if (!moved) break;
      }
      rot /= 2, px /= 2, depth /= 2;
    }
    return {d, best};
  }

 private:
  const DrawnShoeModel& model_;
  const geometry::Intrinsics& k_;
  const cv::Mat& truth_;
  cv::Rect box_, window_;
  double scale_ = 1;
  cv::Mat truth_small_;
};

}  // namespace

absl::StatusOr<std::vector<cv::Mat>> LoadShoeSilhouettes(const dataset::Dataset& split,
                                                        const dataset::ImageAnnotation& im) {
  std::vector<cv::Mat> out;
  const cv::Size size(im.width, im.height);
  auto read = [&](const std::string& rel) -> absl::StatusOr<cv::Mat> {
    cv::Mat m = cv::imread(split.root + "/" + rel, cv::IMREAD_GRAYSCALE);
    if (m.empty()) return absl::NotFoundError(absl::StrCat("cannot read shoe mask '", split.root, "/", rel, "'"));
    if (m.size() != size) {
      return absl::InvalidArgumentError(absl::StrCat("shoe mask '", rel, "' is ", m.cols, "x", m.rows, ", its image ",
                                                     im.width, "x", im.height));
    }
    return m;
  };
  if (!im.shoe_silhouettes.empty()) {
    auto bits = read(im.shoe_silhouettes);
    if (!bits.ok()) return bits.status();
    for (size_t j = 0; j < im.shoes.size(); ++j) {
      out.push_back(j < 8 ? (*bits & cv::Scalar(1 << j)) != 0 : cv::Mat::zeros(size, CV_8U));
    }
    return out;
  }
  if (!im.shoe_labels.empty()) {
    auto labels = read(im.shoe_labels);
    if (!labels.ok()) return labels.status();
    for (size_t j = 0; j < im.shoes.size(); ++j) out.push_back(*labels == static_cast<int>(j + 1));
    return out;
  }
  if (im.shoe_mask.empty()) return out;
  auto mask = read(im.shoe_mask);
  if (!mask.ok()) return mask.status();
  // Each shoe mask pixel to the box that holds it, the nearest centre where boxes overlap.
  cv::Mat owner(size, CV_8U, cv::Scalar(0));
  std::vector<Eigen::Vector2d> centres;
  for (const auto& s : im.shoes) centres.emplace_back(s.box_px.x + s.box_px.width / 2, s.box_px.y + s.box_px.height / 2);
  for (size_t j = 0; j < im.shoes.size(); ++j) {
    const auto& b = im.shoes[j].box_px;
    const cv::Rect r = cv::Rect(int(std::floor(b.x)), int(std::floor(b.y)), int(std::ceil(b.width)) + 1,
                                int(std::ceil(b.height)) + 1) &
                       cv::Rect(0, 0, im.width, im.height);
    for (int y = r.y; y < r.y + r.height; ++y) {
      uint8_t* o = owner.ptr<uint8_t>(y);
      for (int x = r.x; x < r.x + r.width; ++x) {
        if (o[x] != 0) {
          const Eigen::Vector2d p(x, y);
          if ((p - centres[j]).squaredNorm() >= (p - centres[o[x] - 1]).squaredNorm()) continue;
        }
        o[x] = static_cast<uint8_t>(j + 1);
      }
    }
  }
  const cv::Mat shoe = *mask > 127;
  for (size_t j = 0; j < im.shoes.size(); ++j) out.push_back(shoe & (owner == static_cast<int>(j + 1)));
  return out;
}

CoverMatch MatchCover(const std::vector<cv::Mat>& drawn, const std::vector<cv::Mat>& truth) {
  CoverMatch m;
  m.truth_iou.assign(truth.size(), 0);
  m.truth_drawn.assign(truth.size(), -1);
  m.drawn_best.assign(drawn.size(), 0);
  std::vector<std::vector<double>> iou(truth.size(), std::vector<double>(drawn.size(), 0));
  for (size_t t = 0; t < truth.size(); ++t) {
    for (size_t d = 0; d < drawn.size(); ++d) {
      iou[t][d] = MaskIoU(drawn[d], truth[t]);
      m.drawn_best[d] = std::max(m.drawn_best[d], iou[t][d]);
    }
  }
  std::vector<bool> used(drawn.size(), false);
  for (;;) {  // greedy, best pair first
    double best = 0;
    int bt = -1, bd = -1;
    for (size_t t = 0; t < truth.size(); ++t) {
      if (m.truth_drawn[t] >= 0) continue;
      for (size_t d = 0; d < drawn.size(); ++d) {
        if (!used[d] && iou[t][d] > best) best = iou[t][d], bt = int(t), bd = int(d);
      }
    }
    if (bt < 0) return m;
    m.truth_drawn[bt] = bd;
    m.truth_iou[bt] = best;
    used[bd] = true;
  }
}

absl::Status CeilingOptions::Validate() const {
  if (window_px < 16) return absl::InvalidArgumentError(absl::StrCat("window_px = ", window_px, " (at least 16)"));
  if (view_directions < 1) return absl::InvalidArgumentError(absl::StrCat("view_directions = ", view_directions));
  if (rolls < 1) return absl::InvalidArgumentError(absl::StrCat("rolls = ", rolls));
  if (refine_best < 0) return absl::InvalidArgumentError(absl::StrCat("refine_best = ", refine_best));
  if (!(max_turn_deg > 0)) return absl::InvalidArgumentError(absl::StrCat("max_turn_deg = ", max_turn_deg));
  return absl::OkStatus();
}

SilhouetteFit FitSilhouette(const DrawnShoeModel& model, const cv::Mat& truth, const geometry::Intrinsics& k,
                            const std::vector<DrawnShoe>& starts, const CeilingOptions& o) {
  SilhouetteFit fit;
  if (!model.silhouette || !model.coarse || truth.empty()) return fit;
  const CeilingSearch search(model, truth, k, o.window_px);
  if (search.empty()) return fit;
  // A grid pose is kept when its side is allowed and it turns at most max_turn_deg from
  // some start (any pose when there is no start).
  // The same holds for every refined pose: a refinement that turned further is not kept
  // (the best pose within the limit is), so that the limit bounds the answer, not only
  // the seeds.
  const double max_turn = o.max_turn_deg * M_PI / 180;
  auto near_a_start = [&](const DrawnShoe& d) {
    if (starts.empty() || o.max_turn_deg >= 180) return true;
    return std::any_of(starts.begin(), starts.end(), [&](const DrawnShoe& s) {
      return s.side == d.side && s.cam_from_model.rotation.angularDistance(d.cam_from_model.rotation) <= max_turn;
    });
  };
  auto allowed = [&](const DrawnShoe& d) { return (!o.side || d.side == *o.side) && near_a_start(d); };
  // The grid: view directions on a Fibonacci sphere, from above down to 15 degrees below
  // the sole's plane (cameras look down at feet, or across them), times the roll.
  std::vector<std::pair<double, DrawnShoe>> grid;
  const double golden = M_PI * (3 - std::sqrt(5.0));
  for (int i = 0; i < o.view_directions; ++i) {
    const double y = 1 - 2 * (i + 0.5) / o.view_directions;
    if (y < -0.26) continue;
    const double r = std::sqrt(1 - y * y), a = golden * i;
    const Eigen::Vector3d view(r * std::cos(a), y, r * std::sin(a));
    for (int j = 0; j < o.rolls; ++j) {
      for (shoe::Side side : {shoe::Side::kLeft, shoe::Side::kRight}) {
        const DrawnShoe d{Rigid3d(LookFrom(view, 2 * M_PI * j / o.rolls), Eigen::Vector3d::Zero()), side};
        if (!allowed(d)) continue;
        const DrawnShoe placed = search.Place(d.cam_from_model.rotation, side);
        grid.emplace_back(search.Score(placed, false), placed);
      }
    }
  }
  std::sort(grid.begin(), grid.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<DrawnShoe> candidates = starts;
  for (const DrawnShoe& s : starts) candidates.push_back(search.Place(s.cam_from_model.rotation, s.side));
  for (int i = 0; i < o.refine_best && i < static_cast<int>(grid.size()); ++i) candidates.push_back(grid[i].second);
  // Coarse refinement of every candidate, then the fine model's on the best.
  std::pair<DrawnShoe, double> best{DrawnShoe{}, -1};
  for (const DrawnShoe& c : candidates) {
    auto r = search.Refine(c, /*fine=*/false, 5);
    if (!allowed(r.first)) r = {c, search.Score(c, false)};  // turned too far: the candidate as it was
    if (r.second > best.second && allowed(r.first)) best = r;
  }
  for (const DrawnShoe& s : starts) {
    if (o.side && s.side != *o.side) continue;
    const double iou = search.ScoreFull(s);
    if (iou > fit.iou) fit = {s, iou};
  }
  if (best.second >= 0) {
    // The fine model's last word, at twice the resolution, from the coarse search's steps
    // on down.
    const CeilingSearch sharp(model, truth, k, 2 * o.window_px);
    DrawnShoe refined = sharp.Refine(best.first, /*fine=*/true, 3, 0.25).first;
    if (!allowed(refined)) refined = best.first;
    const double iou = sharp.ScoreFull(refined);
    if (iou > fit.iou) fit = {refined, iou};
  }
  return fit;
}

double CoverCeiling(const DrawnShoeModel& model, const cv::Mat& truth, const geometry::Intrinsics& k,
                    const std::vector<DrawnShoe>& starts, const CeilingOptions& o) {
  return FitSilhouette(model, truth, k, starts, o).iou;
}

void CoverStats::Add(const CoverMatch& m) {
  truth_shoes += static_cast<int>(m.truth_iou.size());
  drawn_shoes += static_cast<int>(m.drawn_best.size());
  for (double iou : m.truth_iou) {
    cover.push_back(iou);
    drawn_on_shoe += iou >= 0.5;
  }
  for (double best : m.drawn_best) drawn_on_nothing += best < 0.1;
}

double CoverStats::median_cover() const { return Median(cover); }
double CoverStats::mean_cover() const { return Mean(cover); }
double CoverStats::median_cover_drawn() const {
  std::vector<double> drawn;
  for (double c : cover) {
    if (c > 0) drawn.push_back(c);
  }
  return Median(drawn);
}
double CoverStats::mean_ceiling() const { return Mean(ceiling); }
double CoverStats::median_ceiling() const { return Median(ceiling); }
double CoverStats::ceiling_over_half() const {
  if (ceiling.empty()) return 0;
  return double(std::count_if(ceiling.begin(), ceiling.end(), [](double v) { return v >= 0.5; })) / ceiling.size();
}

double FrameCoverScore(const CoverMatch& m) {
  double nothing = 0;
  for (double b : m.drawn_best) nothing += b < 0.1;
  return (m.truth_iou.empty() ? 1.0 : Mean(m.truth_iou)) - 0.5 * nothing;
}

cv::Mat CoverTile(const cv::Mat& frame_bgr, const std::vector<cv::Mat>& truth, const std::vector<cv::Mat>& drawn,
                  const CoverMatch& match, const std::string& title, cv::Size tile_size) {
  const int title_h = 18;
  cv::Mat canvas = frame_bgr.clone();
  for (const cv::Mat& d : drawn) {
    cv::Mat red(canvas.size(), CV_8UC3, cv::Scalar(40, 40, 230));
    cv::Mat blended;
    cv::addWeighted(canvas, 0.45, red, 0.55, 0, blended);
    blended.copyTo(canvas, d);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(d.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(canvas, contours, -1, cv::Scalar(40, 40, 255), 2);
  }
  const double s = std::min(double(tile_size.width) / canvas.cols, double(tile_size.height - title_h) / canvas.rows);
  for (size_t t = 0; t < truth.size(); ++t) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(truth[t].clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(canvas, contours, -1, cv::Scalar(60, 230, 60), std::max(2, int(std::lround(2 / s))));
    const cv::Rect b = cv::boundingRect(truth[t]);
    if (b.area() == 0) continue;
    const std::string text = match.truth_drawn[t] >= 0 ? absl::StrFormat("%.2f", match.truth_iou[t]) : "none";
    cv::putText(canvas, text, cv::Point(b.x, std::max(14, b.y - 4)), cv::FONT_HERSHEY_SIMPLEX, 0.5 / s,
                cv::Scalar(0, 0, 0), std::max(3, int(4 / s)));
    cv::putText(canvas, text, cv::Point(b.x, std::max(14, b.y - 4)), cv::FONT_HERSHEY_SIMPLEX, 0.5 / s,
                cv::Scalar(255, 255, 255), std::max(1, int(1.5 / s)));
  }
  cv::Mat scaled;
  cv::resize(canvas, scaled, cv::Size(std::max(1, int(std::lround(canvas.cols * s))), std::max(1, int(std::lround(canvas.rows * s)))),
             0, 0, cv::INTER_AREA);
  cv::Mat tile(tile_size, CV_8UC3, cv::Scalar(30, 30, 30));
  scaled.copyTo(tile(cv::Rect((tile.cols - scaled.cols) / 2, title_h, scaled.cols, scaled.rows)));
  cv::rectangle(tile, cv::Rect(0, 0, tile.cols, title_h), cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(tile, title, cv::Point(4, 13), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(255, 255, 255), 1);
  return tile;
}

bool WorstFrames::Wants(double score) const {
  return keep_ > 0 && (static_cast<int>(frames_.size()) < keep_ || score < frames_.back().score);
}

void WorstFrames::Add(WorstFrame f) {
  if (!Wants(f.score)) return;
  auto at = std::upper_bound(frames_.begin(), frames_.end(), f.score,
                             [](double s, const WorstFrame& x) { return s < x.score; });
  frames_.insert(at, std::move(f));
  if (static_cast<int>(frames_.size()) > keep_) frames_.pop_back();
}

cv::Mat Strip(const std::vector<WorstFrame>& frames, int per_row) {
  if (frames.empty()) return {};
  per_row = std::max(1, per_row);
  int tile_w = 0, tile_h = 0;
  for (const auto& f : frames) tile_w = std::max(tile_w, f.tile.cols), tile_h = std::max(tile_h, f.tile.rows);
  const int n = static_cast<int>(frames.size()), cols = std::min(per_row, n), rows = (n + per_row - 1) / per_row;
  cv::Mat strip(rows * tile_h, cols * tile_w, CV_8UC3, cv::Scalar(30, 30, 30));
  for (int i = 0; i < n; ++i) {
    const cv::Mat& t = frames[i].tile;
    t.copyTo(strip(cv::Rect((i % per_row) * tile_w, (i / per_row) * tile_h, t.cols, t.rows)));
  }
  return strip;
}

}  // namespace vton::core::evaluation
