#pragma once

// What the end-to-end tests of the server share: the fixed synthetic clip of
// tools.synth_eval as JPEG bytes, its SessionConfig, frames, a result collector for the
// client library's streams, and a connected client.
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/tryon_client.h"
#include "core/evaluation/evaluation.h"
#include "tests/server/server_process.h"

namespace vton {

using namespace std::chrono_literals;

inline std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

// The clip's frames as JPEG bytes (quality 95), with its annotations.
struct Clip {
  core::dataset::Dataset data;
  std::vector<std::string> jpegs;
  std::vector<cv::Mat> decoded;  // what the server decodes from those bytes
};

inline const Clip& TestClip() {
  static const Clip* clip = [] {
    auto* c = new Clip();
    auto clips = core::evaluation::LoadClips(Env("VTON_EVAL_DATASET"));
    if (!clips.ok() || clips->empty()) return c;
    c->data = clips->front();
    for (const auto& im : c->data.images) {
      cv::Mat bgr = cv::imread((std::filesystem::path(c->data.root) / im.file).string(), cv::IMREAD_COLOR);
      std::vector<uchar> jpeg;
      cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95});
      c->jpegs.emplace_back(jpeg.begin(), jpeg.end());
      c->decoded.push_back(cv::imdecode(jpeg, cv::IMREAD_COLOR));
    }
    return c;
  }();
  return *clip;
}

inline v1::SessionConfig ClipConfig(const Clip& clip) {
  const auto& k = clip.data.images.front().intrinsics;
  v1::SessionConfig c;
  c.set_frame_width(k.width);
  c.set_frame_height(k.height);
  c.mutable_intrinsics()->set_fx(k.fx);
  c.mutable_intrinsics()->set_fy(k.fy);
  c.mutable_intrinsics()->set_cx(k.cx);
  c.mutable_intrinsics()->set_cy(k.cy);
  c.mutable_outputs()->set_pose(true);
  c.mutable_outputs()->set_keypoints(true);
  c.set_client_name("e2e-test");
  return c;
}

inline v1::Frame MakeFrame(uint64_t seq, std::string jpeg, double fps = 30) {
  v1::Frame f;
  f.set_sequence(seq);
  f.set_capture_time_us(static_cast<int64_t>(1'000'000 + seq * 1e6 / fps));
  f.set_jpeg(std::move(jpeg));
  return f;
}

// A stream whose results are collected; Next() waits for the next one.
class Collector {
 public:
  client::StreamCallbacks Callbacks() {
    return {[this](const v1::SessionAccepted& a) {
              std::lock_guard<std::mutex> l(mu_);
              accepted_ = a;
            },
            [this](v1::Result r) {
              std::lock_guard<std::mutex> l(mu_);
              results_.push_back(std::move(r));
              cv_.notify_all();
            },
            [this](const grpc::Status& s) {
              std::lock_guard<std::mutex> l(mu_);
              status_ = s;
              done_ = true;
              cv_.notify_all();
            }};
  }
  // Waits until `n` results have arrived (or the stream ended); whether they did.
  bool WaitFor(size_t n, std::chrono::milliseconds timeout = 20s) {
    std::unique_lock<std::mutex> l(mu_);
    return cv_.wait_for(l, timeout, [&] { return results_.size() >= n || done_; }) && results_.size() >= n;
  }
  std::vector<v1::Result> results() {
    std::lock_guard<std::mutex> l(mu_);
    return results_;
  }
  v1::SessionAccepted accepted() {
    std::lock_guard<std::mutex> l(mu_);
    return accepted_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<v1::Result> results_;
  v1::SessionAccepted accepted_;
  grpc::Status status_;
  bool done_ = false;
};

inline std::unique_ptr<client::TryOnClient> Connect(const testing::ServerProcess& server, const std::string& token = "") {
  client::ClientOptions o;
  o.target = server.target();
  o.bearer_token = token;
  auto c = client::TryOnClient::Connect(o);
  EXPECT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE((*c)->WaitConnected(10s));
  return std::move(*c);
}


}  // namespace vton
