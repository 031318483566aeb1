#include "server/render_thread.h"

#include "absl/strings/str_cat.h"
#include "render/egl_context.h"

namespace vton::server {

absl::StatusOr<std::unique_ptr<RenderThread>> RenderThread::Create(std::vector<render::CatalogEntry> catalog) {
  std::unique_ptr<RenderThread> r(new RenderThread());
  r->jobs_.emplace(WorkQueueOptions{"vton-render", 1, 0},
                   [t = r.get(), c = std::move(catalog)](Queue& q, int) { t->Loop(q, c); });
  std::unique_lock<std::mutex> lock(r->mu_);
  r->started_cv_.wait(lock, [&] { return r->started_; });
  if (!r->start_status_.ok()) {
    const absl::Status s = r->start_status_;
    lock.unlock();
    r->jobs_->Stop();
    return s;
  }
  return r;
}

RenderThread::~RenderThread() { Stop(); }

void RenderThread::Submit(RenderJob job, Callback done) {
  if (auto refused = jobs_->Push({std::move(job), std::move(done)})) {
    refused->second(absl::UnavailableError("the render thread is stopped"));
  }
}

void RenderThread::Stop() { jobs_->Stop(); }

void RenderThread::Loop(Queue& queue, std::vector<render::CatalogEntry> catalog) {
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
    started_cv_.notify_all();
    if (!compositor.ok()) return;
  }
  for (;;) {
    auto jobs = queue.Take();
    if (jobs.empty()) break;
    auto& [j, done] = jobs.front().item;
    done((*compositor)->Composite(j.frame_bgr, j.intrinsics, j.shoes, j.leg_mask));
  }
  compositor->reset();  // GL objects go before the context
}

}  // namespace vton::server
