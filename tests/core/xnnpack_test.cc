// The XNNPACK backend against OpenCV DNN on the same models: the shipped three, and the
// ones this run's smoke training exported (ctest sets their paths); its graph reader on
// broken files; its errors.
#include "core/inference/xnnpack_net.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/core.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "core/inference/onnx_graph.h"
#include "core/inference/onnx_model.h"
#include "core/inference/protobuf_wire.h"

namespace vton::core::inference {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

cv::Mat RandomBlob(int n, int c, int h, int w, int seed) {
  const int shape[] = {n, c, h, w};
  cv::Mat blob(4, shape, CV_32F);
  cv::RNG rng(seed);
  rng.fill(blob, cv::RNG::NORMAL, 0.0, 1.0);  // the normalized crops' range, about
  return blob;
}

struct Case {
  std::string path;
  int size;  // the input side it is run at
};

std::vector<Case> Models() {
  const std::string shipped = VTON_SOURCE_DIR "/assets/models/";
  std::vector<Case> cases = {{shipped + "keypointloc.onnx", 128}, {shipped + "detector.onnx", 144},
                             {shipped + "classifier.onnx", 96},
                             // another size than the file declares: compiled again for it
                             {shipped + "keypointloc.onnx", 160}, {shipped + "detector.onnx", 96}};
  for (const char* env : {"VTON_TEST_KEYPOINTLOC_ONNX", "VTON_TEST_DETECTOR_ONNX", "VTON_TEST_CLASSIFIER_ONNX"}) {
    if (!Env(env).empty()) {
      auto shape = ReadOnnxInputShape(Env(env));
      if (shape.ok() && shape->size() == 4 && (*shape)[2] > 0) cases.push_back({Env(env), static_cast<int>((*shape)[2])});
    }
  }
  return cases;
}

// The same answers as OpenCV DNN to float rounding (the sums run in another order), for
// batches of one and three, and a batch of one again after three (set up anew).
TEST(XnnpackBackend, AnswersAsOpenCvDnnDoes) {
  for (const Case& c : Models()) {
    SCOPED_TRACE(c.path + " at " + std::to_string(c.size));
    auto xnn = OnnxModel::Create({c.path, Backend::kXnnpack});
    ASSERT_TRUE(xnn.ok()) << xnn.status();
    auto ocv = OnnxModel::Create({c.path, Backend::kOpenCvDnn});
    ASSERT_TRUE(ocv.ok()) << ocv.status();
    for (int n : {1, 3, 1}) {
      const cv::Mat blob = RandomBlob(n, 3, c.size, c.size, 7 + n);
      auto a = (*xnn)->Run(blob);
      ASSERT_TRUE(a.ok()) << a.status();
      auto b = (*ocv)->Run(blob);
      ASSERT_TRUE(b.ok()) << b.status();
      ASSERT_EQ(a->dims, b->dims);
      for (int d = 0; d < a->dims; ++d) ASSERT_EQ(a->size[d], b->size[d]) << "dimension " << d;
      const double scale = std::max(1.0, cv::norm(*b, cv::NORM_INF));
      EXPECT_LT(cv::norm(*a, *b, cv::NORM_INF), 1e-4 * scale) << "batch " << n;
      EXPECT_GT(cv::norm(*b, cv::NORM_L1), 0.0);  // not a trivially equal zero output
    }
  }
}

cv::Mat Row(const cv::Mat& batch, int i) {
  std::vector<cv::Range> r(4, cv::Range::all());
  r[0] = cv::Range(i, i + 1);
  return batch(r).clone();
}

// The rows of a batch are answered independently: row 1 of a batch is the row alone.
TEST(XnnpackBackend, RowsOfABatchAreIndependent) {
  auto m = OnnxModel::Create({VTON_SOURCE_DIR "/assets/models/keypointloc.onnx", Backend::kXnnpack});
  ASSERT_TRUE(m.ok()) << m.status();
  const cv::Mat batch = RandomBlob(3, 3, 128, 128, 1);
  auto all = (*m)->RunRows({Row(batch, 0), Row(batch, 1), Row(batch, 2)});
  ASSERT_TRUE(all.ok()) << all.status();
  auto one = (*m)->RunRows({Row(batch, 1)});
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_LT(cv::norm((*all)[1], (*one)[0], cv::NORM_INF), 1e-5);
  EXPECT_GT(cv::norm((*all)[0], (*all)[1], cv::NORM_INF), 1e-3);  // different rows, different answers
}

// Minimal protobuf writing, for models the shipped ones cannot be.
std::string Varint(uint64_t v) {
  std::string s;
  while (v >= 0x80) {
    s.push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  s.push_back(static_cast<char>(v));
  return s;
}
std::string Field(int field, const std::string& bytes) { return Varint(uint64_t(field) << 3 | 2) + Varint(bytes.size()) + bytes; }
std::string IntField(int field, uint64_t v) { return Varint(uint64_t(field) << 3) + Varint(v); }

// A graph built node by node, for the operators' corner cases.
class GraphBuilder {
 public:
  static std::string Int(const std::string& name, int64_t v) {
    return Field(5, Field(1, name) + IntField(3, static_cast<uint64_t>(v)) + IntField(20, 2));
  }
  static std::string Ints(const std::string& name, const std::vector<int64_t>& v) {
    std::string a = Field(1, name);
    for (int64_t x : v) a += IntField(8, static_cast<uint64_t>(x));
    return Field(5, a + IntField(20, 7));
  }
  static std::string Str(const std::string& name, const std::string& v) {
    return Field(5, Field(1, name) + Field(4, v) + IntField(20, 3));
  }
  void Node(const std::string& op, const std::vector<std::string>& in, const std::vector<std::string>& out,
            const std::string& attributes = "", std::string name = "") {
    std::string n;
    for (const auto& x : in) n += Field(1, x);
    for (const auto& x : out) n += Field(2, x);
    if (name.empty()) name = op + "_" + std::to_string(++count_);
    nodes_ += Field(1, n + Field(3, name) + Field(4, op) + attributes);
  }
  void Floats(const std::string& name, const std::vector<int64_t>& dims, const std::vector<float>& v) {
    std::string t;
    for (int64_t d : dims) t += IntField(1, static_cast<uint64_t>(d));
    t += IntField(2, 1) + Field(4, std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
    inits_ += Field(5, t + Field(8, name));
  }
  void Int64s(const std::string& name, const std::vector<int64_t>& v) {
    std::string t = IntField(1, v.size()) + IntField(2, 7);
    for (int64_t x : v) t += IntField(7, static_cast<uint64_t>(x));
    inits_ += Field(5, t + Field(8, name));
  }
  // Writes the model (input "x" of `dims`, output "y", opset `opset`) and returns its path.
  std::string Write(const std::string& file, const std::vector<int64_t>& dims, int opset = 10) const {
    std::string shape;
    for (int64_t d : dims) shape += Field(1, IntField(1, static_cast<uint64_t>(d)));
    const std::string type = Field(1, IntField(1, 1) + Field(2, shape));
    const std::string graph =
        nodes_ + Field(2, "g") + inits_ + Field(11, Field(1, "x") + Field(2, type)) +
        Field(12, Field(1, "y") + Field(2, Field(1, IntField(1, 1) + Field(2, ""))));  // float, any shape (for OpenCV)
    const std::string path = testing::TempDir() + "/" + file;
    std::ofstream(path, std::ios::binary) << IntField(1, 7) + Field(8, IntField(2, static_cast<uint64_t>(opset))) +
                                                 Field(7, graph);
    return path;
  }

 private:
  std::string nodes_, inits_;
  int count_ = 0;
};

std::vector<float> Random(size_t n, int seed) {
  std::vector<float> v(n);
  cv::RNG rng(seed);
  for (float& x : v) x = static_cast<float>(rng.gaussian(1.0));
  return v;
}

// One Pad in front of two convolutions folds into both; the result is OpenCV DNN's.
TEST(XnnpackBackend, APadFeedingTwoConvolutionsFoldsIntoBoth) {
  GraphBuilder g;
  g.Node("Pad", {"x"}, {"p"}, GraphBuilder::Str("mode", "constant") + GraphBuilder::Ints("pads", {0, 0, 1, 2, 0, 0, 1, 0}));
  g.Floats("wa", {3, 2, 3, 3}, Random(54, 1));
  g.Floats("ba", {3}, {0.1f, -0.2f, 0.3f});
  g.Floats("wb", {2, 1, 3, 3}, Random(18, 2));  // depthwise
  g.Node("Conv", {"p", "wa", "ba"}, {"a"}, GraphBuilder::Ints("kernel_shape", {3, 3}));
  g.Node("Conv", {"p", "wb"}, {"b"}, GraphBuilder::Ints("kernel_shape", {3, 3}) + GraphBuilder::Int("group", 2));
  g.Node("Relu", {"b"}, {"br"});
  g.Node("Concat", {"a", "br"}, {"y"}, GraphBuilder::Int("axis", 1));
  const std::string path = g.Write("pad_two_convs.onnx", {1, 2, 6, 5});
  auto xnn = OnnxModel::Create({path, Backend::kXnnpack});
  ASSERT_TRUE(xnn.ok()) << xnn.status();
  auto ocv = OnnxModel::Create({path, Backend::kOpenCvDnn});
  ASSERT_TRUE(ocv.ok()) << ocv.status();
  const cv::Mat blob = RandomBlob(2, 2, 6, 5, 4);
  auto a = (*xnn)->Run(blob);
  auto b = (*ocv)->Run(blob);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  ASSERT_EQ(a->size[1], 5);
  ASSERT_EQ(a->size[2], 6);  // 6 + 1 + 1 - 2
  ASSERT_EQ(a->size[3], 5);  // 5 + 2 + 0 - 2
  EXPECT_LT(cv::norm(*a, *b, cv::NORM_INF), 1e-4);
}

// Resize: the coordinate modes whose pixels are floor(out / scale) run; others are refused.
TEST(XnnpackBackend, ResizeRunsTheModesItCanAndRefusesTheRest) {
  for (const auto& [mode, nearest, ok] : std::vector<std::tuple<std::string, std::string, bool>>{
           {"half_pixel", "round_prefer_floor", true}, {"pytorch_half_pixel", "round_prefer_ceil", true},
           {"asymmetric", "floor", true}, {"asymmetric", "round_prefer_floor", false},
           {"half_pixel", "floor", false}, {"align_corners", "round_prefer_floor", false}}) {
    SCOPED_TRACE(mode + " / " + nearest);
    GraphBuilder g;
    g.Floats("roi", {0}, {});
    g.Floats("scales", {4}, {1, 1, 3, 3});
    g.Node("Resize", {"x", "roi", "scales"}, {"y"},
           GraphBuilder::Str("mode", "nearest") + GraphBuilder::Str("coordinate_transformation_mode", mode) +
               GraphBuilder::Str("nearest_mode", nearest));
    auto m = OnnxModel::Create({g.Write("resize.onnx", {1, 2, 2, 3}, 11), Backend::kXnnpack});
    ASSERT_EQ(m.ok(), ok) << m.status();
    if (!ok) {
      EXPECT_NE(std::string(m.status().message()).find("'" + mode + "' with nearest mode '" + nearest + "'"),
                std::string::npos) << m.status();
      continue;
    }
    const cv::Mat blob = RandomBlob(1, 2, 2, 3, 9);
    auto out = (*m)->Run(blob);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_EQ(out->size[2], 6);
    ASSERT_EQ(out->size[3], 9);
    for (int c = 0; c < 2; ++c) {
      for (int y = 0; y < 6; ++y) {
        for (int x = 0; x < 9; ++x) {
          EXPECT_EQ(out->at<float>(std::vector<int>{0, c, y, x}.data()),
                    blob.at<float>(std::vector<int>{0, c, y / 3, x / 3}.data()));
        }
      }
    }
  }
}

// Slice counts a negative axis from the tensor's own rank: on N x C, -1 is C.
TEST(XnnpackBackend, SliceOfAFlattenedTensorCountsAxesFromItsRank) {
  GraphBuilder g;
  g.Int64s("starts", {1});
  g.Int64s("ends", {-1});
  g.Int64s("axes", {-1});
  g.Node("GlobalAveragePool", {"x"}, {"p"});
  g.Node("Flatten", {"p"}, {"f"}, GraphBuilder::Int("axis", 1));
  g.Node("Slice", {"f", "starts", "ends", "axes"}, {"y"});
  auto m = OnnxModel::Create({g.Write("slice.onnx", {1, 5, 1, 1}), Backend::kXnnpack});
  ASSERT_TRUE(m.ok()) << m.status();
  const cv::Mat blob = RandomBlob(2, 5, 1, 1, 3);
  auto out = (*m)->Run(blob);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->dims, 2);
  ASSERT_EQ(out->size[1], 3);  // channels 1, 2, 3 of 5
  for (int b = 0; b < 2; ++b) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(out->at<float>(b, c), blob.ptr<float>(b)[c + 1]);
  }
}

// A constant of one value per channel broadcasts as 1 x C x 1 x 1; a [C] constant on an
// N x C x H x W tensor would broadcast over W, which is refused.
TEST(XnnpackBackend, PerChannelConstantsBroadcastAsOnnxSays) {
  {
    GraphBuilder g;
    g.Floats("k", {1, 3, 1, 1}, {1, 2, 3});
    g.Node("Mul", {"x", "k"}, {"y"});
    auto m = OnnxModel::Create({g.Write("mul.onnx", {1, 3, 2, 2}), Backend::kXnnpack});
    ASSERT_TRUE(m.ok()) << m.status();
    const cv::Mat blob = RandomBlob(1, 3, 2, 2, 5);
    auto out = (*m)->Run(blob);
    ASSERT_TRUE(out.ok()) << out.status();
    for (int c = 0; c < 3; ++c) {
      for (int p = 0; p < 4; ++p) EXPECT_FLOAT_EQ(out->ptr<float>(0)[c * 4 + p], (c + 1) * blob.ptr<float>(0)[c * 4 + p]);
    }
  }
  GraphBuilder g;
  g.Floats("k", {3}, {1, 2, 3});
  g.Node("Mul", {"x", "k"}, {"y"});
  auto m = OnnxModel::Create({g.Write("mul_w.onnx", {1, 3, 2, 2}), Backend::kXnnpack});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(std::string(m.status().message()).find("one per channel"), std::string::npos) << m.status();
}

// Broken graphs that parse: errors naming the node, no crash.
TEST(XnnpackBackend, BrokenGraphsAreErrors) {
  {
    GraphBuilder g;  // a weight whose dims multiply past 2^31 (and would wrap 64 bits)
    g.Floats("w", {int64_t(1) << 31, int64_t(1) << 21, 64, 64}, {});
    g.Node("Conv", {"x", "w"}, {"y"});
    auto m = OnnxModel::Create({g.Write("huge.onnx", {1, 3, 8, 8}), Backend::kXnnpack});
    ASSERT_FALSE(m.ok());
    EXPECT_NE(std::string(m.status().message()).find("over 2^31 elements"), std::string::npos) << m.status();
  }
  {
    GraphBuilder g;  // a Relu without an output after a Conv
    g.Floats("w", {1, 3, 1, 1}, {1, 1, 1});
    g.Node("Conv", {"x", "w"}, {"y"});
    g.Node("Relu", {"y"}, {});
    auto m = OnnxModel::Create({g.Write("relu_no_output.onnx", {1, 3, 8, 8}), Backend::kXnnpack});
    ASSERT_FALSE(m.ok());
    EXPECT_NE(std::string(m.status().message()).find("has no output"), std::string::npos) << m.status();
  }
  {
    GraphBuilder g;  // an Add with one input
    g.Node("Add", {"x"}, {"y"});
    auto m = OnnxModel::Create({g.Write("add_one.onnx", {1, 3, 8, 8}), Backend::kXnnpack});
    ASSERT_FALSE(m.ok());
    EXPECT_NE(std::string(m.status().message()).find("needs two inputs"), std::string::npos) << m.status();
  }
  {
    GraphBuilder g;  // a Conv whose bias is computed, not a constant
    g.Floats("w", {3, 3, 1, 1}, Random(9, 1));
    g.Node("Relu", {"x"}, {"r"});
    g.Node("Conv", {"x", "w", "r"}, {"y"});
    auto m = OnnxModel::Create({g.Write("conv_bias.onnx", {1, 3, 8, 8}), Backend::kXnnpack});
    ASSERT_FALSE(m.ok());
    EXPECT_NE(std::string(m.status().message()).find("bias is not a constant"), std::string::npos) << m.status();
  }
}

TEST(XnnpackBackend, AnUnsupportedOperatorIsAnErrorNamingTheNode) {
  auto one_node = [](const std::string& op) {
    GraphBuilder g;
    g.Node(op, {"x"}, {"y"}, "", "the_node");
    return g.Write("softmax.onnx", {1, 3, 8, 8});
  };
  const std::string path = one_node("Softmax");
  auto m = OnnxModel::Create({path, Backend::kXnnpack});
  ASSERT_FALSE(m.ok());
  const std::string msg(m.status().message());
  EXPECT_NE(msg.find("softmax.onnx"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'the_node' (Softmax)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("--inference-backend opencv"), std::string::npos) << msg;
  // The same file with a supported operator compiles and runs.
  one_node("Relu");  // written to the same file
  auto relu = OnnxModel::Create({path, Backend::kXnnpack});
  ASSERT_TRUE(relu.ok()) << relu.status();
  cv::Mat blob = RandomBlob(2, 3, 8, 8, 3);
  auto out = (*relu)->Run(blob);
  ASSERT_TRUE(out.ok()) << out.status();
  cv::Mat expected = cv::max(blob, 0.0f);
  EXPECT_EQ(cv::norm(*out, expected, cv::NORM_INF), 0.0);
}

TEST(XnnpackBackend, BadInputIsAClearError) {
  auto m = OnnxModel::Create({VTON_SOURCE_DIR "/assets/models/classifier.onnx", Backend::kXnnpack});
  ASSERT_TRUE(m.ok()) << m.status();
  auto wrong = (*m)->Run(RandomBlob(1, 4, 96, 96, 1));  // four channels for a three-channel graph
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(std::string(wrong.status().message()).find("Conv"), std::string::npos) << wrong.status();
  auto backend = ParseBackend("tensorrt");
  ASSERT_FALSE(backend.ok());
  EXPECT_NE(std::string(backend.status().message()).find("'tensorrt'"), std::string::npos);
  EXPECT_EQ(*ParseBackend("opencv"), Backend::kOpenCvDnn);
}

// Damaged model files are errors, not crashes: a real one's graph cut short (inside the
// graph message, so the inner readers see the damage), and copies with a few bytes
// changed at random; what still parses is compiled and run.
TEST(OnnxGraph, DamagedFilesAreErrorsNotCrashes) {
  const std::string bytes = ReadFile(VTON_SOURCE_DIR "/assets/models/classifier.onnx");
  ASSERT_GT(bytes.size(), 1000u);
  auto whole = ParseOnnxGraph(bytes);
  ASSERT_TRUE(whole.ok()) << whole.status();
  EXPECT_EQ(whole->inputs, std::vector<std::string>{"image"});
  EXPECT_EQ(whole->outputs, std::vector<std::string>{"logits"});
  EXPECT_FALSE(whole->nodes.empty());
  for (const OnnxNode& n : whole->nodes) EXPECT_NE(n.op_type, "Constant");  // folded into initializers

  auto try_run = [](const std::string& damaged) {
    auto g = ParseOnnxGraph(damaged);
    if (!g.ok()) return false;
    auto net = XnnpackNet::Create(*g, 3, 96, 96, "damaged");
    if (net.ok()) (void)(*net)->Run(RandomBlob(1, 3, 96, 96, 1));
    return true;
  };
  // A graph message cut short and framed again with its new length: the inner readers
  // see a node, tensor or attribute that stops mid-field.
  auto graph = wire::FirstMessage(bytes, 7);
  ASSERT_TRUE(graph.ok() && *graph);
  const std::string graph_bytes(**graph);
  int parsed = 0, errors = 0;
  cv::RNG rng(5);
  for (int i = 0; i < 400; ++i) {
    std::string damaged;
    if (i % 2 == 0) {
      const int cut = rng.uniform(0, static_cast<int>(graph_bytes.size()));
      damaged = Field(7, graph_bytes.substr(0, static_cast<size_t>(cut)));
    } else {
      damaged = bytes;
      for (int k = 0; k < 3; ++k) {
        damaged[static_cast<size_t>(rng.uniform(0, static_cast<int>(bytes.size())))] = static_cast<char>(rng.uniform(0, 256));
      }
    }
    (try_run(damaged) ? parsed : errors)++;
  }
  EXPECT_GT(errors, 0);
  EXPECT_GT(parsed, 0);  // most bytes are weights: changed, still a graph
}

}  // namespace
}  // namespace vton::core::inference
