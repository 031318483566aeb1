// Model files are input too: the ONNX protobuf reader (core/inference/onnx_graph.h) and
// the XNNPACK network built from what it read (xnnpack_net.h), on untrusted bytes.
// A bad model is an error naming what is wrong, never a crash.
#include <cstdint>
#include <opencv2/core.hpp>
#include <string_view>

#include "core/inference/onnx_graph.h"
#include "core/inference/xnnpack_net.h"

using namespace vton::core::inference;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto graph = ParseOnnxGraph(std::string_view(reinterpret_cast<const char*>(data), size));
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
