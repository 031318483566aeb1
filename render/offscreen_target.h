#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>

#include "absl/status/statusor.h"

namespace vton::render {

// An offscreen framebuffer: multisampled colour (RGBA8) + depth (24 bit) that is
// resolved into a single-sampled texture for readback. Use on the thread that owns the
// current EglContext. Window y is up in GL; ReadBgr() returns a top-down cv::Mat (row 0
// is the image's top row), the frame convention of core/pose/gl_camera.h.
class OffscreenTarget {
 public:
  // samples: 0 or 1 = no multisampling; clamped to GL_MAX_SAMPLES.
  static absl::StatusOr<std::unique_ptr<OffscreenTarget>> Create(int width, int height,
                                                                 int samples = 4);
  ~OffscreenTarget();
  OffscreenTarget(const OffscreenTarget&) = delete;
  OffscreenTarget& operator=(const OffscreenTarget&) = delete;

  // Binds the (multisampled) framebuffer and sets the viewport to the full target.
  void Bind();
  // Resolves the samples and reads the pixels back: CV_8UC3 BGR, top row first.
  absl::StatusOr<cv::Mat> ReadBgr();

  int width() const { return width_; }
  int height() const { return height_; }
  int samples() const { return samples_; }

 private:
  OffscreenTarget() = default;
  int width_ = 0, height_ = 0, samples_ = 0;
  unsigned msaa_fbo_ = 0, color_rb_ = 0, depth_rb_ = 0;
  unsigned resolve_fbo_ = 0, resolve_rb_ = 0;
};

}  // namespace vton::render
