#include "render/offscreen_target.h"

#include <GLES3/gl3.h>

#include <algorithm>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_format.h"

namespace vton::render {

absl::StatusOr<std::unique_ptr<OffscreenTarget>> OffscreenTarget::Create(int width, int height,
                                                                         int samples) {
  GLint max_size = 0, max_samples = 0;
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &max_size);
  glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
  if (max_size == 0) {
    return absl::FailedPreconditionError("offscreen target: no current GL context on this thread");
  }
  if (width <= 0 || height <= 0 || width > max_size || height > max_size) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "offscreen target: size %dx%d is invalid (1..%d per side)", width, height, max_size));
  }
  std::unique_ptr<OffscreenTarget> t(new OffscreenTarget());
  t->width_ = width;
  t->height_ = height;
  t->samples_ = std::clamp(samples, 0, static_cast<int>(max_samples));

  glGenFramebuffers(1, &t->msaa_fbo_);
  glGenRenderbuffers(1, &t->color_rb_);
  glGenRenderbuffers(1, &t->depth_rb_);
  glBindFramebuffer(GL_FRAMEBUFFER, t->msaa_fbo_);
  glBindRenderbuffer(GL_RENDERBUFFER, t->color_rb_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, t->samples_, GL_RGBA8, width, height);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, t->color_rb_);
  glBindRenderbuffer(GL_RENDERBUFFER, t->depth_rb_);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, t->samples_, GL_DEPTH_COMPONENT24, width, height);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, t->depth_rb_);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    return absl::InternalError("offscreen target: multisampled framebuffer is incomplete");
  }
  glGenFramebuffers(1, &t->resolve_fbo_);
  glGenRenderbuffers(1, &t->resolve_rb_);
  glBindFramebuffer(GL_FRAMEBUFFER, t->resolve_fbo_);
  glBindRenderbuffer(GL_RENDERBUFFER, t->resolve_rb_);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, t->resolve_rb_);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    return absl::InternalError("offscreen target: resolve framebuffer is incomplete");
  }
  t->Bind();
  return t;
}

OffscreenTarget::~OffscreenTarget() {
  glDeleteFramebuffers(1, &msaa_fbo_);
  glDeleteFramebuffers(1, &resolve_fbo_);
  glDeleteRenderbuffers(1, &color_rb_);
  glDeleteRenderbuffers(1, &depth_rb_);
  glDeleteRenderbuffers(1, &resolve_rb_);
}

void OffscreenTarget::Bind() {
  glBindFramebuffer(GL_FRAMEBUFFER, msaa_fbo_);
  glViewport(0, 0, width_, height_);
}

absl::StatusOr<cv::Mat> OffscreenTarget::ReadBgr() {
  glBindFramebuffer(GL_READ_FRAMEBUFFER, msaa_fbo_);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, resolve_fbo_);
  glBlitFramebuffer(0, 0, width_, height_, 0, 0, width_, height_, GL_COLOR_BUFFER_BIT, GL_NEAREST);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, resolve_fbo_);
  cv::Mat rgba(height_, width_, CV_8UC4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data);
  if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
    return absl::InternalError(absl::StrFormat("offscreen target: readback failed (GL error 0x%04x)", err));
  }
  Bind();
  cv::Mat bgr;
  cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
  cv::flip(bgr, bgr, 0);  // GL rows are bottom-up
  return bgr;
}

}  // namespace vton::render
