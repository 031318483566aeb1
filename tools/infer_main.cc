// vton-infer: runs the frame pipeline (detector, side classifier, KeyPointLoc, PnP,
// temporal filters) on a folder of photos or a video and writes one JSON file; with
// --overlays, one PNG per frame showing the box, side, keypoints and the virtual shoe
// rendered over the real one (server-side try-on compositor, EGL).
//
//   vton-infer --images DIR | --video FILE --out results.json [--overlays OUTDIR]
//              [--models DIR] [--catalog FILE] [--hfov DEG | --intrinsics fx,fy,cx,cy]
//              [--sequence] [--asset ID] [--variant NAME] [--no-track] [--threshold S]
//              [--sheet FILE.jpg [--sheet-count N]] [--no-plausibility]
//
// Every shoe says whether its pose is drawn ("display": shown, held or hidden) and, when
// not, why ("rejection", core/pipeline/plausibility.h). --sheet writes a contact sheet of
// N overlays (default 24) spread evenly over the input: docs/real_overlays.jpg is one.
// --no-plausibility draws every pose PnP finds (to see what the rules keep off screen).
//
// Photos in a folder are unrelated by default (each starts a fresh session); --sequence
// treats them as consecutive frames at 30 fps. Without --intrinsics the camera is
// assumed to have a horizontal field of view of --hfov degrees (default 60, a phone's
// main camera), principal point at the centre.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/dataset/dataset.h"
#include "core/pipeline/frame_pipeline.h"
#include "render/catalog.h"
#include "render/compositor.h"
#include "render/egl_context.h"
#include "tools/flags.h"

namespace fs = std::filesystem;
using namespace vton;
using core::geometry::Intrinsics;

namespace {

struct Args {
  std::string images, video, out, overlays, models = VTON_SOURCE_DIR "/assets/models";
  std::string catalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json";
  std::string keypoints = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
  std::string asset = "materials_variants_shoe", variant;
  std::vector<double> intrinsics;  // fx, fy, cx, cy
  std::string sheet;
  std::string backend = core::inference::BackendName(core::inference::OnnxModelOptions().backend);
  int sheet_count = 24;
  double hfov = 60, threshold = -1;
  bool sequence = false, track = true, plausibility = true;
};

// Frames from a folder (sorted by name) or a video, one at a time.
class FrameSource {
 public:
  static absl::StatusOr<FrameSource> Open(const Args& a) {
    FrameSource s;
    if (!a.video.empty()) {
      s.video_.open(a.video);
      if (!s.video_.isOpened()) return absl::NotFoundError("--video = '" + a.video + "': cannot open it as a video");
      s.fps_ = s.video_.get(cv::CAP_PROP_FPS);
      if (!(s.fps_ > 0 && s.fps_ < 1000)) s.fps_ = 30;
      s.total_ = static_cast<int>(s.video_.get(cv::CAP_PROP_FRAME_COUNT));
      return s;
    }
    std::error_code ec;
    if (!fs::is_directory(a.images, ec)) return absl::NotFoundError("--images = '" + a.images + "' is not a folder");
    for (const auto& e : fs::directory_iterator(a.images)) {
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".bmp" || ext == ".webp") {
        s.files_.push_back(e.path().string());
      }
    }
    std::sort(s.files_.begin(), s.files_.end());
    if (s.files_.empty()) return absl::NotFoundError("--images = '" + a.images + "' holds no .jpg/.png/.bmp/.webp files");
    s.total_ = static_cast<int>(s.files_.size());
    return s;
  }
  // False at the end. name: the file name, or "frame_NNNNNN".
  bool Next(cv::Mat* frame, std::string* name, std::string* error) {
    error->clear();
    if (!files_.empty()) {
      if (next_ >= files_.size()) return false;
      const std::string& f = files_[next_++];
      *name = fs::path(f).filename().string();
      *frame = cv::imread(f, cv::IMREAD_COLOR);
      if (frame->empty()) *error = "cannot decode '" + f + "' as an image";
      return true;
    }
    if (!video_.read(*frame)) return false;
    *name = absl::StrFormat("frame_%06d", next_++);
    return true;
  }
  double fps() const { return fps_; }
  int total() const { return total_; }
  bool is_video() const { return files_.empty(); }

 private:
  std::vector<std::string> files_;
  size_t next_ = 0;
  cv::VideoCapture video_;
  double fps_ = 30;
  int total_ = 0;
};

void DrawAnnotations(cv::Mat* img, const core::pipeline::FrameResult& r) {
  for (const auto& s : r.shoes) {
    const bool left = s.side.side == core::shoe::Side::kLeft;
    const cv::Scalar colour = left ? cv::Scalar(80, 220, 80) : cv::Scalar(0, 160, 255);
    const cv::Rect2f box(s.box_px.x, s.box_px.y, s.box_px.width, s.box_px.height);
    cv::rectangle(*img, box, colour, 2, cv::LINE_AA);
    for (const core::geometry::Keypoint2d& k : s.keypoints) {
      const double c = k.confidence;
      const cv::Point2f p(float(k.px.x()), float(k.px.y()));
      if (c >= 0.3) cv::circle(*img, p, 3, colour, -1, cv::LINE_AA);
      else cv::circle(*img, p, 3, colour * 0.5, 1, cv::LINE_AA);
    }
    using core::pipeline::PoseDisplay;
    const std::string label = absl::StrFormat(
        "#%u %s %.2f%s%s", s.track_id, left ? "L" : "R", s.side_confidence_raw,
        s.display == PoseDisplay::kShown ? "" : s.display == PoseDisplay::kHeld ? " held: " : " hidden: ",
        s.display == PoseDisplay::kShown ? "" : core::pipeline::PoseRejectionName(s.rejection));
    cv::putText(*img, label, cv::Point(int(box.x), std::max(12, int(box.y) - 5)), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
    cv::putText(*img, label, cv::Point(int(box.x), std::max(12, int(box.y) - 5)), cv::FONT_HERSHEY_SIMPLEX, 0.5, colour,
                1, cv::LINE_AA);
  }
}


// A contact sheet: tiles of 320 px width, 6 across.
cv::Mat ContactSheet(const std::vector<cv::Mat>& tiles) {
  constexpr int kW = 320, kH = 240, kCols = 6;
  const int cols = std::min<int>(kCols, tiles.size());
  const int rows = (static_cast<int>(tiles.size()) + cols - 1) / cols;
  cv::Mat sheet(rows * kH, cols * kW, CV_8UC3, cv::Scalar(40, 40, 40));
  for (size_t i = 0; i < tiles.size(); ++i) {
    const double f = std::min(double(kW) / tiles[i].cols, double(kH) / tiles[i].rows);
    cv::Mat small;
    cv::resize(tiles[i], small, cv::Size(), f, f, cv::INTER_AREA);
    small.copyTo(sheet(cv::Rect(int(i % cols) * kW, int(i / cols) * kH, small.cols, small.rows)));
  }
  return sheet;
}

// Rounded to `digits` decimals; NaN and infinities become null (JSON has no such numbers).
nlohmann::json Rounded(double v, int digits) {
  if (!std::isfinite(v)) return nullptr;
  const double f = std::pow(10.0, digits);
  return std::round(v * f) / f;
}

nlohmann::json ShoeJson(const core::pipeline::PipelineShoe& s) {
  nlohmann::json j = {
      {"track", s.track_id},
      {"box", {Rounded(s.box_px.x, 2), Rounded(s.box_px.y, 2), Rounded(s.box_px.width, 2), Rounded(s.box_px.height, 2)}},
      {"score", Rounded(s.score, 4)},
      {"side", s.side.side == core::shoe::Side::kLeft ? "left" : "right"},
      {"side_settled", s.side.settled},
      {"side_agreement", Rounded(s.side.agreement, 4)},
      {"side_confidence", Rounded(s.side_confidence_raw, 4)},
      {"reprojection_error_px", Rounded(s.reprojection_error_px, 3)},
      {"display", core::pipeline::PoseDisplayName(s.display)},
      {"rejection", core::pipeline::PoseRejectionName(s.rejection)},
      {"rejection_detail", s.rejection_detail},
  };
  nlohmann::json kps = nlohmann::json::array();
  for (const core::geometry::Keypoint2d& k : s.keypoints) {
    kps.push_back({Rounded(k.px.x(), 2), Rounded(k.px.y(), 2), Rounded(k.confidence, 3)});
  }
  j["keypoints"] = std::move(kps);
  j["cam_from_model"] = nullptr;
  if (s.cam_from_model) {
    const auto& q = s.cam_from_model->rotation;
    const auto& t = s.cam_from_model->translation;
    const auto& v = s.pose_velocity.linear_mps;
    const auto& w = s.pose_velocity.angular_radps;
    j["cam_from_model"] = {
        {"rotation_wxyz", {Rounded(q.w(), 6), Rounded(q.x(), 6), Rounded(q.y(), 6), Rounded(q.z(), 6)}},
        {"translation_m", {Rounded(t.x(), 5), Rounded(t.y(), 5), Rounded(t.z(), 5)}},
        {"linear_velocity_mps", {Rounded(v.x(), 4), Rounded(v.y(), 4), Rounded(v.z(), 4)}},
        {"angular_velocity_radps", {Rounded(w.x(), 4), Rounded(w.y(), 4), Rounded(w.z(), 4)}},
    };
  }
  return j;
}

// Reads the flags into `args`; returns an exit code when the program should end here
// (--help: 0, a bad flag: 2).
std::optional<int> ParseArgs(int argc, char** argv, Args* args_out) {
  Args& args = *args_out;
  CLI::App app{
      "vton-infer: runs the frame pipeline (detector, side classifier, KeyPointLoc, PnP, temporal filters)\n"
      "on a folder of photos or a video and writes one JSON file; with --overlays, one PNG per frame\n"
      "showing the box, side, keypoints and the virtual shoe rendered over the real one. Photos in a\n"
      "folder are unrelated unless --sequence; without --intrinsics the camera has a horizontal field\n"
      "of view of --hfov degrees, principal point at the centre."};
  vton::tools::UseToolDefaults(&app);
  auto* input = app.add_option_group("Input", "exactly one of --images and --video");
  input->add_option("--images", args.images, "folder of photos (.jpg .png .bmp .webp), by name")
      ->type_name("DIR");
  input->add_option("--video", args.video, "a video file")->type_name("FILE");
  input->require_option(1);
  app.add_option("--out", args.out, "the results JSON to write")->type_name("results.json")->required();
  app.add_option("--overlays", args.overlays, "also write one overlay PNG per frame into OUTDIR")
      ->type_name("OUTDIR");
  app.add_option("--models", args.models, "folder of detector.onnx, classifier.onnx, keypointloc.onnx")
      ->type_name("DIR")->check(vton::tools::ExistingDirectory());
  app.add_option("--catalog", args.catalog, "the shoe catalog (for overlays)")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  app.add_option("--hfov", args.hfov, "horizontal field of view in degrees, without --intrinsics")
      ->type_name("DEG")
      ->check(vton::tools::NumberRule("in (0, 180)", [](double v) { return v > 0 && v < 180; }));
  app.add_option("--intrinsics", args.intrinsics, "the camera in pixels, instead of --hfov")
      ->type_name("fx,fy,cx,cy")->delimiter(',')->default_str("");
  app.add_flag("--sequence", args.sequence, "the photos are consecutive frames at 30 fps (one session)");
  app.add_option("--asset", args.asset, "catalog id of the shoe drawn on overlays")->type_name("ID");
  app.add_option("--variant", args.variant, "its variant (default: the asset's default)")->type_name("NAME");
  vton::tools::AddBackendOption(&app, &args.backend);
  app.add_flag_callback("--no-track", [&] { args.track = false; }, "run the detector on every frame");
  app.add_option("--threshold", args.threshold, "detector score threshold (negative: the detector's default)")
      ->type_name("S");
  app.add_option("--sheet", args.sheet, "also a contact sheet of overlays spread over the input")
      ->type_name("FILE.jpg");
  app.add_option("--sheet-count", args.sheet_count, "overlays on the contact sheet")->type_name("N")
      ->check(CLI::Range(1, 400));
  app.add_flag_callback("--no-plausibility", [&] { args.plausibility = false; },
                        "draw every pose PnP finds (what the rules keep off screen)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (!args.intrinsics.empty() && args.intrinsics.size() != 4) {
    absl::FPrintF(stderr, "vton-infer: --intrinsics = '%s' (expected fx,fy,cx,cy)\n",
                  absl::StrJoin(args.intrinsics, ","));
    return 2;
  }
  return std::nullopt;
}

core::pipeline::FramePipelineOptions MakePipelineOptions(const Args& args) {
  core::pipeline::FramePipelineOptions po;
  po.detector_model.path = args.models + "/detector.onnx";
  po.classifier_model.path = args.models + "/classifier.onnx";
  po.keypointloc_model.path = args.models + "/keypointloc.onnx";
  const core::inference::Backend backend = *core::inference::ParseBackend(args.backend);  // checked by the flag
  for (auto* m : {&po.detector_model, &po.classifier_model, &po.keypointloc_model}) m->backend = backend;
  po.session.track_skips_detection = args.track;
  if (args.threshold >= 0) po.detector.score_threshold = static_cast<float>(args.threshold);
  po.session.plausibility.enabled = args.plausibility;
  return po;
}

// --overlays and --sheet: each frame's try-on (the catalog shoe at every pose, behind the
// leg mask) with the annotations, one PNG per frame and/or a contact sheet of
// sheet_count frames spread over the input.
class Overlays {
 public:
  static absl::StatusOr<std::unique_ptr<Overlays>> Create(const Args& args, int total_frames) {
    std::unique_ptr<Overlays> o(new Overlays(args, total_frames));
    if (args.overlays.empty() && args.sheet.empty()) return o;
    if (!args.overlays.empty()) fs::create_directories(args.overlays);
    auto ctx = render::EglContext::Create();
    auto catalog = ctx.ok() ? render::LoadShoeCatalog(args.catalog) : ctx.status();
    if (!catalog.ok()) return absl::Status(catalog.status().code(), absl::StrCat("--overlays: ", catalog.status().ToString()));
    auto comp = render::TryOnCompositor::Create(*catalog);
    if (!comp.ok()) return absl::Status(comp.status().code(), absl::StrCat("--overlays: ", comp.status().ToString()));
    o->egl_ = std::move(*ctx);
    o->compositor_ = std::move(*comp);
    return o;
  }
  bool on() const { return compositor_ != nullptr; }
  absl::Status Add(int index, const std::string& name, const cv::Mat& frame, const Intrinsics& k,
                   const core::pipeline::FrameResult& r) {
    const bool sheet_frame = OnSheet(index);
    if (!compositor_ || (args_.overlays.empty() && !sheet_frame)) return absl::OkStatus();
    std::vector<render::ShoeToDraw> draw;
    cv::Mat legs = cv::Mat::zeros(frame.size(), CV_8U);
    for (const auto& s : r.shoes) {
      if (s.cam_from_model) draw.push_back({args_.asset, args_.variant, s.side.side, *s.cam_from_model});
      s.leg_mask.PasteInto(&legs);
    }
    auto composed = compositor_->Composite(frame, k, draw, legs);
    if (!composed.ok()) return absl::Status(composed.status().code(), absl::StrCat("--overlays: ", composed.status().ToString()));
    cv::Mat img = *composed;
    DrawAnnotations(&img, r);
    if (sheet_frame) sheet_tiles_.push_back(img.clone());
    const std::string path =
        args_.overlays.empty() ? "" : (fs::path(args_.overlays) / (fs::path(name).stem().string() + ".png")).string();
    if (!path.empty() && !cv::imwrite(path, img)) return absl::InternalError(absl::StrFormat("cannot write '%s'", path));
    return absl::OkStatus();
  }
  absl::Status WriteSheet() const {
    if (args_.sheet.empty() || sheet_tiles_.empty()) return absl::OkStatus();
    if (!cv::imwrite(args_.sheet, ContactSheet(sheet_tiles_), {cv::IMWRITE_JPEG_QUALITY, 85})) {
      return absl::InternalError(absl::StrFormat("--sheet = '%s': cannot write it", args_.sheet));
    }
    absl::FPrintF(stderr, "vton-infer: contact sheet of %zu frames: %s\n", sheet_tiles_.size(), args_.sheet);
    return absl::OkStatus();
  }

 private:
  Overlays(const Args& args, int total) : args_(args), total_(total) {}
  // The frames the sheet takes: sheet_count of them spread evenly (all of a short input).
  bool OnSheet(int index) const {
    if (args_.sheet.empty()) return false;
    if (total_ <= 0 || total_ <= args_.sheet_count) return static_cast<int>(sheet_tiles_.size()) < args_.sheet_count;
    return index * args_.sheet_count / total_ != (index + 1) * args_.sheet_count / total_;
  }
  const Args& args_;
  const int total_;
  std::unique_ptr<render::EglContext> egl_;
  std::unique_ptr<render::TryOnCompositor> compositor_;
  std::vector<cv::Mat> sheet_tiles_;
};

// The counts of the summary.
struct Tally {
  int frames = 0, shoes = 0, posed = 0, failed = 0;
  std::map<std::string, int> displays, rejections;
  void Add(const core::pipeline::FrameResult& r) {
    ++frames;
    shoes += r.shoes.size();
    for (const auto& s : r.shoes) {
      posed += s.cam_from_model.has_value();
      ++displays[core::pipeline::PoseDisplayName(s.display)];
      if (s.display != core::pipeline::PoseDisplay::kShown) ++rejections[core::pipeline::PoseRejectionName(s.rejection)];
    }
  }
};

int Fail(const std::string& message, int code = 1) {
  absl::FPrintF(stderr, "vton-infer: %s\n", message);
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  if (auto code = ParseArgs(argc, argv, &args)) return *code;
  auto source = FrameSource::Open(args);
  if (!source.ok()) return Fail(std::string(source.status().message()));
  auto keypoints = core::shoe::LoadCanonicalKeypoints(args.keypoints);
  if (!keypoints.ok()) return Fail(keypoints.status().ToString());
  auto pipeline = core::pipeline::FramePipeline::Create(MakePipelineOptions(args), *keypoints);
  if (!pipeline.ok()) return Fail(pipeline.status().ToString());
  auto overlays = Overlays::Create(args, source->total());
  if (!overlays.ok()) return Fail(std::string(overlays.status().message()));

  const bool one_session = source->is_video() || args.sequence;
  core::pipeline::ShoeSession session = (*pipeline)->NewSession();
  std::ofstream out(args.out);
  if (!out) return Fail(absl::StrFormat("--out = '%s': cannot write it", args.out));
  // Written as it goes (a frame per line), each piece built by nlohmann/json, so names and
  // error texts with quotes or backslashes still give valid JSON.
  out << "{\"format\": \"vton-infer/1\", \"source\": "
      << nlohmann::json(source->is_video() ? args.video : args.images).dump()
      << ", \"fps\": " << (one_session ? Rounded(source->fps(), 6) : nlohmann::json(nullptr)).dump() << ", \"frames\": [";
  const auto t_start = std::chrono::steady_clock::now();
  auto last_print = t_start;
  Tally tally;
  cv::Mat frame;
  std::string name, error;
  for (int index = 0; source->Next(&frame, &name, &error); ++index) {
    nlohmann::json frame_json = {{"frame", index}, {"name", name}};
    const char* separator = index ? ",\n  " : "\n  ";
    if (!error.empty()) {  // a bad file is reported and skipped; the run goes on
      absl::FPrintF(stderr, "vton-infer: %s (skipped)\n", error);
      frame_json["error"] = error;
      out << separator << frame_json.dump();
      ++tally.failed;
      continue;
    }
    Intrinsics k;
    if (args.intrinsics.size() == 4) {
      k = {args.intrinsics[0], args.intrinsics[1], args.intrinsics[2], args.intrinsics[3], frame.cols, frame.rows};
    } else {
      auto fk = Intrinsics::FromHorizontalFov(args.hfov, frame.cols, frame.rows);
      if (!fk.ok()) return Fail(absl::StrCat("--hfov: ", fk.status().message()), 2);
      k = *fk;
    }
    if (!one_session) session = (*pipeline)->NewSession();
    auto r = (*pipeline)->Process(frame, k, index / source->fps(), &session);
    if (!r.ok()) {
      absl::FPrintF(stderr, "vton-infer: %s: %s (skipped)\n", name, r.status().message());
      frame_json["error"] = std::string(r.status().message());
      out << separator << frame_json.dump();
      ++tally.failed;
      continue;
    }
    frame_json["width"] = frame.cols;
    frame_json["height"] = frame.rows;
    frame_json["intrinsics"] = {Rounded(k.fx, 4), Rounded(k.fy, 4), Rounded(k.cx, 4), Rounded(k.cy, 4)};
    frame_json["detector_ran"] = r->detector_ran;
    frame_json["shoes"] = nlohmann::json::array();
    for (const auto& shoe : r->shoes) frame_json["shoes"].push_back(ShoeJson(shoe));
    out << separator << frame_json.dump();
    tally.Add(*r);
    if (absl::Status s = (*overlays)->Add(index, name, frame, k, *r); !s.ok()) return Fail(std::string(s.message()));
    const auto now = std::chrono::steady_clock::now();
    if (std::chrono::duration<double>(now - last_print).count() >= 1.0) {
      last_print = now;
      absl::FPrintF(stderr, "vton-infer: %d/%s frames, %d shoes, %.1f frames/s\n", index + 1,
                    source->total() > 0 ? std::to_string(source->total()) : "?", tally.shoes,
                    tally.frames / std::chrono::duration<double>(now - t_start).count());
    }
  }
  out << "\n]}\n";
  out.close();
  if (!out) return Fail(absl::StrFormat("--out = '%s': write failed", args.out));
  if (absl::Status s = (*overlays)->WriteSheet(); !s.ok()) return Fail(std::string(s.message()));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  absl::FPrintF(stderr,
                "vton-infer: %d frames (%d unreadable) in %.1f s (%.1f frames/s%s); %d shoes found, %d with a pose\n"
                "            results: %s%s%s\n",
                tally.frames, tally.failed, secs, tally.frames / std::max(secs, 1e-9),
                (*overlays)->on() ? ", overlays included" : "", tally.shoes, tally.posed, args.out,
                args.overlays.empty() ? "" : "; overlays: ", args.overlays);
  std::string why;
  for (const auto& [reason, n] : tally.rejections) why += absl::StrFormat("%s%s %d", why.empty() ? "" : ", ", reason, n);
  absl::FPrintF(stderr, "            poses drawn: %d shown, %d held, %d hidden%s%s%s\n", tally.displays["shown"],
                tally.displays["held"], tally.displays["hidden"], why.empty() ? "" : " (not shown because: ", why,
                why.empty() ? "" : ")");
  return tally.frames > 0 ? 0 : 1;
}
