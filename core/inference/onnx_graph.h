#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace vton::core::inference {

// An ONNX graph as read from the file's protobuf, for an engine of our own to compile
// (the XNNPACK backend). Only what such an engine needs: nodes in file order (ONNX
// requires topological order), float and int64 tensors, and the attributes' scalar,
// list and tensor values.
struct OnnxTensor {
  std::vector<int64_t> dims;
  int data_type = 0;              // TensorProto.DataType: 1 FLOAT, 7 INT64
  std::vector<float> floats;      // data_type 1
  std::vector<int64_t> int64s;    // data_type 7
  int64_t size() const;           // the product of dims (1 for a scalar)
};

struct OnnxAttribute {
  std::string name;
  int64_t i = 0;
  float f = 0;
  std::string s;
  std::vector<int64_t> ints;
  std::vector<float> floats;
  std::vector<OnnxTensor> t;      // one tensor when the attribute holds one
};

struct OnnxNode {
  std::string name, op_type;
  std::vector<std::string> inputs, outputs;
  std::vector<OnnxAttribute> attributes;
  const OnnxAttribute* Find(std::string_view attribute) const;
  int64_t Int(std::string_view attribute, int64_t fallback) const;
  std::vector<int64_t> Ints(std::string_view attribute) const;  // empty when absent
  std::string String(std::string_view attribute, std::string_view fallback) const;
};

struct OnnxGraph {
  std::vector<OnnxNode> nodes;
  std::map<std::string, OnnxTensor> initializers;  // and the values of Constant nodes
  std::vector<std::string> inputs;                 // graph inputs that are not initializers
  std::vector<std::string> outputs;
};

// Parses a serialized ModelProto. Constant nodes are folded into `initializers`. An error
// names what is malformed, or a tensor type other than float and int64.
absl::StatusOr<OnnxGraph> ParseOnnxGraph(std::string_view model_bytes);

// The declared shape of a serialized ModelProto's first graph input
// (graph.input[0].type.tensor_type.shape): -1 for a dynamic dimension, empty when no shape
// is declared. An error says the bytes are no ONNX model or the shape is malformed.
absl::StatusOr<std::vector<int64_t>> ParseOnnxInputShape(std::string_view model_bytes);

}  // namespace vton::core::inference
