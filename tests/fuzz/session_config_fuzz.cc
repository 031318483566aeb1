// SessionConfig validation on untrusted bytes: any ClientMessage config a client sends
// (gRPC or WebSocket) is parsed and checked by ValidateSessionConfig against the shipped
// catalog. Properties: every refusal names a config field; an accepted config's
// effective config (what SessionAccepted echoes) is accepted again, to the same setup.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "render/catalog.h"
#include "server/session_config.h"

using namespace vton;

namespace {
const std::vector<render::CatalogEntry>& Catalog() {
  static const auto catalog = [] {
    auto c = render::LoadShoeCatalog(VTON_SOURCE_DIR "/assets/shoes/catalog.json");
    if (!c.ok()) std::abort();
    return *c;
  }();
  return catalog;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool render = data[0] & 1;
  v1::SessionConfig config;
  if (!config.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
  server::FrameLimits limits;
  core::pipeline::SessionPolicy policy;
  auto setup = server::ValidateSessionConfig(config, limits, Catalog(), render, policy);
  if (!setup.ok()) {
    const std::string m(setup.status().message());
    if (m.empty()) std::abort();
    return 0;
  }
  const auto& k = setup->intrinsics;
  if (!(std::isfinite(k.fx) && std::isfinite(k.fy) && std::isfinite(k.cx) && std::isfinite(k.cy)) || k.fx <= 0 ||
      k.fy <= 0 || k.width < limits.min_frame_side || k.height < limits.min_frame_side ||
      int64_t{k.width} * k.height > limits.max_frame_pixels) {
    std::abort();
  }
  auto again = server::ValidateSessionConfig(setup->effective, limits, Catalog(), render, policy);
  if (!again.ok() || again->effective.SerializeAsString() != setup->effective.SerializeAsString()) {
    std::fprintf(stderr, "effective config:\n%s\nvalidated again: %s\n%s\n", setup->effective.DebugString().c_str(),
                 again.status().ToString().c_str(), again.ok() ? again->effective.DebugString().c_str() : "");
    std::abort();
  }
  return 0;
}
