#pragma once

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/camera.h"
#include "render/catalog.h"
#include "render/compositor.h"
#include "server/work_queue.h"

namespace vton::server {

// The server's renderer for kiosk sessions: one thread that owns the EGL context and the
// try-on compositor (an EGL context is current on one thread only; render/egl_context.h)
// and composites frames in arrival order. Jobs come from any worker; each job's callback
// runs on the render thread with the composited frame (CV_8UC3 BGR, the frame's size)
// and should only hand it on.
struct RenderJob {
  cv::Mat frame_bgr;
  core::geometry::Intrinsics intrinsics;
  std::vector<render::ShoeToDraw> shoes;
  cv::Mat leg_mask;  // CV_8U of the frame's size, or empty
};

class RenderThread {
 public:
  using Callback = std::function<void(absl::StatusOr<cv::Mat>)>;
  // Starts the thread and creates the context and compositor on it; fails (with EGL's
  // or the catalog's error) if either cannot be made.
  static absl::StatusOr<std::unique_ptr<RenderThread>> Create(std::vector<render::CatalogEntry> catalog);
  ~RenderThread();
  void Submit(RenderJob job, Callback done);
  // Renders what is queued, then ends the thread. Later jobs get UNAVAILABLE, on the
  // caller's thread (WorkQueue's stop).
  void Stop();
  const std::string& gl_renderer() const { return gl_renderer_; }

 private:
  RenderThread() = default;
  using Queue = WorkQueue<std::pair<RenderJob, Callback>>;
  void Loop(Queue& jobs, std::vector<render::CatalogEntry> catalog);
  std::mutex mu_;  // the start's outcome
  std::condition_variable started_cv_;
  bool started_ = false;
  absl::Status start_status_;
  std::string gl_renderer_;
  std::optional<Queue> jobs_;  // its one thread owns the context
};

}  // namespace vton::server
