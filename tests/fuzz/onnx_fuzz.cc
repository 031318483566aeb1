// Model files are input too: the ONNX protobuf readers (core/inference/onnx_graph.h: the
// input shape and the graph) and the XNNPACK network built from what it read
// (xnnpack_net.h), on untrusted bytes.
// A bad model is an error naming what is wrong, never a crash.
#include <cstdint>
#include <opencv2/core.hpp>
#include <string_view>

#include "core/inference/onnx_graph.h"
#include "core/inference/xnnpack_net.h"

using namespace vton::core::inference;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  // The input shape's walker (what the networks' Create reads first): an error or a shape.
  (void)ParseOnnxInputShape(bytes);
  auto graph = ParseOnnxGraph(bytes);
  if (!graph.ok()) return 0;
  auto net = XnnpackNet::Create(*graph, 3, 16, 16, "fuzz.onnx");
  if (!net.ok()) return 0;
  // A network that compiled runs: one zero input of the size it was built for.
  const int dims[] = {1, 3, 16, 16};
  cv::Mat blob(4, dims, CV_32F, cv::Scalar(0));
  auto out = (*net)->Run(blob);
  (void)out;
  return 0;
}
