#include "core/inference/xnnpack_net.h"

#include <xnnpack.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <vector>

#include "absl/strings/str_cat.h"

namespace vton::core::inference {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

struct Shape {
  int h = 0, w = 0, c = 0;
  int rank = 4;  // ONNX's: 4 (N x C x H x W), or 2 (N x C, after Flatten or Gemm; h = w = 1)
  size_t floats() const { return static_cast<size_t>(h) * w * c; }
};

enum class StepKind { kConv, kAdd, kClamp, kResizeNearest, kSlice, kConcat, kBinary, kUnary, kGlobalAveragePool, kGemm };
enum class Elementwise { kAdd, kSub, kMul, kSigmoid, kLog };

// One operation of the compiled graph, on NHWC values.
struct Step {
  Step(StepKind k, std::string n) : kind(k), node(std::move(n)) {}
  StepKind kind;
  std::string node;          // the ONNX node, for errors
  xnn_operator_t op = nullptr;
  std::vector<int> inputs;   // value ids
  int output = -1;
  int scale_h = 1, scale_w = 1;  // kResizeNearest
  int h0 = 0, w0 = 0, c0 = 0;    // kSlice: where the output starts in the input
  Elementwise fn = Elementwise::kAdd;  // kBinary, kUnary
  // kBinary: a constant operand in place of inputs[k] when inputs[k] < 0 (one value, or
  // one per channel); kGemm: weights (M x K, row-major) and bias (M).
  std::vector<float> constant[2];
  float alpha = 1, beta = 1;     // kGemm
};

struct Value {
  Shape shape;
  int slot = -1;      // the buffer it lives in
  int alias_of = -1;  // or the value whose buffer it is
};

absl::Status XnnError(const std::string& label, const std::string& node, const char* what, xnn_status s) {
  return absl::InternalError(absl::StrCat("model '", label, "': XNNPACK ", what, " for node '", node,
                                          "' failed (xnn_status ", static_cast<int>(s), ")"));
}

// dst (cols x rows) = the transpose of src (rows x cols), both row-major, in tiles that
// stay in L1: column by column over the whole matrix, a KeyPointLoc row's 41 x 1024 output
// puts every store 4 KiB from the last, and that one loop was 39 % of its forward.
void Transpose(const float* src, size_t rows, size_t cols, float* dst) {
  if (rows <= 4) {  // an image's 3 planes: read each plane in order, write whole pixels
    for (size_t c = 0; c < cols; ++c) {
      for (size_t r = 0; r < rows; ++r) dst[c * rows + r] = src[r * cols + c];
    }
    return;
  }
  constexpr size_t kTile = 16;
  for (size_t r0 = 0; r0 < rows; r0 += kTile) {
    const size_t r1 = std::min(rows, r0 + kTile);
    for (size_t c0 = 0; c0 < cols; c0 += kTile) {
      const size_t c1 = std::min(cols, c0 + kTile);
      for (size_t c = c0; c < c1; ++c) {
        for (size_t r = r0; r < r1; ++r) dst[c * rows + r] = src[r * cols + c];
      }
    }
  }
}

absl::Status InitializeXnnpack() {
  static xnn_status status = xnn_status_uninitialized;
  static std::once_flag once;
  std::call_once(once, [] { status = xnn_initialize(nullptr); });
  if (status != xnn_status_success) {
    return absl::FailedPreconditionError(absl::StrCat(
        "XNNPACK cannot run on this CPU (xnn_initialize: xnn_status ", static_cast<int>(status), ")"));
  }
  return absl::OkStatus();
}

}  // namespace

struct XnnpackNet::Impl {
  std::string label;
  std::vector<Value> values;
  std::vector<Step> steps;
  int input = -1, output = -1;
  std::vector<size_t> slot_floats;          // per batch row
  std::vector<std::vector<float>> buffers;  // per slot, sized for `setup_batch` rows
  int setup_batch = 0;

  ~Impl() {
    for (Step& s : steps) {
      if (s.op) xnn_delete_operator(s.op);
    }
  }

  float* Data(int value) { return buffers[values[value].slot].data(); }
  const Shape& InputShape() const { return values[input].shape; }

  absl::Status Setup(int n);
  absl::Status RunStep(const Step& s, int n);
};

namespace {

// Compiles the ONNX nodes into steps. Separate from Impl's methods to keep the graph walk
// in one place.
class Compiler {
 public:
  Compiler(const OnnxGraph& g, XnnpackNet::Impl& net, Shape input) : g_(g), net_(net), input_(input) {}

  absl::Status Compile() {
    if (g_.inputs.size() != 1 || g_.outputs.empty() || g_.inputs[0].empty()) {
      return Error(absl::StrCat("has ", g_.inputs.size(), " inputs and ", g_.outputs.size(),
                                " outputs (one input and at least one output are needed)"));
    }
    for (size_t i = 0; i < g_.nodes.size(); ++i) {
      for (const std::string& in : g_.nodes[i].inputs) consumers_[in].push_back(i);
    }
    net_.input = AddValue(g_.inputs[0], input_);
    for (size_t i = 0; i < g_.nodes.size(); ++i) {
      if (fused_.count(i)) continue;
      if (absl::Status s = CompileNode(i); !s.ok()) return s;
      if (bad_shape_) return NodeError(g_.nodes[i], "its output is empty or has over 2^28 floats per batch row");
    }
    auto out = ids_.find(g_.outputs[0]);
    if (out == ids_.end()) return Error(absl::StrCat("output '", g_.outputs[0], "' is computed by no supported node"));
    net_.output = out->second;
    AssignSlots();
    return absl::OkStatus();
  }

 private:
  absl::Status Error(const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat("model '", net_.label, "' ", what));
  }
  absl::Status NodeError(const OnnxNode& n, const std::string& what) const {
    return Error(absl::StrCat("node '", n.name, "' (", n.op_type, "): ", what));
  }

  // The value `name` of `shape`; with `alias_of`, a new name and shape for that value's
  // memory (Flatten).
  int AddValue(const std::string& name, Shape shape, int alias_of = -1) {
    // 1 GiB for one row is no network of ours; an empty tensor is none at all.
    bad_shape_ |= shape.h < 1 || shape.w < 1 || shape.c < 1 || shape.h > (1 << 20) || shape.w > (1 << 20) ||
                  shape.floats() > (size_t(1) << 28);
    net_.values.push_back({shape, -1, alias_of});
    ids_[name] = static_cast<int>(net_.values.size()) - 1;
    return ids_[name];
  }

  // Appends the step with its output, the value `name` of `shape`.
  absl::Status Emit(Step s, const std::string& name, Shape shape) {
    s.output = AddValue(name, shape);
    net_.steps.push_back(std::move(s));
    return absl::OkStatus();
  }

  absl::StatusOr<int> Input(const OnnxNode& n, size_t k) const {
    if (k >= n.inputs.size()) return NodeError(n, absl::StrCat("has no input ", k));
    auto it = ids_.find(n.inputs[k]);
    if (it == ids_.end()) {
      return NodeError(n, absl::StrCat("input '", n.inputs[k], "' is no tensor this backend computes (a weight or an unsupported producer)"));
    }
    return it->second;
  }

  const OnnxTensor* Initializer(const OnnxNode& n, size_t k) const {
    if (k >= n.inputs.size() || n.inputs[k].empty()) return nullptr;
    auto it = g_.initializers.find(n.inputs[k]);
    return it == g_.initializers.end() ? nullptr : &it->second;
  }

  bool IsGraphOutput(const std::string& name) const {
    return std::find(g_.outputs.begin(), g_.outputs.end(), name) != g_.outputs.end();
  }

  // The node index of a Relu that alone consumes `name` (so it can be fused), or -1.
  int FusableRelu(const std::string& name) const {
    auto it = consumers_.find(name);
    if (it == consumers_.end() || it->second.size() != 1 || IsGraphOutput(name)) return -1;
    const size_t c = it->second[0];
    return g_.nodes[c].op_type == "Relu" && g_.nodes[c].outputs.size() == 1 && !g_.nodes[c].outputs[0].empty()
               ? static_cast<int>(c)
               : -1;
  }

  // The OpenCV-only rewrite of the shipped files (training/vton_train/fast_depthwise.py)
  // pads a narrow map with extra zero columns on the right and slices their outputs off
  // after the convolution (and its Relu). A Slice that alone consumes `name` and only
  // drops columns on the right: the node and how many columns it drops, else -1. Those
  // columns are then never computed: a stride-1 convolution with that much less right
  // padding gives exactly the columns the Slice keeps.
  int RightColumnSlice(const std::string& name, int width, int* dropped) const {
    auto it = consumers_.find(name);
    if (it == consumers_.end() || it->second.size() != 1 || IsGraphOutput(name)) return -1;
    const size_t c = it->second[0];
    const OnnxNode& sl = g_.nodes[c];
    if (sl.op_type != "Slice" || sl.inputs.size() < 4 || sl.inputs.size() > 5 || sl.outputs.size() != 1 ||
        sl.outputs[0].empty()) {
      return -1;
    }
    const OnnxTensor *starts = Initializer(sl, 1), *ends = Initializer(sl, 2), *axes = Initializer(sl, 3);
    const OnnxTensor* steps = sl.inputs.size() == 5 ? Initializer(sl, 4) : nullptr;
    if (!starts || !ends || !axes || starts->int64s.size() != 1 || ends->int64s.size() != 1 ||
        axes->int64s.size() != 1 || (axes->int64s[0] != 3 && axes->int64s[0] != -1) || starts->int64s[0] != 0 ||
        (sl.inputs.size() == 5 && (!steps || steps->int64s.size() != 1 || steps->int64s[0] != 1))) {
      return -1;
    }
    int64_t end = ends->int64s[0];
    if (end < 0) end += width;
    if (end < 1 || end >= width) return -1;
    *dropped = width - static_cast<int>(end);
    return static_cast<int>(c);
  }

  // The name the step's result takes and its clamp: after a fused Relu, the Relu's output.
  std::string FuseRelu(const OnnxNode& n, float* out_min) {
    *out_min = -kInf;
    const int relu = FusableRelu(n.outputs[0]);
    if (relu < 0) return n.outputs[0];
    fused_.insert(relu);
    *out_min = 0.0f;
    return g_.nodes[relu].outputs[0];
  }

  absl::Status CompileNode(size_t index) {
    const OnnxNode& n = g_.nodes[index];
    if (n.outputs.empty() || n.outputs[0].empty()) return NodeError(n, "has no output");
    const std::string& op = n.op_type;
    if (op == "Pad") return CompilePad(n);
    if (op == "Conv") return CompileConv(n);
    if (op == "Add") return CompileAdd(n);
    if (op == "Relu") return CompileRelu(n);
    if (op == "Resize" || op == "Upsample") return CompileResize(n);
    if (op == "Slice") return CompileSlice(n);
    if (op == "Concat") return CompileConcat(n);
    if (op == "Sub" || op == "Mul") return CompileBinary(n);
    if (op == "Sigmoid" || op == "Log") return CompileUnary(n);
    if (op == "GlobalAveragePool") return CompileGlobalAveragePool(n);
    if (op == "Flatten") return CompileFlatten(n);
    if (op == "Gemm") return CompileGemm(n);
    return NodeError(n, "this operator is not supported by the XNNPACK backend (supported: Conv, Relu, Add, Sub, "
                        "Mul, Sigmoid, Log, Pad, Resize nearest, Slice, Concat, GlobalAveragePool, Flatten, Gemm); "
                        "run this model with OpenCV DNN (--inference-backend opencv)");
  }

  // A zero Pad on H and W in front of convolutions becomes their implicit padding.
  absl::Status CompilePad(const OnnxNode& n) {
    if (n.String("mode", "constant") != "constant") return NodeError(n, absl::StrCat("mode '", n.String("mode", ""), "' (only constant)"));
    std::vector<int64_t> pads = n.Ints("pads");
    float value = 0;
    if (const OnnxAttribute* a = n.Find("value")) value = a->f;
    // opset >= 11: pads and the value are inputs, and must be constants; opset 18's axes
    // are not read.
    for (size_t k = 1; k < n.inputs.size(); ++k) {
      if (n.inputs[k].empty()) continue;
      const OnnxTensor* t = Initializer(n, k);
      if (!t || k > 2) return NodeError(n, absl::StrCat("input ", k, " ('", n.inputs[k], "') must be a constant pads or value"));
      if (k == 1) pads = t->int64s;
      if (k == 2) value = t->floats.empty() ? 0.0f : t->floats[0];
    }
    if (pads.size() != 8 || pads[0] || pads[1] || pads[4] || pads[5] || value != 0.0f ||
        *std::min_element(pads.begin(), pads.end()) < 0 || *std::max_element(pads.begin(), pads.end()) > 64) {
      return NodeError(n, "only a non-negative zero padding of H and W is supported");
    }
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    auto users = consumers_.find(n.outputs[0]);
    if (users == consumers_.end() || IsGraphOutput(n.outputs[0])) return NodeError(n, "its output is not used by a Conv");
    for (size_t c : users->second) {
      if (g_.nodes[c].op_type != "Conv") return NodeError(n, "its output feeds a node that is not a Conv");
    }
    pads_[n.outputs[0]] = {n.inputs[0], {pads[2], pads[3], pads[6], pads[7]}};
    return absl::OkStatus();
  }

  absl::Status CompileConv(const OnnxNode& n) {
    // The input, through the Pad node folded into it (a Pad only ever feeds convolutions,
    // so there is at most one).
    std::string source = n.inputs.empty() ? std::string() : n.inputs[0];
    int64_t pad_t = 0, pad_l = 0, pad_b = 0, pad_r = 0;
    if (auto p = pads_.find(source); p != pads_.end()) {
      pad_t = p->second.tlbr[0], pad_l = p->second.tlbr[1], pad_b = p->second.tlbr[2], pad_r = p->second.tlbr[3];
      source = p->second.source;
    }
    auto in_it = ids_.find(source);
    if (in_it == ids_.end()) return NodeError(n, absl::StrCat("input '", source, "' is not computed by a supported node"));
    const int in = in_it->second;
    const Shape is = net_.values[in].shape;
    const OnnxTensor* w = Initializer(n, 1);
    const OnnxTensor* b = Initializer(n, 2);
    if (!w || w->data_type != 1 || w->dims.size() != 4) return NodeError(n, "its weight is not a constant 4-d float tensor");
    if (n.inputs.size() > 2 && !n.inputs[2].empty() && !b) return NodeError(n, "its bias is not a constant");
    const int64_t out_c = w->dims[0], group_in = w->dims[1], kh = w->dims[2], kw = w->dims[3];
    const int64_t groups = n.Int("group", 1);
    if (groups < 1 || groups > is.c || group_in < 1 || group_in * groups != is.c || out_c < 1 || out_c % groups ||
        static_cast<int64_t>(w->floats.size()) != w->size()) {
      return NodeError(n, absl::StrCat("weight ", out_c, " x ", group_in, " x ", kh, " x ", kw, " with group ", groups,
                                       " does not fit an input of ", is.c, " channels"));
    }
    if (b && (b->data_type != 1 || b->size() != out_c)) return NodeError(n, "its bias does not have one value per output channel");
    if (n.String("auto_pad", "NOTSET") != "NOTSET") return NodeError(n, "auto_pad is not supported");
    std::vector<int64_t> strides = n.Ints("strides"), dilations = n.Ints("dilations"), pads = n.Ints("pads");
    if (strides.empty()) strides = {1, 1};
    if (dilations.empty()) dilations = {1, 1};
    if (pads.empty()) pads = {0, 0, 0, 0};
    if (strides.size() != 2 || dilations.size() != 2 || pads.size() != 4) return NodeError(n, "only 2-d convolutions are supported");
    for (int64_t v : {strides[0], strides[1], dilations[0], dilations[1], kh, kw}) {
      if (v < 1 || v > 64) return NodeError(n, absl::StrCat("a stride, dilation or kernel side of ", v, " (1 to 64)"));
    }
    for (int64_t v : pads) {
      if (v < 0 || v > 64) return NodeError(n, absl::StrCat("a padding of ", v, " (0 to 64)"));
    }
    pad_t += pads[0], pad_l += pads[1], pad_b += pads[2], pad_r += pads[3];
    Shape os;
    os.c = static_cast<int>(out_c);
    os.h = static_cast<int>((is.h + pad_t + pad_b - dilations[0] * (kh - 1) - 1) / strides[0] + 1);
    os.w = static_cast<int>((is.w + pad_l + pad_r - dilations[1] * (kw - 1) - 1) / strides[1] + 1);
    if (os.h < 1 || os.w < 1) return NodeError(n, absl::StrCat("its output would be ", os.h, " x ", os.w));

    // ONNX's O x I x KH x KW weights to XNNPACK's [groups][O/groups][KH][KW][I/groups].
    std::vector<float> kernel(w->floats.size());
    for (int64_t o = 0; o < out_c; ++o) {
      for (int64_t i = 0; i < group_in; ++i) {
        for (int64_t y = 0; y < kh; ++y) {
          for (int64_t x = 0; x < kw; ++x) {
            kernel[((o * kh + y) * kw + x) * group_in + i] = w->floats[((o * group_in + i) * kh + y) * kw + x];
          }
        }
      }
    }
    float out_min;
    std::string out_name = FuseRelu(n, &out_min);
    int dropped = 0;
    if (const int slice = strides[1] == 1 ? RightColumnSlice(out_name, os.w, &dropped) : -1;
        slice >= 0 && dropped <= pad_r) {
      fused_.insert(slice);
      out_name = g_.nodes[slice].outputs[0];
      pad_r -= dropped;
      os.w -= dropped;
    }
    Step s(StepKind::kConv, n.name);
    const xnn_status st = xnn_create_convolution2d_nhwc_f32(
        static_cast<uint32_t>(pad_t), static_cast<uint32_t>(pad_r), static_cast<uint32_t>(pad_b),
        static_cast<uint32_t>(pad_l), static_cast<uint32_t>(kh), static_cast<uint32_t>(kw),
        static_cast<uint32_t>(strides[0]), static_cast<uint32_t>(strides[1]), static_cast<uint32_t>(dilations[0]),
        static_cast<uint32_t>(dilations[1]), static_cast<uint32_t>(groups), static_cast<size_t>(group_in),
        static_cast<size_t>(out_c / groups), static_cast<size_t>(is.c), static_cast<size_t>(out_c), kernel.data(),
        b ? b->floats.data() : nullptr, out_min, kInf, 0, &s.op);
    if (st != xnn_status_success) return XnnError(net_.label, n.name, "convolution", st);
    s.inputs = {in};
    return Emit(std::move(s), out_name, os);
  }

  absl::Status CompileAdd(const OnnxNode& n) {
    // Two computed values of one shape (a residual): XNNPACK's add, with a Relu fused;
    // anything else is an elementwise step (a constant operand), or its error.
    if (n.inputs.size() != 2) return NodeError(n, "needs two inputs");
    auto ia = ids_.find(n.inputs[0]), ib = ids_.find(n.inputs[1]);
    if (ia == ids_.end() || ib == ids_.end()) return CompileBinary(n);
    const Shape sa = net_.values[ia->second].shape, sb = net_.values[ib->second].shape;
    if (sa.h != sb.h || sa.w != sb.w || sa.c != sb.c) return CompileBinary(n);
    float out_min;
    const std::string out_name = FuseRelu(n, &out_min);
    Step s(StepKind::kAdd, n.name);
    if (xnn_status st = xnn_create_add_nd_f32(out_min, kInf, 0, &s.op); st != xnn_status_success) {
      return XnnError(net_.label, n.name, "add", st);
    }
    s.inputs = {ia->second, ib->second};
    return Emit(std::move(s), out_name, sa);
  }

  absl::Status CompileRelu(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    const Shape sh = net_.values[*in].shape;
    Step s(StepKind::kClamp, n.name);
    const size_t c = static_cast<size_t>(sh.c);
    if (xnn_status st = xnn_create_clamp_nc_f32(c, c, c, 0.0f, kInf, 0, &s.op); st != xnn_status_success) {
      return XnnError(net_.label, n.name, "clamp", st);
    }
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], sh);
  }

  absl::Status CompileResize(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    if (n.String("mode", "nearest") != "nearest") return NodeError(n, absl::StrCat("mode '", n.String("mode", ""), "' (only nearest)"));
    // Opset 10: (X, scales); opset 11+: (X, roi, scales[, sizes]).
    const OnnxTensor* scales = Initializer(n, n.inputs.size() >= 3 ? 2 : 1);
    if (!scales || scales->floats.size() != 4 || scales->floats[0] != 1.0f || scales->floats[1] != 1.0f) {
      return NodeError(n, "only constant scales of 1 on N and C are supported");
    }
    const float sh = scales->floats[2], sw = scales->floats[3];
    if (!(sh >= 1 && sw >= 1 && sh <= 64 && sw <= 64) || sh != static_cast<int>(sh) || sw != static_cast<int>(sw)) {
      return NodeError(n, absl::StrCat("scales ", sh, " x ", sw, " (only whole numbers from 1 to 64 are supported)"));
    }
    // With whole scales s, these modes pick input pixel floor(out / s): opset 10's Resize
    // and Upsample (x / s, floor); half_pixel and pytorch_half_pixel with either
    // round_prefer mode ((x + 0.5) / s - 0.5 lies within 0.5 of floor(x / s)); asymmetric
    // with floor. Others pick other pixels, so they are refused.
    if (n.op_type == "Resize" && n.inputs.size() >= 3) {
      const std::string mode = n.String("coordinate_transformation_mode", "half_pixel");
      const std::string nearest = n.String("nearest_mode", "round_prefer_floor");
      const bool half = mode == "half_pixel" || mode == "pytorch_half_pixel";
      const bool rounds = nearest == "round_prefer_floor" || nearest == "round_prefer_ceil";
      if (!(half && rounds) && !(mode == "asymmetric" && nearest == "floor")) {
        return NodeError(n, absl::StrCat("coordinate mode '", mode, "' with nearest mode '", nearest,
                                         "' (supported: half_pixel or pytorch_half_pixel with round_prefer_floor or "
                                         "round_prefer_ceil; asymmetric with floor)"));
      }
    }
    Step s(StepKind::kResizeNearest, n.name);
    s.scale_h = static_cast<int>(sh), s.scale_w = static_cast<int>(sw);
    Shape os = net_.values[*in].shape;
    if (os.rank != 4) return NodeError(n, "only 4-d tensors are resized");
    os.h *= s.scale_h, os.w *= s.scale_w;  // at most 2^14 x 64 each (Create's and AddValue's bounds)
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], os);
  }

  absl::Status CompileSlice(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    const OnnxTensor *starts = Initializer(n, 1), *ends = Initializer(n, 2), *axes = Initializer(n, 3),
                     *steps = Initializer(n, 4);
    const bool named_but_not_constant = (n.inputs.size() > 3 && !n.inputs[3].empty() && !axes) ||
                                        (n.inputs.size() > 4 && !n.inputs[4].empty() && !steps);
    if (!starts || !ends || starts->int64s.size() != ends->int64s.size() || starts->int64s.empty() ||
        named_but_not_constant) {
      return NodeError(n, "only constant starts and ends (opset >= 10) are supported");
    }
    const Shape is = net_.values[*in].shape;
    int64_t begin[4] = {0, 0, 0, 0};
    int64_t end[4] = {std::numeric_limits<int64_t>::max(), is.c, is.h, is.w};
    const int64_t dim[4] = {std::numeric_limits<int64_t>::max(), is.c, is.h, is.w};
    for (size_t k = 0; k < starts->int64s.size(); ++k) {
      if (axes && k >= axes->int64s.size()) return NodeError(n, "it has fewer axes than starts");
      int64_t axis = axes ? axes->int64s[k] : static_cast<int64_t>(k);
      if (axis < 0) axis += is.rank;
      if (axis < 1 || axis >= is.rank) return NodeError(n, "only slices of C, H and W are supported");
      if (steps && k < steps->int64s.size() && steps->int64s[k] != 1) return NodeError(n, "only step 1 is supported");
      auto clamp = [&](int64_t v) {
        if (v < 0) v += dim[axis];
        return std::clamp<int64_t>(v, 0, dim[axis]);
      };
      begin[axis] = clamp(starts->int64s[k]);
      end[axis] = clamp(ends->int64s[k]);
    }
    Shape os{static_cast<int>(end[2] - begin[2]), static_cast<int>(end[3] - begin[3]), static_cast<int>(end[1] - begin[1]),
             is.rank};
    if (os.h < 1 || os.w < 1 || os.c < 1) return NodeError(n, "the slice is empty");
    Step s(StepKind::kSlice, n.name);
    s.c0 = static_cast<int>(begin[1]), s.h0 = static_cast<int>(begin[2]), s.w0 = static_cast<int>(begin[3]);
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], os);
  }

  // Add, Sub or Mul of two computed values of one shape, or of a value and a constant that
  // is one number or one per channel (the tail of the side classifier).
  absl::Status CompileBinary(const OnnxNode& n) {
    if (n.inputs.size() != 2) return NodeError(n, "needs two inputs");
    Step s(StepKind::kBinary, n.name);
    s.fn = n.op_type == "Add" ? Elementwise::kAdd : n.op_type == "Sub" ? Elementwise::kSub : Elementwise::kMul;
    Shape shape;
    bool have_shape = false;
    for (size_t k = 0; k < 2; ++k) {
      auto it = ids_.find(n.inputs[k]);
      if (it == ids_.end()) continue;
      const Shape vs = net_.values[it->second].shape;
      if (have_shape && (vs.h != shape.h || vs.w != shape.w || vs.c != shape.c)) {
        return NodeError(n, "its inputs differ in shape (only equal shapes or a constant operand are supported)");
      }
      shape = vs, have_shape = true;
    }
    if (!have_shape) return NodeError(n, "both inputs are constants (fold them before export)");
    for (size_t k = 0; k < 2; ++k) {
      auto it = ids_.find(n.inputs[k]);
      if (it != ids_.end()) {
        s.inputs.push_back(it->second);
        continue;
      }
      const OnnxTensor* t = Initializer(n, k);
      if (!t || t->data_type != 1) return NodeError(n, absl::StrCat("input '", n.inputs[k], "' is neither computed nor a float constant"));
      // ONNX broadcasting: the constant's dims right-aligned against the value's N x C
      // [x H x W]; one value, or one per channel (1 x C [x 1 x 1]).
      std::vector<int64_t> dims(static_cast<size_t>(std::max<int>(0, shape.rank - static_cast<int>(t->dims.size()))), 1);
      dims.insert(dims.end(), t->dims.begin(), t->dims.end());
      // (More dims than the value's would make the output larger: neither.)
      bool scalar = static_cast<int>(dims.size()) == shape.rank, per_channel = scalar;
      for (size_t d = 0; d < dims.size(); ++d) {
        scalar = scalar && dims[d] == 1;
        per_channel = per_channel && (d == 1 ? dims[d] == shape.c : dims[d] == 1);
      }
      if (!scalar && !per_channel) {
        return NodeError(n, absl::StrCat("constant '", n.inputs[k], "' of ", t->size(), " values (only one, or one per channel)"));
      }
      s.inputs.push_back(-1);
      s.constant[k] = t->floats;
    }
    return Emit(std::move(s), n.outputs[0], shape);
  }

  absl::Status CompileUnary(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    Step s(StepKind::kUnary, n.name);
    s.fn = n.op_type == "Sigmoid" ? Elementwise::kSigmoid : Elementwise::kLog;
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], net_.values[*in].shape);
  }

  absl::Status CompileGlobalAveragePool(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    Step s(StepKind::kGlobalAveragePool, n.name);
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], {1, 1, net_.values[*in].shape.c});
  }

  // N x C x 1 x 1 to N x C: the same NHWC memory, so only a new name for the value.
  absl::Status CompileFlatten(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    const Shape sh = net_.values[*in].shape;
    if (n.Int("axis", 1) != 1 || sh.h != 1 || sh.w != 1) return NodeError(n, "only axis 1 of an N x C x 1 x 1 tensor is supported");
    Shape flat = sh;
    flat.rank = 2;
    AddValue(n.outputs[0], flat, *in);
    return absl::OkStatus();
  }

  absl::Status CompileGemm(const OnnxNode& n) {
    auto in = Input(n, 0);
    if (!in.ok()) return in.status();
    const Shape sh = net_.values[*in].shape;
    const OnnxTensor* b = Initializer(n, 1);
    const OnnxTensor* c = Initializer(n, 2);
    if (sh.h != 1 || sh.w != 1 || n.Int("transA", 0) != 0) return NodeError(n, "only an N x K input (not transposed) is supported");
    if (!b || b->data_type != 1 || b->dims.size() != 2) return NodeError(n, "its B is not a constant float matrix");
    const bool trans_b = n.Int("transB", 0) != 0;
    const int64_t k = trans_b ? b->dims[1] : b->dims[0], m = trans_b ? b->dims[0] : b->dims[1];
    if (k != sh.c) return NodeError(n, absl::StrCat("B is ", b->dims[0], " x ", b->dims[1], " for an input of ", sh.c));
    if (c && (c->data_type != 1 || (c->size() != m && c->size() != 1))) return NodeError(n, "its C is not one value or one per output");
    Step s(StepKind::kGemm, n.name);
    s.constant[0].resize(static_cast<size_t>(m * k));
    for (int64_t i = 0; i < m; ++i) {
      for (int64_t j = 0; j < k; ++j) s.constant[0][i * k + j] = trans_b ? b->floats[i * k + j] : b->floats[j * m + i];
    }
    s.constant[1].assign(static_cast<size_t>(m), 0.0f);
    for (int64_t i = 0; c && i < m; ++i) s.constant[1][i] = c->floats[c->size() == 1 ? 0 : i];
    const OnnxAttribute* alpha = n.Find("alpha");
    const OnnxAttribute* beta = n.Find("beta");
    s.alpha = alpha ? alpha->f : 1.0f;
    s.beta = beta ? beta->f : 1.0f;
    s.inputs = {*in};
    return Emit(std::move(s), n.outputs[0], {1, 1, static_cast<int>(m), 2});
  }

  absl::Status CompileConcat(const OnnxNode& n) {
    int64_t axis = n.Int("axis", 1);
    if (n.inputs.empty()) return NodeError(n, "has no inputs");
    auto first = Input(n, 0);
    if (!first.ok()) return first.status();
    if (axis < 0) axis += net_.values[*first].shape.rank;
    if (axis != 1) return NodeError(n, absl::StrCat("axis ", n.Int("axis", 1), " (only channels, 1)"));
    Step s(StepKind::kConcat, n.name);
    Shape os;
    for (size_t k = 0; k < n.inputs.size(); ++k) {
      auto in = Input(n, k);
      if (!in.ok()) return in.status();
      const Shape is = net_.values[*in].shape;
      if (k == 0) os = {is.h, is.w, 0, is.rank};
      if (is.h != os.h || is.w != os.w || is.rank != os.rank) return NodeError(n, "its inputs differ in rank, H or W");
      os.c += is.c;
      s.inputs.push_back(*in);
    }
    return Emit(std::move(s), n.outputs[0], os);
  }

  // Buffers by liveness: a value's buffer is free again after its last reader ran, so the
  // working set stays in cache. No step writes into a buffer it reads.
  void AssignSlots() {
    const int nv = static_cast<int>(net_.values.size());
    auto root = [&](int v) {
      while (net_.values[v].alias_of >= 0) v = net_.values[v].alias_of;
      return v;
    };
    std::vector<int> last_use(nv, -1);
    for (size_t i = 0; i < net_.steps.size(); ++i) {
      for (int v : net_.steps[i].inputs) {
        if (v >= 0) last_use[root(v)] = static_cast<int>(i);
      }
    }
    last_use[root(net_.output)] = std::numeric_limits<int>::max();
    std::vector<bool> busy;
    auto take = [&](int v) {
      const size_t need = net_.values[v].shape.floats();
      int best = -1;
      for (size_t k = 0; k < busy.size(); ++k) {
        if (busy[k]) continue;
        // the smallest free buffer that fits, else the largest free one (grown)
        if (best < 0) best = static_cast<int>(k);
        const bool fits = net_.slot_floats[k] >= need, best_fits = net_.slot_floats[best] >= need;
        if ((fits && (!best_fits || net_.slot_floats[k] < net_.slot_floats[best])) ||
            (!fits && !best_fits && net_.slot_floats[k] > net_.slot_floats[best])) {
          best = static_cast<int>(k);
        }
      }
      if (best < 0) {
        busy.push_back(false);
        net_.slot_floats.push_back(0);
        best = static_cast<int>(busy.size()) - 1;
      }
      busy[best] = true;
      net_.slot_floats[best] = std::max(net_.slot_floats[best], need);
      net_.values[v].slot = best;
    };
    take(net_.input);
    for (size_t i = 0; i < net_.steps.size(); ++i) {
      take(net_.steps[i].output);
      for (int v : net_.steps[i].inputs) {
        if (v >= 0 && last_use[root(v)] == static_cast<int>(i)) busy[net_.values[root(v)].slot] = false;
      }
    }
    for (Value& v : net_.values) {
      if (v.alias_of >= 0) v.slot = net_.values[root(v.alias_of)].slot;
    }
  }

  struct PadAlias {
    std::string source;
    int64_t tlbr[4];
  };
  const OnnxGraph& g_;
  XnnpackNet::Impl& net_;
  const Shape input_;
  std::map<std::string, int> ids_;
  std::map<std::string, std::vector<size_t>> consumers_;
  std::map<std::string, PadAlias> pads_;
  std::set<size_t> fused_;
  bool bad_shape_ = false;
};

}  // namespace

absl::Status XnnpackNet::Impl::Setup(int n) {
  setup_batch = 0;  // until every operator is set up on the new buffers
  buffers.resize(slot_floats.size());
  for (size_t k = 0; k < slot_floats.size(); ++k) {
    // XNNPACK's kernels may read XNN_EXTRA_BYTES past a tensor's end.
    buffers[k].assign(slot_floats[k] * n + XNN_EXTRA_BYTES / sizeof(float) + 16, 0.0f);
  }
  for (Step& s : steps) {
    xnn_status st = xnn_status_success;
    const Shape os = values[s.output].shape;
    switch (s.kind) {
      case StepKind::kConv: {
        const Shape is = values[s.inputs[0]].shape;
        st = xnn_setup_convolution2d_nhwc_f32(s.op, n, is.h, is.w, Data(s.inputs[0]), Data(s.output), nullptr);
        break;
      }
      case StepKind::kAdd: {
        const size_t shape[4] = {static_cast<size_t>(n), static_cast<size_t>(os.h), static_cast<size_t>(os.w),
                                 static_cast<size_t>(os.c)};
        st = xnn_setup_add_nd_f32(s.op, 4, shape, 4, shape, Data(s.inputs[0]), Data(s.inputs[1]), Data(s.output), nullptr);
        break;
      }
      case StepKind::kClamp:
        st = xnn_setup_clamp_nc_f32(s.op, static_cast<size_t>(n) * os.h * os.w, Data(s.inputs[0]), Data(s.output), nullptr);
        break;
      default: break;
    }
    if (st != xnn_status_success) return XnnError(label, s.node, "setup", st);
  }
  setup_batch = n;
  return absl::OkStatus();
}

absl::Status XnnpackNet::Impl::RunStep(const Step& s, int n) {
  const Shape os = values[s.output].shape;
  float* out = Data(s.output);
  switch (s.kind) {
    case StepKind::kConv:
    case StepKind::kAdd:
    case StepKind::kClamp:
      if (xnn_status st = xnn_run_operator(s.op, nullptr); st != xnn_status_success) {
        return XnnError(label, s.node, "run", st);
      }
      break;
    case StepKind::kResizeNearest: {
      const Shape is = values[s.inputs[0]].shape;
      const float* in = Data(s.inputs[0]);
      const size_t c = static_cast<size_t>(os.c);
      for (int b = 0; b < n; ++b) {
        for (int y = 0; y < os.h; ++y) {
          const float* src_row = in + ((static_cast<size_t>(b) * is.h + y / s.scale_h) * is.w) * c;
          float* dst = out + ((static_cast<size_t>(b) * os.h + y) * os.w) * c;
          for (int x = 0; x < os.w; ++x, dst += c) std::memcpy(dst, src_row + (x / s.scale_w) * c, c * sizeof(float));
        }
      }
      break;
    }
    case StepKind::kSlice: {
      const Shape is = values[s.inputs[0]].shape;
      const float* in = Data(s.inputs[0]);
      for (int b = 0; b < n; ++b) {
        for (int y = 0; y < os.h; ++y) {
          for (int x = 0; x < os.w; ++x) {
            const float* src = in + ((static_cast<size_t>(b) * is.h + y + s.h0) * is.w + x + s.w0) * is.c + s.c0;
            std::memcpy(out + ((static_cast<size_t>(b) * os.h + y) * os.w + x) * os.c, src, os.c * sizeof(float));
          }
        }
      }
      break;
    }
    case StepKind::kConcat: {
      const size_t pixels = static_cast<size_t>(n) * os.h * os.w;
      int offset = 0;
      for (int v : s.inputs) {
        const int c = values[v].shape.c;
        const float* in = Data(v);
        for (size_t p = 0; p < pixels; ++p) std::memcpy(out + p * os.c + offset, in + p * c, c * sizeof(float));
        offset += c;
      }
      break;
    }
    case StepKind::kBinary: {
      const size_t total = static_cast<size_t>(n) * os.floats();
      const size_t c = static_cast<size_t>(os.c);
      const float* in[2] = {s.inputs[0] >= 0 ? Data(s.inputs[0]) : nullptr, s.inputs[1] >= 0 ? Data(s.inputs[1]) : nullptr};
      auto operand = [&](int k, size_t i) {
        if (in[k]) return in[k][i];
        const std::vector<float>& v = s.constant[k];
        return v.size() == 1 ? v[0] : v[i % c];
      };
      for (size_t i = 0; i < total; ++i) {
        const float a = operand(0, i), b = operand(1, i);
        out[i] = s.fn == Elementwise::kAdd ? a + b : s.fn == Elementwise::kSub ? a - b : a * b;
      }
      break;
    }
    case StepKind::kUnary: {
      const size_t total = static_cast<size_t>(n) * os.floats();
      const float* in = Data(s.inputs[0]);
      for (size_t i = 0; i < total; ++i) {
        out[i] = s.fn == Elementwise::kSigmoid ? 1.0f / (1.0f + std::exp(-in[i])) : std::log(in[i]);
      }
      break;
    }
    case StepKind::kGlobalAveragePool: {
      const Shape is = values[s.inputs[0]].shape;
      const float* in = Data(s.inputs[0]);
      const size_t pixels = static_cast<size_t>(is.h) * is.w;
      for (int b = 0; b < n; ++b) {
        float* o = out + static_cast<size_t>(b) * is.c;
        std::fill(o, o + is.c, 0.0f);
        for (size_t p = 0; p < pixels; ++p) {
          const float* px = in + (b * pixels + p) * is.c;
          for (int c = 0; c < is.c; ++c) o[c] += px[c];
        }
        for (int c = 0; c < is.c; ++c) o[c] /= static_cast<float>(pixels);
      }
      break;
    }
    case StepKind::kGemm: {
      const int k = values[s.inputs[0]].shape.c, m = os.c;
      const float* in = Data(s.inputs[0]);
      for (int b = 0; b < n; ++b) {
        for (int i = 0; i < m; ++i) {
          float acc = 0;
          for (int j = 0; j < k; ++j) acc += s.constant[0][static_cast<size_t>(i) * k + j] * in[static_cast<size_t>(b) * k + j];
          out[static_cast<size_t>(b) * m + i] = s.alpha * acc + s.beta * s.constant[1][i];
        }
      }
      break;
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<XnnpackNet>> XnnpackNet::Create(const OnnxGraph& graph, int channels, int height,
                                                                int width, const std::string& label) {
  if (absl::Status s = InitializeXnnpack(); !s.ok()) return s;
  if (channels < 1 || height < 1 || width < 1 || channels > (1 << 14) || height > (1 << 14) || width > (1 << 14)) {
    return absl::InvalidArgumentError(absl::StrCat("model '", label, "': input ", channels, " x ", height, " x ", width));
  }
  std::unique_ptr<XnnpackNet> net(new XnnpackNet());
  net->impl_ = std::make_unique<Impl>();
  Impl& impl = *net->impl_;
  impl.label = label;
  Compiler compiler(graph, impl, {height, width, channels});
  if (absl::Status s = compiler.Compile(); !s.ok()) return s;
  return net;
}

XnnpackNet::~XnnpackNet() = default;

absl::StatusOr<cv::Mat> XnnpackNet::Run(const cv::Mat& blob) {
  const Shape& is = impl_->InputShape();
  if (blob.dims != 4 || blob.type() != CV_32F || blob.size[0] < 1 || blob.size[1] != is.c || blob.size[2] != is.h ||
      blob.size[3] != is.w || !blob.isContinuous()) {
    return absl::InvalidArgumentError(absl::StrCat("model '", impl_->label, "': input must be an N x ", is.c, " x ",
                                                   is.h, " x ", is.w, " float blob"));
  }
  std::vector<const float*> rows(static_cast<size_t>(blob.size[0]));
  for (int b = 0; b < blob.size[0]; ++b) rows[b] = blob.ptr<float>(b);
  return Run(rows);
}

absl::StatusOr<cv::Mat> XnnpackNet::Run(const std::vector<const float*>& rows) {
  Impl& m = *impl_;
  const int n = static_cast<int>(rows.size());
  if (n < 1) return absl::InvalidArgumentError(absl::StrCat("model '", m.label, "': no input rows"));
  if (n != m.setup_batch) {
    if (absl::Status s = m.Setup(n); !s.ok()) return s;
  }
  // Each NCHW row straight into the NHWC input.
  const Shape& is = m.InputShape();
  const size_t plane = static_cast<size_t>(is.h) * is.w;
  float* in = m.Data(m.input);
  for (int b = 0; b < n; ++b) Transpose(rows[b], is.c, plane, in + b * plane * is.c);
  for (const Step& s : m.steps) {
    if (absl::Status st = m.RunStep(s, n); !st.ok()) return st;
  }
  // NHWC to NCHW.
  const Shape os = m.values[m.output].shape;
  const int shape[] = {n, os.c, os.h, os.w};
  cv::Mat out(os.rank, shape, CV_32F);
  const size_t out_plane = static_cast<size_t>(os.h) * os.w;
  const float* res = m.Data(m.output);
  for (int b = 0; b < n; ++b) Transpose(res + b * out_plane * os.c, out_plane, os.c, out.ptr<float>(b));
  return out;
}

}  // namespace vton::core::inference
