// End to end: the real vton-server process on loopback, talked to with the real client
// library (client/tryon_client.h), with the shipped models on the fixed synthetic clip of
// tools.synth_eval (640x480, 30 frames, ground-truth poses).
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <memory>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "client/leg_mask.h"
#include "client/tryon_client.h"
#include "core/evaluation/evaluation.h"
#include "core/geometry/box.h"
#include "core/metrics/metrics.h"
#include "core/pipeline/frame_pipeline.h"
#include "core/shoe/canonical_keypoints.h"
#include "tests/server/e2e_support.h"
#include "tests/server/server_process.h"
// Last: it pulls in <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

namespace vton {
namespace {

using namespace std::chrono_literals;
using testing::ServerProcess;

// Each test starts its own vton-server (its flags are what the test is about) and, most,
// connects the client library to it.
class ServerE2E : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Env("VTON_EVAL_DATASET").empty()) GTEST_SKIP() << "run through ctest (needs tools.synth_eval)";
    ASSERT_FALSE(TestClip().jpegs.empty()) << "no clip in " << Env("VTON_EVAL_DATASET");
  }
  // Starts vton-server with `flags`; one that does not come up fails the test with its log.
  void StartServer(std::vector<std::string> flags = {}) {
    server_.emplace(std::move(flags));
    ASSERT_TRUE(server_->ok()) << server_->log();
  }
  // StartServer, then the client library connected to it (no token).
  void Start(std::vector<std::string> flags = {}) {
    ASSERT_NO_FATAL_FAILURE(StartServer(std::move(flags)));
    client_ = Connect(*server_);
  }
  ServerProcess& server() { return *server_; }
  client::TryOnClient& client() { return *client_; }

 private:
  std::optional<ServerProcess> server_;
  std::unique_ptr<client::TryOnClient> client_;
};

// Lockstep (each frame sent after the previous result), so no frame is dropped: the
// server's poses must equal the synchronous FramePipeline's on the same decoded frames
// (same models, same policy; batching must not change a result) and agree with the
// clip's ground truth within the shipped models' accuracy.
TEST_F(ServerE2E, ClipPosesMatchTheDriverAndTheGroundTruth) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const Clip& clip = TestClip();
  Collector got;
  auto stream = client().Open(ClipConfig(clip), got.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  EXPECT_EQ(got.accepted().effective_config().max_shoes(), 2u);
  for (size_t i = 0; i < clip.jpegs.size(); ++i) {
    ASSERT_TRUE(stream->Send(MakeFrame(i + 1, clip.jpegs[i], clip.data.fps)));
    ASSERT_TRUE(got.WaitFor(i + 1)) << "no result for frame " << i + 1;
  }
  stream->CloseSend();
  EXPECT_TRUE(stream->Wait().ok());
  const auto results = got.results();
  ASSERT_EQ(results.size(), clip.jpegs.size());

  // The synchronous driver on the same pixels.
  core::pipeline::FramePipelineOptions po;
  po.detector_model.path = VTON_SOURCE_DIR "/assets/models/detector.onnx";
  po.classifier_model.path = VTON_SOURCE_DIR "/assets/models/classifier.onnx";
  po.keypointloc_model.path = VTON_SOURCE_DIR "/assets/models/keypointloc.onnx";
  auto kps = core::shoe::LoadCanonicalKeypoints(VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json");
  ASSERT_TRUE(kps.ok());
  auto pipeline = core::pipeline::FramePipeline::Create(po, *kps);
  ASSERT_TRUE(pipeline.ok()) << pipeline.status();
  auto session = (*pipeline)->NewSession();
  std::vector<double> opa;
  int shown = 0, posed = 0, same = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    const v1::Result& r = results[i];
    ASSERT_EQ(r.sequence(), i + 1);
    ASSERT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
    const auto& im = clip.data.images[i];
    auto want = (*pipeline)->Process(clip.decoded[i], im.intrinsics, (1'000'000 + (i + 1) * 1e6 / clip.data.fps) * 1e-6,
                                     &session);
    ASSERT_TRUE(want.ok()) << want.status();
    ASSERT_EQ(r.shoes_size(), static_cast<int>(want->shoes.size())) << "frame " << i + 1;
    for (int s = 0; s < r.shoes_size(); ++s) {
      const v1::Shoe& shoe = r.shoes(s);
      const auto& ref = want->shoes[s];
      EXPECT_EQ(shoe.side() == v1::SIDE_LEFT, ref.side.side == core::shoe::Side::kLeft) << "frame " << i + 1;
      EXPECT_NEAR(shoe.box().x(), ref.box_px.x, 0.5);
      EXPECT_EQ(shoe.keypoints_size(), 40);
      ASSERT_EQ(shoe.has_cam_from_model(), ref.cam_from_model.has_value()) << "frame " << i + 1;
      if (!ref.cam_from_model) continue;
      const auto& t = shoe.cam_from_model().translation();
      // Batches of other sizes change the network's output in the last float bits, which
      // PnP and the filters can carry to a few millimetres; most poses are the same to 1 mm.
      const double dz = std::abs(t.z() - ref.cam_from_model->translation.z());
      EXPECT_LT(dz, 0.02) << "frame " << i + 1;
      ++posed;
      same += dz < 0.001;
      EXPECT_EQ(shoe.gl_modelview_size(), 16);
      if (shoe.display() != v1::POSE_DISPLAY_SHOWN) continue;
      ++shown;
      // The ground-truth shoe this one sits on (best box overlap).
      const core::dataset::ShoeAnnotation* truth = nullptr;
      float best = 0.3f;
      const core::geometry::Box2f box{shoe.box().x(), shoe.box().y(), shoe.box().width(), shoe.box().height()};
      for (const auto& a : im.shoes) {
        if (float iou = core::geometry::IoU(box, a.box_px); iou > best) {
          best = iou;
          truth = &a;
        }
      }
      if (!truth) continue;
      const auto& q = shoe.cam_from_model().rotation();
      core::geometry::Rigid3d est;
      est.rotation = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z());
      est.translation = {t.x(), t.y(), t.z()};
      opa.push_back(core::metrics::OpaDeg(est, truth->CamFromModel()));
    }
  }
  EXPECT_GE(same, 0.6 * posed) << same << " of " << posed << " poses equal the driver's to 1 mm";
  ASSERT_GT(shown, static_cast<int>(results.size()));  // most of both shoes shown
  std::sort(opa.begin(), opa.end());
  // The shipped KeyPointLoc's OPA on the test split: mean 11.5 deg (eval_test.md).
  EXPECT_LT(opa[opa.size() / 2], 15.0) << "median OPA over " << opa.size() << " shown shoes";
  EXPECT_EQ(server().Stop(), 0) << server().log();
}

// Each bad frame gets its FrameStatus naming the field, and the next good frame is fine.
TEST_F(ServerE2E, BadFramesGetAStatusAndTheSessionGoesOn) {
  ASSERT_NO_FATAL_FAILURE(Start({"--max-frame-bytes", "400000"}));
  const Clip& clip = TestClip();
  Collector got;
  auto stream = client().Open(ClipConfig(clip), got.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  const std::string good = clip.jpegs[0];
  std::string corrupt = good;
  for (size_t i = 600; i < corrupt.size() - 2; i += 7) corrupt[i] = static_cast<char>(i * 31);
  cv::Mat small;
  cv::resize(clip.decoded[0], small, cv::Size(320, 240));
  std::vector<uchar> small_jpeg;
  cv::imencode(".jpg", small, small_jpeg);
  cv::Mat noise(480, 640, CV_8UC3);
  cv::randu(noise, 0, 255);
  std::vector<uchar> huge;
  cv::imencode(".jpg", noise, huge, {cv::IMWRITE_JPEG_QUALITY, 100});
  ASSERT_GT(huge.size(), 400000u);
  struct Case {
    std::string name;
    v1::Frame frame;
    v1::FrameStatusCode code;
    std::string says;
  };
  // Sequence 0: the next one in turn when sent.
  std::vector<Case> cases = {
      {"not a JPEG", MakeFrame(0, "hello, not a picture"), v1::FRAME_DECODE_ERROR, "not a JPEG"},
      {"empty", MakeFrame(0, ""), v1::FRAME_DECODE_ERROR, "frame.jpeg is empty"},
      {"truncated", MakeFrame(0, good.substr(0, good.size() / 2)), v1::FRAME_DECODE_ERROR, "truncated"},
      {"wrong size", MakeFrame(0, std::string(small_jpeg.begin(), small_jpeg.end())), v1::FRAME_SIZE_MISMATCH,
       "320x240"},
      {"too large", MakeFrame(0, std::string(huge.begin(), huge.end())), v1::FRAME_TOO_LARGE, "limit of 400000"},
      {"backwards", MakeFrame(3, good), v1::FRAME_OUT_OF_ORDER, "frame.sequence = 3"},
      {"corrupt data", MakeFrame(0, corrupt), v1::FRAME_OK, ""},  // decodes to noise; still answered
  };
  size_t n = 0;
  uint64_t seq = 10;
  for (auto& c : cases) {
    if (c.frame.sequence() == 0) c.frame.set_sequence(++seq);
    ASSERT_TRUE(stream->Send(c.frame));
    ASSERT_TRUE(got.WaitFor(++n)) << c.name;
    const v1::Result r = got.results().back();
    EXPECT_EQ(r.sequence(), c.frame.sequence()) << c.name;
    if (c.code != v1::FRAME_OK || r.status().code() != v1::FRAME_DECODE_ERROR) {
      EXPECT_EQ(r.status().code(), c.code) << c.name << ": " << r.status().message();
    }
    EXPECT_NE(r.status().message().find(c.says), std::string::npos) << c.name << ": " << r.status().message();
    ASSERT_TRUE(stream->Send(MakeFrame(++seq, good)));  // the session goes on
    ASSERT_TRUE(got.WaitFor(++n)) << "after " << c.name;
    EXPECT_EQ(got.results().back().status().code(), v1::FRAME_OK) << "after " << c.name;
    EXPECT_GT(got.results().back().shoes_size(), 0) << "after " << c.name;
  }
  stream->CloseSend();
  EXPECT_TRUE(stream->Wait().ok());
  EXPECT_EQ(server().Stop(), 0);
}

// A bad SessionConfig (or a frame before it) ends that stream with a status naming the
// field and value; other sessions are untouched.
TEST_F(ServerE2E, BadConfigsAreRefusedWithTheFieldAndValue) {
  ASSERT_NO_FATAL_FAILURE(Start({"--max-frame-pixels", "1000000"}));
  const Clip& clip = TestClip();
  Collector healthy;
  auto good_stream = client().Open(ClipConfig(clip), healthy.Callbacks());
  ASSERT_TRUE(good_stream->WaitAccepted(10s));
  struct Case {
    std::string name;
    std::function<void(v1::SessionConfig*)> change;
    grpc::StatusCode code;
    std::string says;
  };
  const std::vector<Case> cases = {
      {"nan fov", [](auto* c) { c->set_horizontal_fov_deg(NAN); }, grpc::StatusCode::INVALID_ARGUMENT,
       "config.horizontal_fov_deg = nan"},
      {"negative fx", [](auto* c) { c->mutable_intrinsics()->set_fx(-500); }, grpc::StatusCode::INVALID_ARGUMENT,
       "config.intrinsics.fx = -500"},
      {"absurd fy", [](auto* c) { c->mutable_intrinsics()->set_fy(1e9); }, grpc::StatusCode::INVALID_ARGUMENT,
       "config.intrinsics.fy = 1e+09"},
      {"no size", [](auto* c) { c->set_frame_width(0); }, grpc::StatusCode::INVALID_ARGUMENT, "config.frame_width = 0"},
      {"pixels", [](auto* c) { c->set_frame_width(2000), c->set_frame_height(1500); }, grpc::StatusCode::INVALID_ARGUMENT,
       "limit of 1000000"},
      {"unknown asset", [](auto* c) { c->set_shoe_asset_id("flip_flop"); }, grpc::StatusCode::NOT_FOUND,
       "config.shoe_asset_id = 'flip_flop'"},
      {"unknown variant", [](auto* c) { c->set_shoe_asset_id("canonical"), c->set_shoe_variant("plaid"); },
       grpc::StatusCode::NOT_FOUND, "config.shoe_variant = 'plaid'"},
      {"max shoes", [](auto* c) { c->set_max_shoes(9); }, grpc::StatusCode::INVALID_ARGUMENT, "config.max_shoes = 9"},
      {"200 KB name", [](auto* c) { c->set_client_name(std::string(200000, 'x')); }, grpc::StatusCode::INVALID_ARGUMENT,
       "config.client_name is 200000 bytes: at most 256"},
  };
  for (const auto& c : cases) {
    v1::SessionConfig config = ClipConfig(clip);
    c.change(&config);
    Collector got;
    auto stream = client().Open(config, got.Callbacks());
    const grpc::Status s = stream->Wait();
    EXPECT_EQ(s.error_code(), c.code) << c.name << ": " << s.error_message();
    EXPECT_NE(s.error_message().find(c.says), std::string::npos) << c.name << ": " << s.error_message();
    EXPECT_FALSE(client::TryOnClient::ShouldReconnect(s)) << c.name;
  }
  // The healthy session still works.
  ASSERT_TRUE(good_stream->Send(MakeFrame(1, clip.jpegs[0])));
  ASSERT_TRUE(healthy.WaitFor(1));
  EXPECT_EQ(healthy.results()[0].status().code(), v1::FRAME_OK);
  good_stream->CloseSend();
  EXPECT_TRUE(good_stream->Wait().ok());
  EXPECT_EQ(server().Stop(), 0);
}

// 8 sessions at once, each streaming the clip in lockstep: all results, in order, and
// the batchers saw batches of more than one row.
TEST_F(ServerE2E, EightConcurrentSessionsGetAllTheirResultsInOrder) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const Clip& clip = TestClip();
  constexpr int kSessions = 8;
  const size_t frames = 15;
  std::vector<std::thread> threads;
  std::vector<std::vector<v1::Result>> got(kSessions);
  for (int s = 0; s < kSessions; ++s) {
    threads.emplace_back([&, s] {
      Collector c;
      auto stream = client().Open(ClipConfig(clip), c.Callbacks());
      if (!stream->WaitAccepted(20s)) return;
      for (size_t i = 0; i < frames; ++i) {
        stream->Send(MakeFrame(i + 1, clip.jpegs[(i + s) % clip.jpegs.size()]));
        if (!c.WaitFor(i + 1, 30s)) break;
      }
      stream->CloseSend();
      stream->Wait();
      got[s] = c.results();
    });
  }
  for (auto& t : threads) t.join();
  for (int s = 0; s < kSessions; ++s) {
    ASSERT_EQ(got[s].size(), frames) << "session " << s;
    for (size_t i = 0; i < frames; ++i) {
      EXPECT_EQ(got[s][i].sequence(), i + 1);
      EXPECT_EQ(got[s][i].status().code(), v1::FRAME_OK);
      EXPECT_EQ(got[s][i].frames_dropped(), 0u);
    }
  }
  httplib::Client http("127.0.0.1", server().http_port());
  auto m = http.Get("/metrics");
  ASSERT_TRUE(m && m->status == 200);
  EXPECT_NE(m->body.find("vton_frames_received_total 120"), std::string::npos) << m->body.substr(0, 2000);
  EXPECT_NE(m->body.find("vton_results_sent_total 120"), std::string::npos);
  // Some KeyPointLoc batch held crops of more than one session's frame (bucket le=1 below the count).
  const std::regex le1(R"(vton_batch_size_bucket\{network="keypointloc",le="1"\} (\d+))");
  const std::regex count(R"(vton_batch_size_count\{network="keypointloc"\} (\d+))");
  std::smatch a, b;
  ASSERT_TRUE(std::regex_search(m->body, a, le1) && std::regex_search(m->body, b, count));
  EXPECT_LT(std::stoi(a[1]), std::stoi(b[1]));
  EXPECT_EQ(server().Stop(), 0);
}

// A client sending far faster than the server serves gets drops, counted in the results,
// and a bounded server time per frame instead of a growing queue. (The flow policy alone:
// no frame rate limit, which FramesOverTheRateLimit... below covers.)
TEST_F(ServerE2E, AFastSenderSeesDropsNotGrowingLatency) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--workers", "1", "--max-fps", "0"}));
  client::ClientOptions o;
  o.target = server().target();
  o.max_queued_frames = 1000;  // let every frame reach the server
  auto client = client::TryOnClient::Connect(o);
  ASSERT_TRUE(client.ok());
  const Clip& clip = TestClip();
  Collector got;
  auto stream = (*client)->Open(ClipConfig(clip), got.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  const int sent = 120;
  for (int i = 0; i < sent; ++i) {
    stream->Send(MakeFrame(i + 1, clip.jpegs[i % clip.jpegs.size()], 250));
    std::this_thread::sleep_for(4ms);  // 250 frames/s
  }
  stream->CloseSend();
  ASSERT_TRUE(stream->Wait().ok());
  const auto results = got.results();
  // How many are served depends on the machine's load (5 of 120 with both cores busy
  // training); the frame first in flight and the last one queued always are.
  ASSERT_GE(results.size(), 2u);
  EXPECT_LT(results.size(), static_cast<size_t>(sent));
  // The mechanism, not the clock: the newest frame wins, so the frame served after a
  // result is never older than the newest one the server had received when it sent that
  // result (sequences are 1..sent in order, so frames_received is the newest sequence).
  // Nothing piles up, whatever the machine's speed: latency cannot grow with the
  // stream's length, and every frame not served is counted as dropped.
  uint64_t prev = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    EXPECT_GT(results[i].sequence(), prev);
    prev = results[i].sequence();
    if (i > 0) {
      EXPECT_GE(results[i].sequence(), results[i - 1].frames_received())
          << "result " << i << " answers a frame older than the newest one received before it";
    }
  }
  EXPECT_EQ(results.back().frames_received(), static_cast<uint64_t>(sent));
  EXPECT_EQ(results.back().frames_dropped() + results.size(), static_cast<uint64_t>(sent));
  EXPECT_EQ(server().Stop(), 0);
}

TEST_F(ServerE2E, BearerTokensAreRequiredWhenConfigured) {
  const std::string tokens = (std::filesystem::temp_directory_path() / "vton_e2e_tokens.txt").string();
  std::ofstream(tokens) << "# test tokens\ns3cret-kiosk\n";
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-tokens", tokens}));
  for (const std::string token : {"", "wrong"}) {
    auto client = Connect(server(), token);
    auto assets = client->ListAssets();
    EXPECT_EQ(assets.status().code(), absl::StatusCode::kUnauthenticated) << "token '" << token << "'";
    Collector got;
    auto stream = client->Open(ClipConfig(TestClip()), got.Callbacks());
    EXPECT_EQ(stream->Wait().error_code(), grpc::StatusCode::UNAUTHENTICATED) << "token '" << token << "'";
    EXPECT_TRUE(got.results().empty());
  }
  auto client = Connect(server(), "s3cret-kiosk");
  auto assets = client->ListAssets();
  ASSERT_TRUE(assets.ok()) << assets.status();
  EXPECT_GT(assets->assets_size(), 0);
  Collector got;
  auto stream = client->Open(ClipConfig(TestClip()), got.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  stream->Send(MakeFrame(1, TestClip().jpegs[0]));
  ASSERT_TRUE(got.WaitFor(1));
  stream->CloseSend();
  EXPECT_TRUE(stream->Wait().ok());
  EXPECT_EQ(server().Stop(), 0);
}

// The server's metric `name` (a counter or gauge without labels, or with `labels` as
// written in the exposition, e.g. `{limit="per_token"}`); -1 when absent.
double MetricValue(const ServerProcess& server, const std::string& name, const std::string& labels = "") {
  httplib::Client http("127.0.0.1", server.http_port());
  auto m = http.Get("/metrics");
  if (!m) return -1;
  const std::string key = "\n" + name + labels + " ";
  const size_t at = m->body.find(key);
  return at == std::string::npos ? -1 : std::stod(m->body.substr(at + key.size()));
}

// Sends `jpeg` as frame 1 of a session that has had no frame yet, and expects it served.
void ExpectServed(client::TryOnStream* stream, Collector* got, const std::string& jpeg) {
  ASSERT_TRUE(stream->Send(MakeFrame(1, jpeg)));
  ASSERT_TRUE(got->WaitFor(1));
  EXPECT_EQ(got->results()[0].status().code(), v1::FRAME_OK);
}

// Fairness between clients, with the real server: sessions per bearer token and per peer
// address are bounded (RESOURCE_EXHAUSTED naming the limit, never the token), frames over
// a session's rate are dropped on arrival and counted, and no log line carries a token.
TEST_F(ServerE2E, PerTokenAndPerPeerLimitsAndAFastSenderIsRateLimited) {
  const std::string tokens = (std::filesystem::temp_directory_path() / "vton_e2e_fair_tokens.txt").string();
  const std::vector<std::string> token = {"tok-alpha-7f3a9c", "tok-bravo-52e1d0", "tok-charlie-9b44", "tok-delta-0c8e27"};
  {
    std::ofstream out(tokens);
    for (const auto& t : token) out << t << "\n";
  }
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-tokens", tokens, "--max-sessions-per-token", "1",
                                       "--max-sessions-per-peer", "3", "--max-fps", "10", "--log-level", "debug"}));
  const Clip& clip = TestClip();
  std::vector<std::unique_ptr<client::TryOnClient>> clients;
  for (const auto& t : token) clients.push_back(Connect(server(), t));
  Collector a, a2, b, c, d;
  auto sa = clients[0]->Open(ClipConfig(clip), a.Callbacks());
  ASSERT_TRUE(sa->WaitAccepted(10s));
  // The token's second session is over --max-sessions-per-token 1.
  const grpc::Status second = clients[0]->Open(ClipConfig(clip), a2.Callbacks())->Wait();
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << second.error_message();
  EXPECT_NE(second.error_message().find("--max-sessions-per-token"), std::string::npos) << second.error_message();
  EXPECT_EQ(second.error_message().find(token[0]), std::string::npos) << "the status names the token";
  // Other tokens are not held back by the first one's limit; the peer (127.0.0.1) may hold three.
  auto sb = clients[1]->Open(ClipConfig(clip), b.Callbacks());
  auto sc = clients[2]->Open(ClipConfig(clip), c.Callbacks());
  ASSERT_TRUE(sb->WaitAccepted(10s) && sc->WaitAccepted(10s));
  const grpc::Status fourth = clients[3]->Open(ClipConfig(clip), d.Callbacks())->Wait();
  EXPECT_EQ(fourth.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << fourth.error_message();
  EXPECT_NE(fourth.error_message().find("the peer 127.0.0.1 holds its maximum of 3"), std::string::npos)
      << fourth.error_message();
  EXPECT_EQ(MetricValue(server(), "vton_sessions_refused_total", "{limit=\"per_token\"}"), 1);
  EXPECT_EQ(MetricValue(server(), "vton_sessions_refused_total", "{limit=\"per_peer\"}"), 1);
  // A session's end frees its place: the fourth token gets in once the third leaves.
  sc->CloseSend();
  EXPECT_TRUE(sc->Wait().ok());
  Collector d2;
  auto sd = clients[3]->Open(ClipConfig(clip), d2.Callbacks());
  ASSERT_TRUE(sd->WaitAccepted(10s));

  // 100 frames at 250 frames/s against --max-fps 10: a burst of ten frames, then one a
  // tenth of a second. Whatever the machine's speed, no more frames are processed than
  // the bucket allowed over the time they took to arrive, and every other frame is counted.
  const int sent = 100;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < sent; ++i) {
    ASSERT_TRUE(sa->Send(MakeFrame(i + 1, clip.jpegs[i % clip.jpegs.size()], 250)));
    std::this_thread::sleep_for(4ms);
  }
  sa->CloseSend();
  ASSERT_TRUE(sa->Wait().ok());
  const double took_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const auto results = a.results();
  ASSERT_FALSE(results.empty());
  EXPECT_LE(results.size(), 10 + 10 * took_s + 1) << "served " << results.size() << " frames in " << took_s << " s";
  // Every frame is answered or counted dropped (the last ones may all be over the rate,
  // after the last result: the server's counters have them). Only this session sent frames.
  const double dropped = MetricValue(server(), "vton_frames_dropped_total");
  EXPECT_EQ(dropped + results.size(), sent);
  const double limited = MetricValue(server(), "vton_frames_rate_limited_total");
  EXPECT_GE(limited, sent - (10 + 10 * took_s + 1));
  EXPECT_LE(limited, dropped);
  // The other sessions were served as usual.
  ExpectServed(sb.get(), &b, clip.jpegs[0]);
  sb->CloseSend();
  sd->CloseSend();
  EXPECT_TRUE(sb->Wait().ok());
  EXPECT_TRUE(sd->Wait().ok());
  // A wrong token is refused; neither it nor any accepted one appears in the log (debug level).
  auto wrong = Connect(server(), "tok-wrong-31d7aa");
  Collector w;
  EXPECT_EQ(wrong->Open(ClipConfig(clip), w.Callbacks())->Wait().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(server().Stop(), 0);
  ASSERT_NE(server().log().find("session"), std::string::npos) << "the debug log has no session line:\n" << server().log();
  for (const std::string& t : {token[0], token[1], token[2], token[3], std::string("tok-wrong-31d7aa")}) {
    EXPECT_EQ(server().log().find(t), std::string::npos) << "the log carries the token " << t;
  }
}

// A client that stops reading its results (a frozen app, a hostile peer) holds only its
// own session: its results wait in the HTTP/2 window and then in the session's single
// write, its newer frames are dropped and counted, a session beside it is served in
// lockstep, and when it leaves its slot is free again.
TEST_F(ServerE2E, AReaderThatStopsReadingHoldsOnlyItsOwnSession) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--max-sessions", "2", "--max-fps", "0"}));
  const Clip& clip = TestClip();
  // A small, fixed receive window (no BDP probing), as a phone on a slow link would have.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 64 * 1024);
  auto channel = grpc::CreateCustomChannel(server().target(), grpc::InsecureChannelCredentials(), args);
  auto stub = v1::TryOn::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + 60s);  // a regression fails, not hangs
  auto stuck = stub->Session(&context);
  v1::ClientMessage config;
  *config.mutable_config() = ClipConfig(clip);
  // Large results (the server renders the frame), so that the stream's window fills soon.
  config.mutable_config()->mutable_outputs()->set_rendered_frame(true);
  ASSERT_TRUE(stuck->Write(config));
  // Send frames and never read: the server's writes to this stream stall.
  int sent = 0;
  auto send_frames = [&](int n) {
    for (int i = 0; i < n; ++i, ++sent) {
      v1::ClientMessage m;
      *m.mutable_frame() = MakeFrame(sent + 1, clip.jpegs[sent % clip.jpegs.size()]);
      ASSERT_TRUE(stuck->Write(m)) << "frame " << sent + 1;
      std::this_thread::sleep_for(5ms);
    }
    for (int i = 0; i < 250 && MetricValue(server(), "vton_frames_received_total") < sent; ++i) {
      std::this_thread::sleep_for(20ms);
    }
    ASSERT_EQ(MetricValue(server(), "vton_frames_received_total"), sent);
  };
  send_frames(300);
  // The server is stalled on this stream: 100 more frames arrive, and not one result
  // leaves for them; they are dropped and counted (the flow holds one in flight, one queued).
  const double written = MetricValue(server(), "vton_results_sent_total");
  const double dropped = MetricValue(server(), "vton_frames_dropped_total");
  send_frames(100);
  EXPECT_EQ(MetricValue(server(), "vton_results_sent_total"), written);
  EXPECT_GE(MetricValue(server(), "vton_frames_dropped_total"), dropped + 99);
  std::printf("a reader that stopped reading: %.0f results written to it, then none for 100 more frames\n", written);
  // A session beside it is served frame by frame.
  auto client = Connect(server());
  Collector other;
  auto s = client->Open(ClipConfig(clip), other.Callbacks());
  ASSERT_TRUE(s->WaitAccepted(10s));
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(s->Send(MakeFrame(i + 1, clip.jpegs[i])));
    ASSERT_TRUE(other.WaitFor(i + 1)) << "frame " << i + 1;
    EXPECT_EQ(other.results()[i].status().code(), v1::FRAME_OK);
  }
  s->CloseSend();
  EXPECT_TRUE(s->Wait().ok());
  // The stuck client leaves: its session ends and its slot is free.
  context.TryCancel();
  stuck->Finish();
  for (int i = 0; i < 250 && MetricValue(server(), "vton_sessions") > 0; ++i) std::this_thread::sleep_for(20ms);
  EXPECT_EQ(MetricValue(server(), "vton_sessions"), 0);
  Collector again;
  auto s2 = client->Open(ClipConfig(clip), again.Callbacks());
  ASSERT_TRUE(s2->WaitAccepted(10s));
  s2->CloseSend();
  EXPECT_TRUE(s2->Wait().ok());
  EXPECT_EQ(server().Stop(), 0);
}

TEST_F(ServerE2E, LimitsOnSessionsAndIdleStreams) {
  ASSERT_NO_FATAL_FAILURE(Start({"--max-sessions", "2", "--idle-timeout-s", "1"}));
  Collector a, b, c;
  auto s1 = client().Open(ClipConfig(TestClip()), a.Callbacks());
  auto s2 = client().Open(ClipConfig(TestClip()), b.Callbacks());
  ASSERT_TRUE(s1->WaitAccepted(10s) && s2->WaitAccepted(10s));
  auto s3 = client().Open(ClipConfig(TestClip()), c.Callbacks());
  const grpc::Status refused = s3->Wait();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  // Neither of the two sends anything: the idle timeout ends them.
  const grpc::Status idle = s1->Wait();
  EXPECT_EQ(idle.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << idle.error_message();
  EXPECT_NE(idle.error_message().find("idle timeout"), std::string::npos);
  s2->Wait();
  EXPECT_EQ(server().Stop(), 0);
}

// Streams that open and send nothing (a client's bug, or a denial of service) hold no
// session slot and end with DEADLINE_EXCEEDED after the config timeout; real sessions
// beside them are admitted and served; when the pool of streams waiting for their
// config is full, one more is refused at once.
TEST_F(ServerE2E, SilentStreamsHoldNoSessionSlotAndEndAtTheConfigTimeout) {
  ASSERT_NO_FATAL_FAILURE(
      StartServer({"--max-sessions", "2", "--max-pending-sessions", "8", "--config-timeout-s", "1.5"}));
  auto channel = grpc::CreateChannel(server().target(), grpc::InsecureChannelCredentials());
  auto stub = v1::TryOn::NewStub(channel);
  struct Silent {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<v1::ClientMessage, v1::ServerMessage>> stream;
  };
  std::vector<std::unique_ptr<Silent>> silent;
  auto open_silent = [&] {
    auto s = std::make_unique<Silent>();
    s->context.set_wait_for_ready(true);
    s->context.set_deadline(std::chrono::system_clock::now() + 15s);  // a regression fails, not hangs
    s->stream = stub->Session(&s->context);
    silent.push_back(std::move(s));
  };
  // The server's gauge of open streams, configured or not.
  auto open_streams = [&] { return static_cast<int>(MetricValue(server(), "vton_sessions")); };
  // More than max-sessions, and room left in the pool for the two real streams below until
  // their configs arrive.
  for (int i = 0; i < 6; ++i) open_silent();
  // Let the server see them (a stream exists for it once its headers arrive).
  for (int i = 0; i < 250 && open_streams() < 6; ++i) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(open_streams(), 6);
  // Two real sessions are still admitted and served beside the six.
  auto client = Connect(server());
  const Clip& clip = TestClip();
  Collector a, b;
  auto s1 = client->Open(ClipConfig(clip), a.Callbacks());
  auto s2 = client->Open(ClipConfig(clip), b.Callbacks());
  ASSERT_TRUE(s1->WaitAccepted(10s) && s2->WaitAccepted(10s));
  ASSERT_TRUE(s1->Send(MakeFrame(1, clip.jpegs[0])));
  ASSERT_TRUE(a.WaitFor(1));
  EXPECT_EQ(a.results()[0].status().code(), v1::FRAME_OK);
  // A third configured session is over max-sessions: the slots are the configured ones.
  Collector c;
  auto s3 = client->Open(ClipConfig(clip), c.Callbacks());
  const grpc::Status refused = s3->Wait();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("maximum of 2 sessions"), std::string::npos) << refused.error_message();
  // Every silent stream ends with DEADLINE_EXCEEDED naming the config timeout.
  for (auto& q : silent) {
    v1::ServerMessage m;
    while (q->stream->Read(&m)) {
    }
    const grpc::Status st = q->stream->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
    EXPECT_NE(st.error_message().find("no SessionConfig within 1.5 s"), std::string::npos) << st.error_message();
  }
  silent.clear();
  // Every ended stream leaves the server's registry: only the two real sessions stay open.
  for (int i = 0; i < 250 && open_streams() > 2; ++i) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(open_streams(), 2);
  // The pool: eight silent streams fill it, a ninth is refused at once.
  for (int i = 0; i < 9; ++i) open_silent();
  v1::ServerMessage m;
  int refused_now = 0, timed_out = 0;
  for (auto& q : silent) {
    while (q->stream->Read(&m)) {
    }
    const grpc::Status st = q->stream->Finish();
    if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
      ++refused_now;
      EXPECT_NE(st.error_message().find("have not sent their SessionConfig"), std::string::npos) << st.error_message();
    }
    timed_out += st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
  }
  EXPECT_EQ(refused_now, 1);
  EXPECT_EQ(timed_out, 8);
  // The real sessions were not disturbed.
  ExpectServed(s2.get(), &b, clip.jpegs[1]);
  s1->CloseSend();
  s2->CloseSend();
  EXPECT_TRUE(s1->Wait().ok());
  EXPECT_TRUE(s2->Wait().ok());
  EXPECT_EQ(server().Stop(), 0);
}

// Both output modes: masks in frame pixels (RLE and PNG), and the frame rendered on the
// server (a JPEG of the asked size that differs from the input where the shoes are).
TEST_F(ServerE2E, MasksAndServerRenderedFrames) {
  ASSERT_NO_FATAL_FAILURE(Start());
  const Clip& clip = TestClip();
  for (auto encoding : {v1::MASK_ENCODING_RLE, v1::MASK_ENCODING_PNG}) {
    v1::SessionConfig config = ClipConfig(clip);
    config.mutable_outputs()->set_leg_mask(true);
    config.mutable_outputs()->set_rendered_frame(true);
    config.mutable_outputs()->set_mask_encoding(encoding);
    config.set_shoe_asset_id("canonical");
    config.mutable_render()->set_width(320);
    config.mutable_render()->set_height(240);
    Collector got;
    auto stream = client().Open(config, got.Callbacks());
    ASSERT_TRUE(stream->WaitAccepted(10s));
    for (int i = 0; i < 3; ++i) {
      stream->Send(MakeFrame(i + 1, clip.jpegs[i]));
      ASSERT_TRUE(got.WaitFor(i + 1));
    }
    stream->CloseSend();
    ASSERT_TRUE(stream->Wait().ok());
    const v1::Result r = got.results().back();
    ASSERT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
    ASSERT_GT(r.shoes_size(), 0);
    for (const auto& shoe : r.shoes()) {
      ASSERT_TRUE(shoe.has_leg_mask());
      auto mask = client::DecodeLegMask(shoe.leg_mask());
      ASSERT_TRUE(mask.ok()) << mask.status();
      EXPECT_EQ(mask->cols, 640);
      EXPECT_EQ(mask->rows, 480);
      EXPECT_EQ(encoding == v1::MASK_ENCODING_PNG, !shoe.leg_mask().png().empty());
    }
    const std::vector<uchar> bytes(r.rendered_jpeg().begin(), r.rendered_jpeg().end());
    cv::Mat rendered = cv::imdecode(bytes, cv::IMREAD_COLOR);
    ASSERT_FALSE(rendered.empty());
    EXPECT_EQ(rendered.cols, 320);
    EXPECT_EQ(rendered.rows, 240);
    EXPECT_GT(r.timings().render_us(), 0u);
    cv::Mat input;
    cv::resize(clip.decoded[2], input, rendered.size(), 0, 0, cv::INTER_AREA);
    cv::Mat diff;
    cv::absdiff(rendered, input, diff);
    cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
    EXPECT_GT(cv::countNonZero(diff > 40), 200) << "the rendered frame shows no shoe";
  }
  EXPECT_EQ(server().Stop(), 0);
}

// TLS: a self-signed certificate (made here with openssl) for "localhost"; a client that
// trusts it gets the catalog, a plaintext client does not get through.
TEST(ServerTls, ServesOverTlsAndRefusesPlaintext) {
  const auto dir = std::filesystem::temp_directory_path() / "vton_e2e_tls";
  std::filesystem::create_directories(dir);
  const std::string key = (dir / "server.key").string(), cert = (dir / "server.crt").string();
  const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=localhost -addext "
                          "subjectAltName=DNS:localhost -keyout " + key + " -out " + cert + " 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  ServerProcess server({"--tls-cert", cert, "--tls-key", key});
  ASSERT_TRUE(server.ok()) << server.log();
  EXPECT_NE(server.log().find("(TLS)"), std::string::npos);
  std::ifstream in(cert);
  client::ClientOptions tls;
  tls.target = server.target();
  tls.tls = true;
  tls.tls_root_certs_pem.assign(std::istreambuf_iterator<char>(in), {});
  tls.tls_server_name = "localhost";
  auto secure = client::TryOnClient::Connect(tls);
  ASSERT_TRUE(secure.ok());
  auto assets = (*secure)->ListAssets();
  ASSERT_TRUE(assets.ok()) << assets.status();
  EXPECT_GT(assets->assets_size(), 0);
  client::ClientOptions plain;
  plain.target = server.target();
  auto insecure = client::TryOnClient::Connect(plain);
  ASSERT_TRUE(insecure.ok());
  EXPECT_EQ((*insecure)->ListAssets(std::chrono::seconds(3)).status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(server.Stop(), 0);
}

// The documented YAML file starts the server (flags win over it: the test's --listen);
// an unknown key or a bad value is refused with exit status 2.
TEST(ServerConfigFile, TheDocumentedFileWorksAndBadKeysAreRefused) {
  ServerProcess documented({"--config", VTON_SOURCE_DIR "/deploy/vton-server.yaml"});
  ASSERT_TRUE(documented.ok()) << documented.log();
  EXPECT_EQ(documented.Stop(), 0);
  const auto dir = std::filesystem::temp_directory_path();
  for (const std::string body : {"max-sessions: 3\nbogus-key: 1\n", "max-sessions: many\n", "[1, 2]\n"}) {
    const std::string path = (dir / "vton_e2e_bad.yaml").string();
    std::ofstream(path) << body;
    ServerProcess bad({"--config", path});
    EXPECT_FALSE(bad.ok()) << body;
    EXPECT_EQ(bad.Stop(), 2) << body;
  }
}

// SIGTERM: /readyz turns 503, open streams end with UNAVAILABLE after their frame in
// flight (the client library's cue to reconnect), and the process exits 0.
TEST_F(ServerE2E, SigtermDrainsCleanly) {
  ASSERT_NO_FATAL_FAILURE(StartServer());
  httplib::Client http("127.0.0.1", server().http_port());
  auto ready = http.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
  EXPECT_EQ(http.Get("/healthz")->status, 200);
  auto client = Connect(server());
  Collector got;
  auto stream = client->Open(ClipConfig(TestClip()), got.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  stream->Send(MakeFrame(1, TestClip().jpegs[0]));
  ASSERT_TRUE(got.WaitFor(1));
  std::atomic<bool> sending{true};
  std::thread sender([&] {
    for (uint64_t i = 2; sending && stream->Send(MakeFrame(i, TestClip().jpegs[i % 30])); ++i) std::this_thread::sleep_for(30ms);
  });
  std::this_thread::sleep_for(200ms);
  kill(server().pid(), SIGTERM);
  const grpc::Status end = stream->Wait();
  sending = false;
  sender.join();
  EXPECT_EQ(end.error_code(), grpc::StatusCode::UNAVAILABLE) << end.error_message();
  EXPECT_TRUE(client::TryOnClient::ShouldReconnect(end));
  for (const auto& r : got.results()) EXPECT_EQ(r.status().code(), v1::FRAME_OK);
  EXPECT_EQ(server().Stop(SIGTERM), 0) << server().log();
  EXPECT_NE(server().log().find("every stream ended cleanly"), std::string::npos) << server().log();
}

}  // namespace
}  // namespace vton
