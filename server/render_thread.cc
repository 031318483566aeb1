#include "server/render_thread.h"

#include <pthread.h>

#include "absl/strings/str_cat.h"
#include "render/egl_context.h"

namespace vton::server {

absl::StatusOr<std::unique_ptr<RenderThread>> RenderThread::Create(std::vector<render::CatalogEntry> catalog) {
  std::unique_ptr<RenderThread> r(new RenderThread());
  r->thread_ = std::thread([t = r.get(), c = std::move(catalog)]() mutable { t->Loop(std::move(c)); });
  std::unique_lock<std::mutex> lock(r->mu_);
  r->cv_.wait(lock, [&] { return r->started_; });
  if (!r->start_status_.ok()) {
    const absl::Status s = r->start_status_;
    lock.unlock();
    r->thread_.join();
    return s;
  }
  return r;
}

RenderThread::~RenderThread() { Stop(); }

void RenderThread::Submit(RenderJob job, Callback done) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!stopping_) {
      jobs_.emplace_back(std::move(job), std::move(done));
      cv_.notify_all();
      return;
    }
  }
  done(absl::UnavailableError("the render thread is stopped"));
}

void RenderThread::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    cv_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
}

void RenderThread::Loop(std::vector<render::CatalogEntry> catalog) {
  pthread_setname_np(pthread_self(), "vton-render");  // for top -H
  auto ctx = render::EglContext::Create();
  absl::StatusOr<std::unique_ptr<render::TryOnCompositor>> compositor =
      ctx.ok() ? render::TryOnCompositor::Create(std::move(catalog)) : ctx.status();
  {
    std::lock_guard<std::mutex> lock(mu_);
    started_ = true;
    if (!compositor.ok()) {
      start_status_ = absl::Status(compositor.status().code(),
                                   absl::StrCat("server renderer: ", compositor.status().message()));
    } else {
      gl_renderer_ = (*ctx)->renderer();
    }
    cv_.notify_all();
    if (!compositor.ok()) return;
  }
  for (;;) {
    std::pair<RenderJob, Callback> job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !jobs_.empty(); });
      if (jobs_.empty()) break;
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    const RenderJob& j = job.first;
    job.second((*compositor)->Composite(j.frame_bgr, j.intrinsics, j.shoes, j.leg_mask));
  }
  compositor->reset();  // GL objects go before the context
}

}  // namespace vton::server
