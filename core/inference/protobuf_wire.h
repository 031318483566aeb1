#pragma once

// Just enough of the protobuf wire format to walk ONNX's nested messages (core/ may not
// use protobuf itself: DESIGN.md). Internal to core/inference.

#include <cstdint>
#include <cstring>
#include <optional>
#include <string_view>

#include "absl/status/statusor.h"

namespace vton::core::inference::wire {

class Reader {
 public:
  explicit Reader(std::string_view bytes) : p_(bytes.data()), end_(bytes.data() + bytes.size()) {}
  bool ok() const { return ok_; }
  bool done() const { return p_ >= end_; }
  // The next field of this message: false at its end or on malformed input (ok() says which).
  bool Next(int* field, int* wire) {
    if (p_ >= end_ || !ok_) return false;
    const uint64_t key = Varint();
    *field = static_cast<int>(key >> 3);
    *wire = static_cast<int>(key & 7);
    return ok_;
  }
  uint64_t Varint() {
    uint64_t v = 0;
    for (int shift = 0; shift < 64 && p_ < end_; shift += 7) {
      const uint8_t b = static_cast<uint8_t>(*p_++);
      v |= uint64_t(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
    ok_ = false;
    return 0;
  }
  std::string_view Bytes() {
    const uint64_t n = Varint();
    if (!ok_ || n > static_cast<uint64_t>(end_ - p_)) {
      ok_ = false;
      return {};
    }
    std::string_view v(p_, n);
    p_ += n;
    return v;
  }
  float Fixed32Float() {
    float f = 0;
    if (end_ - p_ < 4) {
      ok_ = false;
      return f;
    }
    std::memcpy(&f, p_, 4);
    p_ += 4;
    return f;
  }
  void Skip(int wire) {
    switch (wire) {
      case 0: Varint(); break;
      case 1: Advance(8); break;
      case 2: Bytes(); break;
      case 5: Advance(4); break;
      default: ok_ = false;  // groups (3, 4) are not in ONNX
    }
  }

 private:
  void Advance(size_t n) {
    if (n > static_cast<size_t>(end_ - p_)) ok_ = false;
    else p_ += n;
  }
  const char* p_;
  const char* end_;
  bool ok_ = true;
};

// The first length-delimited field `field` of a message: nullopt when absent, an error
// when the message is malformed.
inline absl::StatusOr<std::optional<std::string_view>> FirstMessage(std::string_view message, int field) {
  Reader r(message);
  int f, wire;
  while (r.Next(&f, &wire)) {
    if (f == field && wire == 2) {
      std::string_view v = r.Bytes();
      if (!r.ok()) break;
      return std::optional<std::string_view>(v);
    }
    r.Skip(wire);
  }
  if (!r.ok()) return absl::InvalidArgumentError("malformed protobuf");
  return std::optional<std::string_view>();
}

}  // namespace vton::core::inference::wire
