#include "server/result_encoder.h"

#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "core/pose/gl_camera.h"

namespace vton::server {
namespace {

v1::PoseDisplay ToProto(core::pipeline::PoseDisplay d) {
  switch (d) {
    case core::pipeline::PoseDisplay::kShown: return v1::POSE_DISPLAY_SHOWN;
    case core::pipeline::PoseDisplay::kHeld: return v1::POSE_DISPLAY_HELD;
    case core::pipeline::PoseDisplay::kHidden: return v1::POSE_DISPLAY_HIDDEN;
  }
  return v1::POSE_DISPLAY_UNSPECIFIED;
}

v1::PoseRejection ToProto(core::pipeline::PoseRejection r) {
  using R = core::pipeline::PoseRejection;
  switch (r) {
    case R::kNone: return v1::POSE_REJECTION_NONE;
    case R::kNoPose: return v1::POSE_REJECTION_NO_POSE;
    case R::kTooFewKeypoints: return v1::POSE_REJECTION_TOO_FEW_KEYPOINTS;
    case R::kReprojection: return v1::POSE_REJECTION_REPROJECTION;
    case R::kTooClose: return v1::POSE_REJECTION_TOO_CLOSE;
    case R::kTooFar: return v1::POSE_REJECTION_TOO_FAR;
    case R::kDepthMismatch: return v1::POSE_REJECTION_DEPTH_MISMATCH;
    case R::kTooLarge: return v1::POSE_REJECTION_TOO_LARGE;
    case R::kMisplaced: return v1::POSE_REJECTION_MISPLACED;
  }
  return v1::POSE_REJECTION_NONE;
}

void SetVector(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

}  // namespace

void EncodeShoe(const core::pipeline::PipelineShoe& s, const core::geometry::Intrinsics& k,
                const v1::OutputOptions& outputs, v1::Shoe* out) {
  out->set_track_id(s.track_id);
  out->set_side(s.side.side == core::shoe::Side::kLeft ? v1::SIDE_LEFT : v1::SIDE_RIGHT);
  out->set_side_confidence(s.side.settled ? s.side.agreement : s.side_confidence_raw);
  out->set_score(s.score);
  auto* box = out->mutable_box();
  box->set_x(s.box_px.x);
  box->set_y(s.box_px.y);
  box->set_width(s.box_px.width);
  box->set_height(s.box_px.height);
  out->set_reprojection_error_px(static_cast<float>(s.reprojection_error_px));
  out->set_display(ToProto(s.display));
  out->set_rejection(ToProto(s.rejection));
  out->set_rejection_detail(s.rejection_detail);
  if (outputs.keypoints()) {
    for (const core::geometry::Keypoint2d& k : s.keypoints) {
      auto* kp = out->add_keypoints();
      kp->set_u(static_cast<float>(k.px.x()));
      kp->set_v(static_cast<float>(k.px.y()));
      kp->set_confidence(static_cast<float>(k.confidence));
    }
  }
  if (outputs.pose() && s.cam_from_model) {
    const auto& q = s.cam_from_model->rotation;
    auto* rot = out->mutable_cam_from_model()->mutable_rotation();
    rot->set_w(q.w());
    rot->set_x(q.x());
    rot->set_y(q.y());
    rot->set_z(q.z());
    SetVector(s.cam_from_model->translation, out->mutable_cam_from_model()->mutable_translation());
    const core::pose::GlClipPlanes clip;
    for (float v : core::pose::ColumnMajor(core::pose::GlModelview(*s.cam_from_model))) out->add_gl_modelview(v);
    for (float v : core::pose::ColumnMajor(core::pose::GlProjection(k, clip))) out->add_gl_projection(v);
    out->set_gl_near(static_cast<float>(clip.near_m));
    out->set_gl_far(static_cast<float>(clip.far_m));
    SetVector(s.pose_velocity.linear_mps, out->mutable_linear_velocity());
    SetVector(s.pose_velocity.angular_radps, out->mutable_angular_velocity());
  }
  if (outputs.leg_mask() && !s.leg_mask.empty()) {
    const cv::Size frame(k.width, k.height);
    auto* lm = out->mutable_leg_mask();
    lm->set_width(frame.width);
    lm->set_height(frame.height);
    if (outputs.mask_encoding() == v1::MASK_ENCODING_PNG) {
      std::vector<uchar> png;
      cv::imencode(".png", s.leg_mask.InFrame(frame), png, {cv::IMWRITE_PNG_COMPRESSION, 1});
      lm->set_png(png.data(), png.size());
    } else {  // from the footprint alone (what falls outside the frame is left out): no frame-sized mask
      const std::vector<uint32_t> runs = EncodeRle(frame, s.leg_mask.InFootprint(), s.leg_mask.footprint_px.tl());
      lm->mutable_rle()->Add(runs.begin(), runs.end());
    }
  }
}

std::vector<uint32_t> EncodeRle(const cv::Mat& mask, cv::Rect content) {
  content &= cv::Rect(0, 0, mask.cols, mask.rows);
  return EncodeRle(mask.size(), mask(content), content.tl());
}

std::vector<uint32_t> EncodeRle(cv::Size frame, const cv::Mat& part, cv::Point at) {
  const cv::Rect content = cv::Rect(at, part.size()) & cv::Rect(cv::Point(), frame);
  std::vector<uint32_t> runs;
  bool value = false;
  uint32_t run = 0;
  auto zeros = [&](int n) {  // n pixels known to be zero
    if (n <= 0) return;
    if (value) {
      runs.push_back(run);
      run = 0;
      value = false;
    }
    run += static_cast<uint32_t>(n);
  };
  for (int r = 0; r < frame.height; ++r) {
    if (r < content.y || r >= content.br().y || content.width == 0) {
      zeros(frame.width);
      continue;
    }
    zeros(content.x);
    const uchar* row = part.ptr<uchar>(r - at.y);
    for (int c = content.x; c < content.br().x; ++c) {
      if ((row[c - at.x] != 0) != value) {
        runs.push_back(run);
        run = 0;
        value = !value;
      }
      ++run;
    }
    zeros(frame.width - content.br().x);
  }
  runs.push_back(run);
  return runs;
}

}  // namespace vton::server
