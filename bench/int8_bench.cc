// KeyPointLoc's 36 convolutions on XNNPACK in float (f32, what the server runs) and in
// int8 (qc8: int8 activations, per-channel int8 weights), one batch row, one thread: the
// question of issue 28's step 3, whether int8 operators would make KeyPointLoc cheaper on
// this CPU, asked of the operators alone before any calibration work. The shapes are
// assets/models/keypointloc.onnx's (out, in per group, kernel, stride, groups, output size);
// the weights are random, which costs the kernels nothing. Not the network: ReLUs are the
// operators' clamps, and Adds, Resizes, the Slices and the Concat (a few percent of the
// forward) are left out of both.
//
//   build/release/bench/vton-bench-int8 [--benchmark_repetitions=5]
#include <benchmark/benchmark.h>
#include <xnnpack.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace {

struct Layer {
  int out, in_per_group, kernel, stride, groups, out_h, out_w;
};
// From the ONNX graph (shape inference), in order.
constexpr Layer kKeyPointLoc[] = {
    {12, 3, 3, 2, 1, 64, 64},   {12, 1, 3, 1, 12, 64, 64},   {12, 12, 1, 1, 1, 64, 64},  {48, 12, 1, 1, 1, 64, 64},
    {48, 1, 3, 2, 48, 32, 32},  {18, 48, 1, 1, 1, 32, 32},   {72, 18, 1, 1, 1, 32, 32},  {72, 1, 3, 1, 72, 32, 32},
    {18, 72, 1, 1, 1, 32, 32},  {72, 18, 1, 1, 1, 32, 32},   {72, 1, 3, 2, 72, 16, 16},  {24, 72, 1, 1, 1, 16, 16},
    {96, 24, 1, 1, 1, 16, 16},  {96, 1, 3, 1, 96, 16, 16},   {24, 96, 1, 1, 1, 16, 16},  {96, 24, 1, 1, 1, 16, 16},
    {96, 1, 3, 2, 96, 8, 8},    {48, 96, 1, 1, 1, 8, 8},     {192, 48, 1, 1, 1, 8, 8},   {192, 1, 3, 1, 192, 8, 16},
    {48, 192, 1, 1, 1, 8, 8},   {192, 48, 1, 1, 1, 8, 8},    {192, 1, 3, 1, 192, 8, 16}, {72, 192, 1, 1, 1, 8, 8},
    {72, 24, 1, 1, 1, 16, 16},  {72, 1, 3, 1, 72, 16, 16},   {48, 72, 1, 1, 1, 16, 16},  {48, 18, 1, 1, 1, 32, 32},
    {48, 1, 3, 1, 48, 32, 32},  {36, 48, 1, 1, 1, 32, 32},   {40, 36, 1, 1, 1, 32, 32},  {36, 1, 3, 1, 36, 32, 32},
    {24, 36, 1, 1, 1, 32, 32},  {24, 1, 3, 1, 24, 32, 32},   {24, 24, 1, 1, 1, 32, 32},  {1, 24, 1, 1, 1, 32, 32},
};

struct Op {
  xnn_operator_t op = nullptr;
  std::vector<uint8_t> in, out;  // bytes: floats or int8s
};

// kind: 0 every layer, 1 the 1x1 (pointwise) ones, 2 the 3x3 ones (depthwise and the stem).
template <typename T>
std::vector<Op> Build(bool int8, int kind) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<Op> ops;
  for (const Layer& l : kKeyPointLoc) {
    if ((kind == 1 && l.kernel != 1) || (kind == 2 && l.kernel == 1)) continue;
    const int pad = l.kernel / 2, in_c = l.in_per_group * l.groups, out_per_group = l.out / l.groups;
    const int in_h = l.out_h * l.stride, in_w = l.out_w * l.stride;
    const size_t weights = static_cast<size_t>(l.out) * l.in_per_group * l.kernel * l.kernel;
    Op o;
    o.in.assign(sizeof(T) * in_h * in_w * in_c + XNN_EXTRA_BYTES, 0);
    o.out.assign(sizeof(T) * l.out_h * l.out_w * l.out + XNN_EXTRA_BYTES, 0);
    for (size_t i = 0; i < o.in.size() / sizeof(T); ++i) reinterpret_cast<T*>(o.in.data())[i] = static_cast<T>(u(rng) * 50);
    xnn_status s;
    if (int8) {
      std::vector<int8_t> w(weights);
      for (auto& v : w) v = static_cast<int8_t>(u(rng) * 127);
      std::vector<int32_t> bias(l.out, 0);
      std::vector<float> scale(l.out, 0.01f);
      s = xnn_create_convolution2d_nhwc_qc8(pad, pad, pad, pad, l.kernel, l.kernel, l.stride, l.stride, 1, 1, l.groups,
                                            l.in_per_group, out_per_group, in_c, l.out, 0, 0.05f, scale.data(), w.data(),
                                            bias.data(), 0, 0.05f, 0, 127, 0, &o.op);
      if (s == xnn_status_success) {
        s = xnn_setup_convolution2d_nhwc_qc8(o.op, 1, in_h, in_w, reinterpret_cast<const int8_t*>(o.in.data()),
                                             reinterpret_cast<int8_t*>(o.out.data()), nullptr);
      }
    } else {
      std::vector<float> w(weights), bias(l.out, 0);
      for (auto& v : w) v = u(rng);
      s = xnn_create_convolution2d_nhwc_f32(pad, pad, pad, pad, l.kernel, l.kernel, l.stride, l.stride, 1, 1, l.groups,
                                            l.in_per_group, out_per_group, in_c, l.out, w.data(), bias.data(), 0,
                                            INFINITY, 0, &o.op);
      if (s == xnn_status_success) {
        s = xnn_setup_convolution2d_nhwc_f32(o.op, 1, in_h, in_w, reinterpret_cast<const float*>(o.in.data()),
                                             reinterpret_cast<float*>(o.out.data()), nullptr);
      }
    }
    if (s != xnn_status_success) return {};
    ops.push_back(std::move(o));
  }
  return ops;
}

void BM_KeyPointLocConvolutions(benchmark::State& state) {
  if (xnn_initialize(nullptr) != xnn_status_success) {
    state.SkipWithError("xnn_initialize failed");
    return;
  }
  const bool int8 = state.range(0) == 1;
  const int kind = static_cast<int>(state.range(1));
  std::vector<Op> ops = int8 ? Build<int8_t>(true, kind) : Build<float>(false, kind);
  if (ops.empty()) {
    state.SkipWithError("an XNNPACK operator could not be made");
    return;
  }
  for (auto _ : state) {
    for (Op& o : ops) xnn_run_operator(o.op, nullptr);
  }
  for (Op& o : ops) xnn_delete_operator(o.op);
  state.SetLabel(std::string(int8 ? "qc8 (int8)" : "f32") + (kind == 0 ? ", all 36" : kind == 1 ? ", the 1x1 ones" : ", the 3x3 ones"));
}
BENCHMARK(BM_KeyPointLocConvolutions)->ArgsProduct({{0, 1}, {0, 1, 2}})->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
