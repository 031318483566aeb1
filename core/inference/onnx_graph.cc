#include "core/inference/onnx_graph.h"

#include <cstring>
#include <optional>

#include "absl/strings/str_cat.h"
#include "core/inference/protobuf_wire.h"

namespace vton::core::inference {

namespace {

// ONNX's field numbers (onnx.proto).
namespace model_proto { constexpr int kGraph = 7; }
namespace graph_proto { constexpr int kNode = 1, kInitializer = 5, kInput = 11, kOutput = 12; }
namespace node_proto { constexpr int kInput = 1, kOutput = 2, kName = 3, kOpType = 4, kAttribute = 5; }
namespace attribute_proto { constexpr int kName = 1, kF = 2, kI = 3, kS = 4, kT = 5, kFloats = 7, kInts = 8; }
namespace tensor_proto {
constexpr int kDims = 1, kDataType = 2, kFloatData = 4, kInt64Data = 7, kName = 8, kRawData = 9;
constexpr int kFloat = 1, kInt64 = 7;
}  // namespace tensor_proto
namespace value_info_proto { constexpr int kName = 1, kType = 2; }
namespace type_proto { constexpr int kTensorType = 1; }
namespace type_proto_tensor { constexpr int kShape = 2; }
namespace tensor_shape_proto { constexpr int kDim = 1; }
namespace dimension_proto { constexpr int kDimValue = 1; }

absl::Status Malformed(const std::string& what) { return absl::InvalidArgumentError(absl::StrCat("ONNX model: malformed ", what)); }

// A repeated int64 field, packed (wire 2) or not (wire 0).
bool ReadInt64s(wire::Reader& r, int wire_type, std::vector<int64_t>* out) {
  if (wire_type == 0) {
    out->push_back(static_cast<int64_t>(r.Varint()));
    return r.ok();
  }
  if (wire_type != 2) return false;
  wire::Reader packed(r.Bytes());
  while (packed.ok() && !packed.done()) out->push_back(static_cast<int64_t>(packed.Varint()));
  return r.ok() && packed.ok();
}

// A repeated float field, packed (wire 2) or not (wire 5).
bool ReadFloats(wire::Reader& r, int wire_type, std::vector<float>* out) {
  if (wire_type == 5) {
    out->push_back(r.Fixed32Float());
    return r.ok();
  }
  if (wire_type != 2) return false;
  wire::Reader packed(r.Bytes());
  while (packed.ok() && !packed.done()) out->push_back(packed.Fixed32Float());
  return r.ok() && packed.ok();
}

absl::StatusOr<OnnxTensor> ParseTensor(std::string_view bytes, std::string* name) {
  OnnxTensor t;
  std::string_view raw;
  bool has_raw = false;
  wire::Reader r(bytes);
  int f, w;
  while (r.Next(&f, &w)) {
    using namespace tensor_proto;
    bool ok = true;
    if (f == kDims) ok = ReadInt64s(r, w, &t.dims);
    else if (f == kDataType && w == 0) t.data_type = static_cast<int>(r.Varint());
    else if (f == kFloatData) ok = ReadFloats(r, w, &t.floats);
    else if (f == kInt64Data) ok = ReadInt64s(r, w, &t.int64s);
    else if (f == kName && w == 2 && name) *name = std::string(r.Bytes());
    else if (f == kRawData && w == 2) raw = r.Bytes(), has_raw = true;
    else r.Skip(w);
    if (!ok) return Malformed("tensor");
  }
  if (!r.ok()) return Malformed("tensor");
  const std::string label = name && !name->empty() ? absl::StrCat(" '", *name, "'") : std::string();
  if (t.data_type != tensor_proto::kFloat && t.data_type != tensor_proto::kInt64) {
    return absl::InvalidArgumentError(
        absl::StrCat("ONNX tensor", label, ": data type ", t.data_type, " (only float (1) and int64 (7) are read)"));
  }
  int64_t elements = 1;
  for (int64_t d : t.dims) {
    if (d < 0 || d > (int64_t(1) << 31)) return absl::InvalidArgumentError(absl::StrCat("ONNX tensor", label, ": dimension ", d));
    elements *= d;  // no overflow: each factor <= 2^31, and the product is checked at every step
    if (elements > (int64_t(1) << 31)) {
      return absl::InvalidArgumentError(absl::StrCat("ONNX tensor", label, ": over 2^31 elements"));
    }
  }
  if (has_raw) {
    const size_t elem = t.data_type == tensor_proto::kFloat ? 4 : 8;
    if (raw.size() % elem) return Malformed(absl::StrCat("tensor", label, " (raw data of ", raw.size(), " bytes)"));
    if (t.data_type == tensor_proto::kFloat) {
      t.floats.resize(raw.size() / 4);
      std::memcpy(t.floats.data(), raw.data(), raw.size());
    } else {
      t.int64s.resize(raw.size() / 8);
      std::memcpy(t.int64s.data(), raw.data(), raw.size());
    }
  }
  const size_t have = t.data_type == tensor_proto::kFloat ? t.floats.size() : t.int64s.size();
  if (static_cast<int64_t>(have) != t.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("ONNX tensor", label, ": ", have, " values for ", t.size(), " elements of its shape"));
  }
  return t;
}

absl::StatusOr<OnnxAttribute> ParseAttribute(std::string_view bytes) {
  OnnxAttribute a;
  wire::Reader r(bytes);
  int f, w;
  while (r.Next(&f, &w)) {
    using namespace attribute_proto;
    bool ok = true;
    if (f == kName && w == 2) a.name = std::string(r.Bytes());
    else if (f == kF && w == 5) a.f = r.Fixed32Float();
    else if (f == kI && w == 0) a.i = static_cast<int64_t>(r.Varint());
    else if (f == kS && w == 2) a.s = std::string(r.Bytes());
    else if (f == kT && w == 2) {
      auto t = ParseTensor(r.Bytes(), nullptr);
      if (!t.ok()) return t.status();
      a.t.push_back(std::move(*t));
    } else if (f == kFloats) ok = ReadFloats(r, w, &a.floats);
    else if (f == kInts) ok = ReadInt64s(r, w, &a.ints);
    else r.Skip(w);
    if (!ok) return Malformed("attribute");
  }
  if (!r.ok()) return Malformed("attribute");
  return a;
}

absl::StatusOr<OnnxNode> ParseNode(std::string_view bytes) {
  OnnxNode n;
  wire::Reader r(bytes);
  int f, w;
  while (r.Next(&f, &w)) {
    using namespace node_proto;
    if (f == kInput && w == 2) n.inputs.emplace_back(r.Bytes());
    else if (f == kOutput && w == 2) n.outputs.emplace_back(r.Bytes());
    else if (f == kName && w == 2) n.name = std::string(r.Bytes());
    else if (f == kOpType && w == 2) n.op_type = std::string(r.Bytes());
    else if (f == kAttribute && w == 2) {
      auto a = ParseAttribute(r.Bytes());
      if (!a.ok()) return a.status();
      n.attributes.push_back(std::move(*a));
    } else r.Skip(w);
  }
  if (!r.ok()) return Malformed("node");
  return n;
}

absl::StatusOr<std::string> ValueInfoName(std::string_view bytes) {
  wire::Reader r(bytes);
  int f, w;
  while (r.Next(&f, &w)) {
    if (f == value_info_proto::kName && w == 2) return std::string(r.Bytes());
    r.Skip(w);
  }
  return Malformed("graph input or output");
}

}  // namespace

int64_t OnnxTensor::size() const {
  int64_t n = 1;
  for (int64_t d : dims) n *= d;
  return n;
}

const OnnxAttribute* OnnxNode::Find(std::string_view attribute) const {
  for (const OnnxAttribute& a : attributes) {
    if (a.name == attribute) return &a;
  }
  return nullptr;
}

int64_t OnnxNode::Int(std::string_view attribute, int64_t fallback) const {
  const OnnxAttribute* a = Find(attribute);
  return a ? a->i : fallback;
}

std::vector<int64_t> OnnxNode::Ints(std::string_view attribute) const {
  const OnnxAttribute* a = Find(attribute);
  return a ? a->ints : std::vector<int64_t>{};
}

std::string OnnxNode::String(std::string_view attribute, std::string_view fallback) const {
  const OnnxAttribute* a = Find(attribute);
  return a ? a->s : std::string(fallback);
}

absl::StatusOr<OnnxGraph> ParseOnnxGraph(std::string_view model_bytes) {
  auto graph_bytes = wire::FirstMessage(model_bytes, model_proto::kGraph);
  if (!graph_bytes.ok() || !*graph_bytes) return absl::InvalidArgumentError("not an ONNX model (no graph)");
  OnnxGraph g;
  std::vector<std::string> declared_inputs;
  wire::Reader r(**graph_bytes);
  int f, w;
  while (r.Next(&f, &w)) {
    if (w != 2) {
      r.Skip(w);
      continue;
    }
    std::string_view field = r.Bytes();
    if (!r.ok()) break;
    if (f == graph_proto::kNode) {
      auto n = ParseNode(field);
      if (!n.ok()) return n.status();
      if (n->op_type == "Constant") {
        const OnnxAttribute* value = n->Find("value");
        if (!value || value->t.size() != 1 || n->outputs.size() != 1) {
          return absl::InvalidArgumentError(absl::StrCat("ONNX Constant node '", n->name, "' holds no tensor 'value'"));
        }
        g.initializers[n->outputs[0]] = value->t[0];
        continue;
      }
      g.nodes.push_back(std::move(*n));
    } else if (f == graph_proto::kInitializer) {
      std::string name;
      auto t = ParseTensor(field, &name);
      if (!t.ok()) return t.status();
      g.initializers[name] = std::move(*t);
    } else if (f == graph_proto::kInput || f == graph_proto::kOutput) {
      auto name = ValueInfoName(field);
      if (!name.ok()) return name.status();
      (f == graph_proto::kInput ? declared_inputs : g.outputs).push_back(std::move(*name));
    }
  }
  if (!r.ok()) return Malformed("graph");
  for (std::string& name : declared_inputs) {
    if (!g.initializers.count(name)) g.inputs.push_back(std::move(name));
  }
  return g;
}

absl::StatusOr<std::vector<int64_t>> ParseOnnxInputShape(std::string_view model_bytes) {
  auto graph = wire::FirstMessage(model_bytes, model_proto::kGraph);
  if (!graph.ok() || !*graph) return absl::InvalidArgumentError("not an ONNX model (no graph)");
  const absl::Status bad = Malformed("input shape");
  std::vector<int64_t> shape;
  std::optional<std::string_view> dims = **graph;
  for (int field : {graph_proto::kInput, value_info_proto::kType, type_proto::kTensorType, type_proto_tensor::kShape}) {
    auto next = wire::FirstMessage(*dims, field);
    if (!next.ok()) return bad;
    dims = *next;
    if (!dims) return shape;  // declared without a shape
  }
  wire::Reader r(*dims);
  int f, w;
  while (r.Next(&f, &w)) {
    if (f != tensor_shape_proto::kDim || w != 2) {
      r.Skip(w);
      continue;
    }
    wire::Reader d(r.Bytes());
    int64_t value = -1;  // dim_param (a name) or nothing: dynamic
    int g, gw;
    while (d.Next(&g, &gw)) {
      if (g == dimension_proto::kDimValue && gw == 0) {
        value = static_cast<int64_t>(d.Varint());
      } else {
        d.Skip(gw);
      }
    }
    if (!d.ok() || !r.ok()) return bad;
    shape.push_back(value);
  }
  if (!r.ok()) return bad;
  return shape;
}

}  // namespace vton::core::inference
