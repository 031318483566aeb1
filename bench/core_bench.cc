// Google Benchmarks of the per-frame work in core/ outside the networks: PnP on the 40
// keypoints (each method), the temporal filters, the tracker and a crop's preparation. Run:
//   build/release/bench/vton-bench-core --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/geometry/viewpoints.h"
#include "core/inference/keypointloc.h"
#include "core/inference/onnx_model.h"
#include "core/inference/preprocess.h"
#include "core/pose/gl_camera.h"
#include "core/pose/solve_pnp.h"
#include "core/shoe/canonical_keypoints.h"
#include "core/temporal/tracker.h"

using namespace vton::core;

namespace {

const geometry::Intrinsics kCamera{520.0, 520.0, 319.5, 239.5, 640, 480};

struct PnpInput {
  std::vector<Eigen::Vector3d> model;
  std::vector<std::vector<Eigen::Vector2d>> views;  // 64 views, 1 px noise, `outliers` replaced
  std::vector<double> confidences;
};

const PnpInput& Input(double outliers) {
  static std::map<double, PnpInput>* cache = new std::map<double, PnpInput>();
  auto it = cache->find(outliers);
  if (it != cache->end()) return it->second;
  PnpInput in;
  auto kps = shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  if (!kps.ok()) std::abort();
  in.model = kps->positions;
  in.confidences.assign(in.model.size(), 0.9);
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 1.0);
  std::uniform_real_distribution<double> u(0, 640);
  geometry::SphereViewpointOptions o;
  o.count = 58;
  for (const auto& cam_from_model : geometry::SphereViewpoints(o)) {
    std::vector<Eigen::Vector2d> px;
    for (size_t i = 0; i < in.model.size(); ++i) {
      Eigen::Vector2d p = geometry::Project(kCamera, cam_from_model * in.model[i]);
      p += Eigen::Vector2d(n(rng), n(rng));
      if (i < outliers * in.model.size()) p = {u(rng), u(rng) * 0.75};
      px.push_back(p);
    }
    in.views.push_back(px);
  }
  return cache->emplace(outliers, in).first->second;
}

void BM_SolvePnp(benchmark::State& state, pose::PnpOptions options, double outliers) {
  const PnpInput& in = Input(outliers);
  size_t v = 0;
  for (auto _ : state) {
    auto r = pose::SolvePnp(in.model, in.views[v++ % in.views.size()], in.confidences, kCamera, options);
    benchmark::DoNotOptimize(r);
  }
}

pose::PnpOptions Dlt() {
  pose::PnpOptions o;
  o.init = pose::PnpInit::kDlt;
  o.refine = false;
  o.ransac = false;
  return o;
}
pose::PnpOptions NoRansac(pose::PnpInit init) {
  pose::PnpOptions o;
  o.init = init;
  o.ransac = false;
  return o;
}
pose::PnpOptions Full(pose::PnpInit init) {
  pose::PnpOptions o;
  o.init = init;
  return o;
}

BENCHMARK_CAPTURE(BM_SolvePnp, dlt_paper, Dlt(), 0.0)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolvePnp, epnp_lm, NoRansac(pose::PnpInit::kEpnp), 0.0)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolvePnp, sqpnp_lm, NoRansac(pose::PnpInit::kSqpnp), 0.0)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolvePnp, sqpnp_ransac_lm_0pct_outliers, Full(pose::PnpInit::kSqpnp), 0.0)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolvePnp, sqpnp_ransac_lm_20pct_outliers, Full(pose::PnpInit::kSqpnp), 0.2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolvePnp, dlt_ransac_lm_20pct_outliers, Full(pose::PnpInit::kDlt), 0.2)
    ->Unit(benchmark::kMicrosecond);

void BM_GlMatrices(benchmark::State& state) {
  const geometry::Rigid3d pose(geometry::QuaternionFromAngleAxis({0.1, 0.2, 0.3}), {0, 0, 1});
  for (auto _ : state) {
    auto mv = pose::ColumnMajor(pose::GlModelview(pose));
    auto pr = pose::ColumnMajor(pose::GlProjection(kCamera, {}));
    benchmark::DoNotOptimize(mv);
    benchmark::DoNotOptimize(pr);
  }
}
BENCHMARK(BM_GlMatrices);

void BM_BoxSmoother(benchmark::State& state) {
  temporal::BoxSmoother s;
  float x = 0;
  for (auto _ : state) benchmark::DoNotOptimize(s.Update({x += 0.1f, 10, 100, 60}));
}
BENCHMARK(BM_BoxSmoother);

void BM_SideFilter(benchmark::State& state) {
  temporal::SideFilter f;
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(f.Update(++i % 10 == 0 ? shoe::Side::kRight : shoe::Side::kLeft));
  }
}
BENCHMARK(BM_SideFilter);

void BM_OneEuro40Keypoints(benchmark::State& state) {
  temporal::OneEuroVectorFilter f(80, {1.5, 0.02, 1.0});
  Eigen::VectorXd v = Eigen::VectorXd::Random(80);
  double t = 0;
  for (auto _ : state) benchmark::DoNotOptimize(f.Filter(v, t += 1.0 / 30));
}
BENCHMARK(BM_OneEuro40Keypoints);

void BM_PoseFilter(benchmark::State& state) {
  temporal::PoseFilter f;
  double t = 0;
  for (auto _ : state) {
    t += 1.0 / 30;
    const geometry::Rigid3d p(geometry::QuaternionFromAngleAxis({0.1 * std::sin(t), 0.2, 0}), {0, 0, 1});
    benchmark::DoNotOptimize(f.Filter(p, t));
  }
}
BENCHMARK(BM_PoseFilter);

void BM_TrackerTwoShoes(benchmark::State& state) {
  temporal::ShoeTracker tracker;
  std::vector<temporal::ShoeObservation> obs(2);
  for (int s = 0; s < 2; ++s) {
    obs[s].box_px = {100.0f + 250 * s, 200, 120, 80};
    obs[s].side_raw = s ? shoe::Side::kRight : shoe::Side::kLeft;
    obs[s].keypoints.assign(40, geometry::Keypoint2d{Eigen::Vector2d(150 + 250 * s, 240), 0.9});
    obs[s].cam_from_model = geometry::Rigid3d(Eigen::Quaterniond::Identity(), {0.1 * s, 0, 1});
  }
  double t = 0;
  for (auto _ : state) {
    t += 1.0 / 30;
    for (auto& o : obs) o.box_px.x += 0.5f;
    benchmark::DoNotOptimize(tracker.Update(obs, t));
  }
}
BENCHMARK(BM_TrackerTwoShoes)->Unit(benchmark::kMicrosecond);

// A network row's preparation on a session's worker: the crop warped out of a 640 x 480
// frame and normalized into its 1 x 3 x S x S blob (KeyPointLoc 128, the classifier 96), on
// one OpenCV thread.
void BM_PrepareCrop(benchmark::State& state) {
  cv::setNumThreads(1);  // as in the server (--cv-threads 1)
  const int size = static_cast<int>(state.range(0));
  cv::Mat frame(480, 640, CV_8UC3);
  cv::randu(frame, 0, 256);
  const cv::Matx23d t = inference::CropFromFrame({300, 250, 90, 60}, size, 1.35);
  for (auto _ : state) benchmark::DoNotOptimize(inference::WarpToBlob(frame, {t}, size, cv::INTER_LINEAR).data);
}
BENCHMARK(BM_PrepareCrop)->Arg(128)->Arg(96)->Unit(benchmark::kMicrosecond);

// One forward pass of a shipped network, per row, on each inference backend, at batch
// 1 and 2 (the server's KeyPointLoc batch), on one thread (the server's).
// args: network (0 KeyPointLoc 128, 1 detector 144, 2 classifier 96), backend (0 XNNPACK,
// 1 OpenCV DNN), batch.
void BM_NetworkForward(benchmark::State& state) {
  cv::setNumThreads(1);
  static const char* kFiles[] = {"keypointloc.onnx", "detector.onnx", "classifier.onnx"};
  static const int kSizes[] = {128, 144, 96};
  const int net = static_cast<int>(state.range(0)), batch = static_cast<int>(state.range(2));
  const inference::Backend backend = state.range(1) == 0 ? inference::Backend::kXnnpack : inference::Backend::kOpenCvDnn;
  auto model = inference::OnnxModel::Create({std::string(VTON_SOURCE_DIR "/assets/models/") + kFiles[net], backend});
  if (!model.ok()) {
    state.SkipWithError(std::string(model.status().message()).c_str());
    return;
  }
  const int shape[] = {batch, 3, kSizes[net], kSizes[net]};
  cv::Mat blob(4, shape, CV_32F);
  cv::randn(blob, 0, 1);
  for (auto _ : state) benchmark::DoNotOptimize((*model)->Run(blob));
  state.SetLabel(std::string(kFiles[net]) + (backend == inference::Backend::kXnnpack ? " xnnpack" : " opencv"));
  state.counters["per_row"] =
      benchmark::Counter(batch, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_NetworkForward)
    ->ArgsProduct({{0, 1, 2}, {0, 1}, {1, 2}})
    ->ArgNames({"net", "opencv", "batch"})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
