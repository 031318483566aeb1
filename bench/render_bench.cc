// Google Benchmarks of render/ on this machine's EGL (llvmpipe on CPU here): the
// server-side try-on composite of a 640x480 frame with two shoes and a leg mask, and one
// vton-synth image (render + annotation/post/JPEG). Run:
//   build/release/bench/vton-bench-render --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include "core/geometry/rigid3.h"
#include "render/compositor.h"
#include "render/egl_context.h"
#include "render/synth_scene.h"

using namespace vton;

namespace {

render::EglContext& Context() {
  static auto* ctx = render::EglContext::Create()->release();
  return *ctx;
}

void BM_CompositeTwoShoes640x480(benchmark::State& state, const char* asset) {
  Context();
  auto catalog = render::LoadShoeCatalog(VTON_SOURCE_DIR "/assets/shoes/catalog.json");
  auto comp = render::TryOnCompositor::Create(*catalog);
  if (!comp.ok()) {
    state.SkipWithError(std::string(comp.status().message()).c_str());
    return;
  }
  const core::geometry::Intrinsics k{520, 520, 319.5, 239.5, 640, 480};
  cv::Mat frame(480, 640, CV_8UC3);
  cv::randu(frame, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::Mat leg = cv::Mat::zeros(480, 640, CV_8U);
  cv::rectangle(leg, cv::Rect(260, 0, 80, 260), cv::Scalar(255), cv::FILLED);
  const auto cam = core::geometry::LookAt({0.6, 0.7, 0.0}, {0, 0.03, 0}, Eigen::Vector3d::UnitY());
  std::vector<render::ShoeToDraw> shoes = {
      {asset, "", core::shoe::Side::kLeft, cam * core::geometry::Rigid3d(Eigen::Quaterniond::Identity(), {0, 0, -0.1})},
      {asset, "", core::shoe::Side::kRight, cam * core::geometry::Rigid3d(Eigen::Quaterniond::Identity(), {0, 0, 0.1})}};
  if (auto warm = (*comp)->Composite(frame, k, shoes, leg); !warm.ok()) {  // loads the asset
    state.SkipWithError(std::string(warm.status().message()).c_str());
    return;
  }
  for (auto _ : state) {
    auto out = (*comp)->Composite(frame, k, shoes, leg);
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK_CAPTURE(BM_CompositeTwoShoes640x480, procedural, "canonical")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_CompositeTwoShoes640x480, materials_variants_shoe, "materials_variants_shoe")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_SynthImage640x480(benchmark::State& state) {
  Context();
  auto catalog = render::LoadShoeCatalog(VTON_SOURCE_DIR "/assets/shoes/catalog.json");
  auto kps = core::shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  auto synth = render::SynthRenderer::Create(*catalog, *kps, {});
  if (!synth.ok()) {
    state.SkipWithError(std::string(synth.status().message()).c_str());
    return;
  }
  int64_t i = 0;
  for (auto _ : state) {
    auto raw = (*synth)->Render((*synth)->SampleScene(1, i++));
    auto sample = (*synth)->Finish(*raw);
    benchmark::DoNotOptimize(sample);
  }
}
BENCHMARK(BM_SynthImage640x480)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
