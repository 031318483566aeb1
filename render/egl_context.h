#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace vton::render {

struct EglContextOptions {
  // "auto": an EGL device (NVIDIA's EGL device platform) when one exists, else Mesa's
  // surfaceless platform (llvmpipe on CPU). "device" / "surfaceless" force one.
  std::string platform = "auto";
};

// A headless OpenGL ES 3 context with no window and no display server. Thread rule:
// one render thread owns a context; Create() makes it current on the calling thread,
// and every GL call on it must come from that thread.
class EglContext {
 public:
  static absl::StatusOr<std::unique_ptr<EglContext>> Create(const EglContextOptions& options = {});
  ~EglContext();
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  // Makes the context current on the calling thread (after Create it already is).
  absl::Status MakeCurrent();
  const std::string& platform() const { return platform_; }   // "device" or "surfaceless"
  const std::string& renderer() const { return renderer_; }   // GL_RENDERER, GL_VERSION

 private:
  EglContext() = default;
  void* display_ = nullptr;
  void* context_ = nullptr;
  std::string platform_;
  std::string renderer_;
};

}  // namespace vton::render
