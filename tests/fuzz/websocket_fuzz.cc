// The WebSocket message path and the frame path behind it, with the real engine: a
// session on a fake transport (no socket) gets, optionally, a valid config first and then
// up to four fuzzed WebSocket messages through DeliverWebSocketMessage, exactly as
// /v1/session hands them over; frames run through the real PipelineProcessor (checks,
// JPEG decode, the detector and the other networks, PnP, encoding). Each input's session
// must end, with one status, and leave nothing registered.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstdint>
#include <cstdlib>

#include "server/engine.h"
#include "server/session_manager.h"
#include "server/web_endpoint.h"
#include "tests/server/fake_transport.h"
#include "tests/server/shipped_engine.h"

using namespace vton;
using namespace vton::server;

namespace {

struct World {
  World() : metrics(&registry) {
    auto e = Engine::Create(testing::ShippedEngineOptions(), &registry);
    if (!e.ok()) std::abort();
    engine = std::move(*e);
    ServiceOptions so;
    so.max_fps = 0;  // every fuzzed frame reaches the flow
    manager = std::make_unique<SessionManager>(engine.get(), &metrics, so);
  }
  Metrics registry;
  ServerMetrics metrics;
  std::unique_ptr<Engine> engine;
  std::unique_ptr<SessionManager> manager;
};

World& TheWorld() {
  static World* w = new World();  // never destroyed: the engine's threads outlive main's return
  return *w;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  World& w = TheWorld();
  FuzzedDataProvider in(data, size);
  testing::FakeTransport transport;
  auto session = w.manager->Open(Transport::kWebSocket, "127.0.0.1:40000", &transport, std::nullopt);
  transport.Attach(session);
  uint64_t number = 0;
  bool reading = session->reading();
  if (reading && in.ConsumeBool()) {  // a valid config first, of the seeds' frame size
    v1::ClientMessage config;
    config.mutable_config()->set_frame_width(64);
    config.mutable_config()->set_frame_height(48);
    config.mutable_config()->set_horizontal_fov_deg(60);
    config.mutable_config()->mutable_outputs()->set_keypoints(true);
    config.mutable_config()->mutable_outputs()->set_leg_mask(true);
    reading = DeliverWebSocketMessage(*session, true, config.SerializeAsString(), ++number);
  }
  for (int m = 0; m < 4 && reading && in.remaining_bytes() > 0; ++m) {
    const bool binary = in.ConsumeIntegral<uint8_t>() != 0;  // text only when the byte is 0
    const std::string bytes = m == 3 ? in.ConsumeRemainingBytesAsString() : in.ConsumeRandomLengthString(1 << 20);
    reading = DeliverWebSocketMessage(*session, binary, bytes, ++number);
  }
  if (reading) session->OnReadsDone();
  const absl::Status end = transport.WaitEnd(std::chrono::seconds(20));
  if (absl::IsUnknown(end) && end.message() == "the stream did not end") std::abort();
  session.reset();
  if (!w.manager->WaitForSessions(std::chrono::seconds(20))) std::abort();  // nothing left registered
  return 0;
}
