// vton-client: tries the service on a video, an image folder or a camera.
//
//   vton-client --input clip.mp4 [--server 127.0.0.1:50051] [--mode pose|render|both]
//               [--asset ID --variant ID] [--out PREFIX] [--resize WxH] [--jpeg-quality Q]
//
// It streams the frames at their frame rate through the client library (one session),
// and writes PREFIX_client.mp4 (mode pose: the shoe drawn here, through render/, from
// the returned poses and leg masks) and/or PREFIX_server.mp4 (mode render: the frames the
// server rendered). At the end it prints a latency summary. `vton-client --help` lists
// every flag.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <fstream>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <opencv2/highgui.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <random>
#include <thread>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

#include "client/leg_mask.h"
#include "client/tryon_client.h"
#include "client/tryon_session.h"
#include "render/catalog.h"
#include "render/compositor.h"
#include "render/egl_context.h"

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

struct Args {
  std::string server = "127.0.0.1:50051", token, tls_root, input, out = "tryon", mode = "both";
  std::string asset = "canonical", variant, resize, catalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json";
  bool tls = false, list_assets = false, reconnect = true, window = false;
  std::string display;  // "": matched for files and folders, newest for a camera
  int reconnect_attempts = 10;
  double fps = 30, hfov = 60;
  int jpeg_quality = 85, max_frames = 0;
};

// Frames of a video file, an image folder (sorted), or a camera (/dev/videoN or N).
class FrameSource {
 public:
  bool Open(const std::string& input, double folder_fps, std::string* error) {
    if (fs::is_directory(input)) {
      for (const auto& e : fs::directory_iterator(input)) {
        const std::string ext = e.path().extension().string();
        if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") files_.push_back(e.path().string());
      }
      std::sort(files_.begin(), files_.end());
      fps_ = folder_fps;
      if (files_.empty()) *error = "--input = '" + input + "': no .jpg or .png in the folder";
      return !files_.empty();
    }
    const bool camera = input.rfind("/dev/video", 0) == 0 || std::all_of(input.begin(), input.end(), ::isdigit);
    if (camera) {
      cap_.open(std::all_of(input.begin(), input.end(), ::isdigit) ? std::stoi(input) : std::stoi(input.substr(10)),
                cv::CAP_V4L2);
      live_ = true;
    } else {
      cap_.open(input);
    }
    if (!cap_.isOpened()) {
      *error = "--input = '" + input + "': cannot open it as a video, an image folder or a camera";
      return false;
    }
    fps_ = cap_.get(cv::CAP_PROP_FPS) > 1 ? cap_.get(cv::CAP_PROP_FPS) : folder_fps;
    return true;
  }
  bool Next(cv::Mat* frame) {
    if (!files_.empty()) {
      if (index_ >= files_.size()) return false;
      *frame = cv::imread(files_[index_++], cv::IMREAD_COLOR);
      return !frame->empty();
    }
    return cap_.read(*frame) && !frame->empty();
  }
  double fps() const { return fps_; }
  bool live() const { return live_; }

 private:
  std::vector<std::string> files_;
  size_t index_ = 0;
  cv::VideoCapture cap_;
  double fps_ = 30;
  bool live_ = false;
};

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p / 100.0 * v.size()))];
}

// The pose a result gives, moved on by its velocity over dt seconds (paper's filter
// velocity: R' = exp(w dt) R, t' = t + v dt).
vton::core::geometry::Rigid3d PoseAt(const vton::v1::Shoe& s, double dt_s) {
  const auto& q = s.cam_from_model().rotation();
  const auto& t = s.cam_from_model().translation();
  vton::core::geometry::Rigid3d pose;
  pose.rotation = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized();
  pose.translation = Eigen::Vector3d(t.x(), t.y(), t.z());
  if (dt_s != 0) {
    const Eigen::Vector3d w(s.angular_velocity().x(), s.angular_velocity().y(), s.angular_velocity().z());
    const Eigen::Vector3d v(s.linear_velocity().x(), s.linear_velocity().y(), s.linear_velocity().z());
    if (w.norm() > 0) pose.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(w.norm() * dt_s, w.normalized())) * pose.rotation;
    pose.translation += v * dt_s;
  }
  return pose;
}


// Reads the flags into `a`; returns an exit code when the program should end here
// (--help: 0, a bad flag: 2).
std::optional<int> ParseArgs(int argc, char** argv, Args* a) {
  CLI::App app{"vton-client: streams a video, image folder or camera to vton-server and writes try-on videos."};
  app.add_option("--server", a->server, "vton-server address host:port")->capture_default_str();
  app.add_option("--token", a->token, "bearer token, when the server asks for one");
  app.add_flag("--tls", a->tls, "connect with TLS");
  app.add_option("--tls-root", a->tls_root, "PEM file of trusted roots (default: the system's)")->check(CLI::ExistingFile);
  app.add_flag("--list-assets", a->list_assets, "print the server's shoe catalog and exit");
  app.add_option("--input", a->input, "video file, image folder, or camera (/dev/video0 or 0)");
  app.add_option("--fps", a->fps, "frame rate of an image folder")->capture_default_str()->check(CLI::Range(1.0, 240.0));
  app.add_option("--hfov", a->hfov, "camera's horizontal field of view, degrees")->capture_default_str()
      ->check(CLI::Range(10.0, 170.0));
  app.add_option("--resize", a->resize, "send frames resized to WxH (e.g. 640x480)");
  app.add_option("--jpeg-quality", a->jpeg_quality, "JPEG quality of the frames sent")->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("--mode", a->mode, "pose: draw here from poses and masks; render: the server draws; both")
      ->capture_default_str()->check(CLI::IsMember({"pose", "render", "both"}));
  app.add_option("--asset", a->asset, "catalog shoe (see --list-assets)")->capture_default_str();
  app.add_option("--variant", a->variant, "its colour variant (default: the asset's)");
  app.add_option("--catalog", a->catalog, "local catalog for mode pose")->capture_default_str()->check(CLI::ExistingFile);
  app.add_option("--out", a->out, "output prefix: PREFIX_client.mp4, PREFIX_server.mp4")->capture_default_str();
  app.add_option("--display", a->display, "mode pose: draw on the frame a result answers (matched) or on the newest "
                 "frame with the pose moved on by its velocity (newest); default: newest for a camera, else matched")
      ->check(CLI::IsMember({"matched", "newest"}));
  app.add_flag("--window", a->window, "also show the try-on in a window (needs a display)");
  app.add_option("--reconnect", a->reconnect, "reopen the session when the stream breaks (server restart, failover)")
      ->capture_default_str();
  app.add_option("--reconnect-attempts", a->reconnect_attempts, "tries before giving up (backoff 0.2 s doubling to 5 s)")
      ->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--max-frames", a->max_frames, "stop after this many frames (0 = all)")->check(CLI::NonNegativeNumber);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  return std::nullopt;
}

int ListAssets(vton::client::TryOnClient* client) {
  auto assets = client->ListAssets();
  if (!assets.ok()) {
    std::fprintf(stderr, "vton-client: ListAssets: %s\n", assets.status().ToString().c_str());
    return 1;
  }
  for (const auto& s : assets->assets()) {
    std::printf("%-26s %-28s variants:", s.id().c_str(), s.name().c_str());
    for (const auto& v : s.variants()) std::printf(" %s%s", v.id().c_str(), v.id() == s.default_variant() ? "*" : "");
    std::printf("\n");
  }
  return 0;
}

// What the session asks the server for.
vton::v1::SessionConfig MakeConfig(const Args& a, cv::Size size) {
  vton::v1::SessionConfig config;
  config.set_frame_width(size.width);
  config.set_frame_height(size.height);
  config.set_horizontal_fov_deg(a.hfov);
  config.mutable_outputs()->set_pose(true);
  config.mutable_outputs()->set_leg_mask(a.mode != "render");
  config.mutable_outputs()->set_rendered_frame(a.mode != "pose");
  config.set_shoe_asset_id(a.asset);
  config.set_shoe_variant(a.variant);
  config.set_client_name("vton-client");
  return config;
}

// What the results become: the try-on drawn here from poses and leg masks (mode pose, the
// same compositor as the server's) and the server's rendered frames, each into its mp4
// (and a window), plus the latency and stage figures of the summary. The frames sent wait
// here, by sequence, for the result that answers them.
class TryOnOutput {
 public:
  static absl::StatusOr<std::unique_ptr<TryOnOutput>> Create(const Args& a, cv::Size size) {
    std::unique_ptr<TryOnOutput> o(new TryOnOutput(a, size));
    if (o->want_pose_) {
      auto ctx = vton::render::EglContext::Create();
      auto catalog = ctx.ok() ? vton::render::LoadShoeCatalog(a.catalog) : ctx.status();
      auto comp = catalog.ok() ? vton::render::TryOnCompositor::Create(*catalog) : catalog.status();
      if (!comp.ok()) {
        return absl::Status(comp.status().code(),
                            absl::StrCat("mode pose needs local rendering: ", comp.status().ToString()));
      }
      o->egl_ = std::move(*ctx);
      o->compositor_ = std::move(*comp);
    }
    return o;
  }
  // Once the session is accepted: its camera and rendered size, and the mp4 files.
  absl::Status Start(const vton::v1::SessionAccepted& accepted, double fps) {
    accepted_ = accepted;
    const auto& ek = accepted.intrinsics();
    k_ = {ek.fx(), ek.fy(), ek.cx(), ek.cy(), size_.width, size_.height};
    if (want_pose_) client_video_.open(client_path(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, size_);
    if (want_render_) {
      const auto& r = accepted.effective_config().render();
      server_video_.open(server_path(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(r.width(), r.height()));
    }
    if ((want_pose_ && !client_video_.isOpened()) || (want_render_ && !server_video_.isOpened())) {
      return absl::InvalidArgumentError(absl::StrCat("--out = '", a_.out, "': cannot write the mp4 files"));
    }
    return absl::OkStatus();
  }
  void Sent(uint64_t sequence, const cv::Mat& frame, Clock::time_point due) { sent_[sequence] = {frame.clone(), due}; }
  void Handle(const vton::v1::Result& r);
  void Finish() {
    client_video_.release();
    server_video_.release();
  }
  void PrintSummary(uint64_t frames_sent, double seconds, const vton::client::TryOnSession& session,
                    const grpc::Status& final_status) const;
  uint64_t results() const { return results_; }
  double median_latency_ms() const { return Percentile(latency_ms_, 50); }
  std::string client_path() const { return a_.out + "_client.mp4"; }
  std::string server_path() const { return a_.out + "_server.mp4"; }

 private:
  TryOnOutput(const Args& a, cv::Size size)
      : a_(a), size_(size), want_pose_(a.mode != "render"), want_render_(a.mode != "pose") {}
  // The try-on of one result drawn here: on the frame it answers (--display matched), or
  // on the newest frame with the pose moved on by its velocity over that frame's age.
  void Draw(const vton::v1::Result& r, const cv::Mat& answered, double dt_s);

  const Args a_;
  const cv::Size size_;
  const bool want_pose_, want_render_;
  std::unique_ptr<vton::render::EglContext> egl_;
  std::unique_ptr<vton::render::TryOnCompositor> compositor_;
  vton::v1::SessionAccepted accepted_;
  vton::core::geometry::Intrinsics k_;
  cv::VideoWriter client_video_, server_video_;
  std::map<uint64_t, std::pair<cv::Mat, Clock::time_point>> sent_;  // by sequence: the frame and when it was due
  std::vector<double> latency_ms_;
  std::map<std::string, std::vector<double>> stage_ms_;
  uint64_t results_ = 0, shown_ = 0, errors_ = 0;
};

void TryOnOutput::Handle(const vton::v1::Result& r) {
  const auto now = Clock::now();
  ++results_;
  auto it = sent_.find(r.sequence());
  if (it == sent_.end()) return;
  latency_ms_.push_back(std::chrono::duration<double, std::milli>(now - it->second.second).count());
  const auto& t = r.timings();
  for (auto [name, us] : {std::pair{"decode", t.decode_us()}, {"detect", t.detect_us()}, {"classify", t.classify_us()},
                          {"keypoints", t.keypoints_us()}, {"pose", t.pose_us()}, {"render", t.render_us()},
                          {"encode", t.encode_us()}, {"total", t.total_us()}}) {
    stage_ms_[name].push_back(us / 1000.0);
  }
  if (r.status().code() != vton::v1::FRAME_OK) {
    ++errors_;
    std::fprintf(stderr, "vton-client: frame %llu: %s\n", static_cast<unsigned long long>(r.sequence()),
                 r.status().message().c_str());
  }
  // The newest frame's age relative to the one this result answers (client clock).
  const double dt_s = std::chrono::duration<double>(sent_.rbegin()->second.second - it->second.second).count();
  if (want_pose_) Draw(r, it->second.first, dt_s);
  if (want_render_ && !r.rendered_jpeg().empty()) {
    const std::vector<uchar> bytes(r.rendered_jpeg().begin(), r.rendered_jpeg().end());
    cv::Mat img = cv::imdecode(bytes, cv::IMREAD_COLOR);
    if (!img.empty()) server_video_.write(img);
  }
  sent_.erase(sent_.begin(), std::next(it));  // older frames will get no result (dropped)
}

void TryOnOutput::Draw(const vton::v1::Result& r, const cv::Mat& answered, double dt_s) {
  const bool newest = a_.display == "newest";
  std::vector<vton::render::ShoeToDraw> draw;
  cv::Mat legs = cv::Mat::zeros(size_, CV_8U);
  for (const auto& s : r.shoes()) {
    if (s.has_leg_mask()) {
      if (auto m = vton::client::DecodeLegMask(s.leg_mask()); m.ok()) legs |= *m;
    }
    if (s.display() != vton::v1::POSE_DISPLAY_SHOWN && s.display() != vton::v1::POSE_DISPLAY_HELD) continue;
    ++shown_;
    draw.push_back({accepted_.effective_config().shoe_asset_id(), accepted_.effective_config().shoe_variant(),
                    s.side() == vton::v1::SIDE_RIGHT ? vton::core::shoe::Side::kRight : vton::core::shoe::Side::kLeft,
                    PoseAt(s, newest ? dt_s : 0.0)});
  }
  const cv::Mat& background = newest ? sent_.rbegin()->second.first : answered;
  auto composed = compositor_->Composite(background, k_, draw, legs);
  const cv::Mat& shown_frame = composed.ok() ? *composed : background;
  if (client_video_.isOpened()) client_video_.write(shown_frame);
  if (a_.window) {
    cv::imshow("vton-client", shown_frame);
    cv::waitKey(1);
  }
}

void TryOnOutput::PrintSummary(uint64_t frames_sent, double seconds, const vton::client::TryOnSession& session,
                               const grpc::Status& final_status) const {
  std::printf("\nvton-client summary (%s)\n", final_status.ok() ? "stream ended OK" : final_status.error_message().c_str());
  std::printf("  frames sent %llu, results %llu (%.1f frames/s), dropped by the server %llu, skipped by the client %llu, "
              "errors %llu, reconnects %llu\n",
              static_cast<unsigned long long>(frames_sent), static_cast<unsigned long long>(results_), results_ / seconds,
              static_cast<unsigned long long>(session.frames_dropped()),
              static_cast<unsigned long long>(session.frames_skipped()), static_cast<unsigned long long>(errors_),
              static_cast<unsigned long long>(session.reconnects()));
  std::printf("  latency (frame due -> result here): p50 %.1f ms, p90 %.1f ms, p99 %.1f ms, max %.1f ms\n",
              Percentile(latency_ms_, 50), Percentile(latency_ms_, 90), Percentile(latency_ms_, 99),
              Percentile(latency_ms_, 100));
  std::printf("  server time per frame, median ms:");
  for (const char* s : {"decode", "detect", "classify", "keypoints", "pose", "render", "encode", "total"}) {
    auto it = stage_ms_.find(s);
    std::printf(" %s %.2f", s, Percentile(it == stage_ms_.end() ? std::vector<double>{} : it->second, 50));
  }
  std::printf("\n  shoes drawn: %llu\n", static_cast<unsigned long long>(shown_));
  if (want_pose_) std::printf("  wrote %s (drawn here from poses and leg masks)\n", client_path().c_str());
  if (want_render_) std::printf("  wrote %s (rendered by the server)\n", server_path().c_str());
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (auto code = ParseArgs(argc, argv, &a)) return *code;

  vton::client::ClientOptions co;
  co.target = a.server;
  co.bearer_token = a.token;
  co.tls = a.tls;
  if (!a.tls_root.empty()) {
    std::ifstream in(a.tls_root);
    co.tls_root_certs_pem.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto client = vton::client::TryOnClient::Connect(co);
  if (!client.ok()) {
    std::fprintf(stderr, "vton-client: %s\n", std::string(client.status().message()).c_str());
    return 2;
  }
  if (a.list_assets) return ListAssets(client->get());
  if (a.input.empty()) {
    std::fprintf(stderr, "vton-client: --input is required (a video, an image folder or a camera)\n");
    return 2;
  }
  FrameSource source;
  std::string error;
  if (!source.Open(a.input, a.fps, &error)) {
    std::fprintf(stderr, "vton-client: %s\n", error.c_str());
    return 2;
  }
  if (a.display.empty()) a.display = source.live() ? "newest" : "matched";
  if (a.window && !std::getenv("DISPLAY") && !std::getenv("WAYLAND_DISPLAY")) {
    std::fprintf(stderr, "vton-client: --window: no display here (DISPLAY is not set); write the mp4 instead\n");
    return 2;
  }
  cv::Mat frame;
  if (!source.Next(&frame)) {
    std::fprintf(stderr, "vton-client: --input = '%s': no frame in it\n", a.input.c_str());
    return 2;
  }
  cv::Size size = frame.size();
  if (!a.resize.empty()) {
    int w = 0, h = 0;
    if (std::sscanf(a.resize.c_str(), "%dx%d", &w, &h) != 2 || w < 32 || h < 32) {
      std::fprintf(stderr, "vton-client: --resize = '%s': give WxH, each at least 32\n", a.resize.c_str());
      return 2;
    }
    size = cv::Size(w, h);
  }
  auto output = TryOnOutput::Create(a, size);
  if (!output.ok()) {
    std::fprintf(stderr, "vton-client: %s\n", std::string(output.status().message()).c_str());
    return 1;
  }

  // One session over as many streams as it takes: when one breaks (server restart,
  // failover, network), the session reopens it with the same config.
  vton::client::ReconnectPolicy policy;
  policy.enabled = a.reconnect;
  policy.max_attempts = a.reconnect_attempts;
  vton::client::TryOnSession::Events events;
  events.reconnecting = [](int attempt, int of, double wait_ms, const grpc::Status& why) {
    std::printf("vton-client: the stream ended (%s: %s); reconnecting in %.0f ms (attempt %d of %d)\n",
                absl::StatusCodeToString(static_cast<absl::StatusCode>(why.error_code())).c_str(),
                why.error_message().c_str(), wait_ms, attempt, of);
    std::fflush(stdout);
  };
  events.reconnected = [](double seconds, const vton::v1::SessionAccepted& accepted) {
    std::printf("vton-client: reconnected after %.1f s: session %s on %s, same config\n", seconds,
                accepted.session_id().c_str(), accepted.server_id().c_str());
    std::fflush(stdout);
  };
  auto session = vton::client::TryOnSession::Open(client->get(), MakeConfig(a, size), policy, events);
  if (!session.ok()) {
    std::fprintf(stderr, "vton-client: the server refused the session: %s (%s)\n",
                 std::string(session.status().message()).c_str(), absl::StatusCodeToString(session.status().code()).c_str());
    return 1;
  }
  const vton::v1::SessionAccepted& accepted = (*session)->accepted();
  std::printf("vton-client: session %s on %s, %dx%d at %.1f fps, mode %s, shoe %s/%s\n", accepted.session_id().c_str(),
              accepted.server_id().c_str(), size.width, size.height, source.fps(), a.mode.c_str(),
              accepted.effective_config().shoe_asset_id().c_str(), accepted.effective_config().shoe_variant().c_str());
  std::fflush(stdout);  // a supervisor (or the test) may wait for this line
  if (absl::Status s = (*output)->Start(accepted, source.fps()); !s.ok()) {
    std::fprintf(stderr, "vton-client: %s\n", std::string(s.message()).c_str());
    return 1;
  }

  // Frames at their frame rate (a camera's as they come); results handled here as they arrive.
  auto handle_results = [&](bool until_end) {
    for (const auto& r : (*session)->TakeResults(until_end)) (*output)->Handle(r);
  };
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / source.fps()));
  auto t0 = Clock::now();
  const auto t_start = t0;
  uint64_t seq = 0;
  auto last_print = t0;
  do {
    if (const auto ended = (*session)->Ended()) {
      handle_results(false);
      if (!a.reconnect || !vton::client::TryOnClient::ShouldReconnect(*ended)) break;
      if (!(*session)->Reconnect()) {
        std::fprintf(stderr, "vton-client: giving up: %s\n", (*session)->last_status().error_message().c_str());
        break;
      }
      t0 = Clock::now() - period * static_cast<int64_t>(seq);  // go on pacing from now
    }
    if (frame.size() != size) cv::resize(frame, frame, size, 0, 0, cv::INTER_AREA);
    const auto due = t0 + period * static_cast<int64_t>(seq);
    if (!source.live()) std::this_thread::sleep_until(due);
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, a.jpeg_quality});
    vton::v1::Frame f;
    f.set_sequence(++seq);
    f.set_capture_time_us(std::chrono::duration_cast<std::chrono::microseconds>(due - t0).count() + 1);
    f.set_jpeg(jpeg.data(), jpeg.size());
    (*output)->Sent(seq, frame, source.live() ? Clock::now() : due);
    (*session)->Send(std::move(f));  // false once the stream ended: the check above reconnects
    handle_results(false);
    if (Clock::now() - last_print > std::chrono::seconds(1)) {
      last_print = Clock::now();
      std::printf("vton-client: %llu frames sent, %llu results, median latency %.1f ms\n",
                  static_cast<unsigned long long>(seq), static_cast<unsigned long long>((*output)->results()),
                  (*output)->median_latency_ms());
      std::fflush(stdout);
    }
  } while ((a.max_frames == 0 || static_cast<int>(seq) < a.max_frames) && source.Next(&frame));
  (*session)->CloseSend();
  handle_results(true);
  const double seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  (*output)->Finish();
  const grpc::Status final_status = (*session)->Ended().value_or(grpc::Status::OK);
  (*output)->PrintSummary(seq, seconds, **session, final_status);
  return final_status.ok() && (*output)->results() > 0 ? 0 : 1;
}
