// The server's render thread under concurrency (the tsan preset runs this): jobs from
// several workers at once, each answered exactly once on the render thread with the
// composited frame; Stop racing the submitters renders what was queued and answers every
// later job UNAVAILABLE. Real EGL (Mesa's llvmpipe here).
#include "server/render_thread.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "render/catalog.h"

namespace vton::server {
namespace {

using namespace std::chrono_literals;

std::unique_ptr<RenderThread> MakeRenderThread() {
  auto catalog = render::LoadShoeCatalog(VTON_SOURCE_DIR "/assets/shoes/catalog.json");
  EXPECT_TRUE(catalog.ok()) << catalog.status();
  auto r = RenderThread::Create(catalog.ok() ? *catalog : std::vector<render::CatalogEntry>{});
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? std::move(*r) : nullptr;
}

RenderJob Job(int value) {
  RenderJob job;
  job.frame_bgr = cv::Mat(48, 64, CV_8UC3, cv::Scalar(value, value, value));
  job.intrinsics = {60, 60, 32, 24, 64, 48};
  return job;  // no shoe: the frame comes back as it went
}

TEST(RenderThread, JobsFromManyThreadsAreEachAnsweredOnceAndStopAnswersTheRest) {
  auto renderer = MakeRenderThread();
  ASSERT_NE(renderer, nullptr);
  const int threads = 4, per_thread = 40;
  std::atomic<int> ok{0}, unavailable{0}, other{0}, wrong{0};
  std::vector<std::atomic<int>> answered(threads * per_thread);
  std::vector<std::thread> submitters;
  for (int t = 0; t < threads; ++t) {
    submitters.emplace_back([&, t] {
      for (int i = 0; i < per_thread; ++i) {
        const int id = t * per_thread + i, value = id % 200;
        renderer->Submit(Job(value), [&, id, value](absl::StatusOr<cv::Mat> out) {
          ++answered[id];
          if (out.ok()) {
            ++ok;
            if (out->size() != cv::Size(64, 48) || out->at<cv::Vec3b>(10, 10)[0] != value) ++wrong;
          } else if (absl::IsUnavailable(out.status())) {
            ++unavailable;
          } else {
            ++other;
          }
        });
        if (i == per_thread / 2 && t == 0) std::this_thread::sleep_for(2ms);
      }
    });
  }
  std::this_thread::sleep_for(5ms);
  renderer->Stop();  // races the submitters: what was queued is rendered, later jobs refused
  for (auto& s : submitters) s.join();
  renderer.reset();
  for (int id = 0; id < threads * per_thread; ++id) EXPECT_EQ(answered[id].load(), 1) << "job " << id;
  EXPECT_EQ(ok + unavailable, threads * per_thread);
  EXPECT_EQ(other.load(), 0);
  EXPECT_EQ(wrong.load(), 0);
  EXPECT_GT(ok.load(), 0);
}

}  // namespace
}  // namespace vton::server
