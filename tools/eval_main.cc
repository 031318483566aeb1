// vton-eval: the paper's accuracy tables on a held-out split (DESIGN.md dataset format)
// with the shipped ONNX models (or others): detection AP50, side Acc, KeyPointLoc MPJPE
// and leg mIoU, OPA (Tables 5/8), the keypoint-count ablation (Table 3), Accel on clips
// with and without the temporal modules (Table 4) and per-network inference time.
//
//   vton-eval --data DIR/index.json [--models DIR] [--detector F] [--classifier F]
//             [--keypointloc F] [--max-images N] [--no-clips] [--no-timing] [--json FILE]
//             [--side-from-pose] [--pair-log-odds X] [--unsettled-two-crops B]   (the pipeline's side options)
//             [--track-duplicate-iou X]   (clips: duplicate-track suppression, 1 = off)
//             [--track-max-size-change X] (clips: re-detect a track grown or shrunk this much, 0 = off)
//             [--redetect-on-rejection B] [--track-max-leg-share X] (clips: re-detect a drifted track)
//             [--asset ID] [--catalog F] [--no-cover] [--no-ceiling] [--worst PREFIX]
//   Clips are read from DIR/clips/clip_*/index.json (vton-synth --clips).
//   Cover IoU (DESIGN.md): the catalog shoe drawn at each shown or held pose against the
//   true shoe's silhouette (vton-synth's shoe_silhouettes, or a real split's shoe_mask).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "core/evaluation/evaluation.h"
#include "render/catalog.h"
#include "render/compositor.h"
#include "tools/flags.h"

using namespace vton::core;

namespace {

struct Args {
  std::string data, models = VTON_SOURCE_DIR "/assets/models", detector, classifier, keypointloc, json;
  std::string backend = vton::core::inference::BackendName(vton::core::inference::OnnxModelOptions().backend);
  std::string keypoints = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
  int max_images = 0;
  bool clips = true, timing = true, side_from_pose = false;
  bool unsettled_two_crops = vton::core::pipeline::SessionPolicy().unsettled_two_crops;
  double pair_log_odds = vton::core::pipeline::FramePipelineOptions().session.pair_log_odds;
  float track_duplicate_iou = vton::core::pipeline::FramePipelineOptions().session.track_duplicate_iou;
  double track_max_size_change = vton::core::pipeline::FramePipelineOptions().session.track_max_size_change;
  bool redetect_on_rejection = vton::core::pipeline::SessionPolicy().redetect_on_rejection;
  int detect_every = vton::core::pipeline::SessionPolicy().detect_every;
  double pnp_threshold_box_fraction = vton::core::pipeline::SessionPolicy().pnp_threshold_box_fraction;
  bool roi_from_pose = vton::core::pipeline::SessionPolicy().roi_from_pose;
  int ransac_max_iterations = vton::core::pipeline::SessionPolicy().pnp.ransac_max_iterations;
  double track_max_leg_share = vton::core::pipeline::SessionPolicy().track_max_leg_share;
  float nms_covered = vton::core::inference::DetectorOptions().nms_covered;
  float score_threshold = vton::core::inference::DetectorOptions().score_threshold;
  bool plausibility = vton::core::pipeline::PlausibilityOptions().enabled;
  double max_reprojection_fraction = vton::core::pipeline::PlausibilityOptions().max_reprojection_fraction;
  double min_render_box_iou = vton::core::pipeline::PlausibilityOptions().min_render_box_iou;
  std::string catalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json", asset = "materials_variants_shoe", worst;
  double cover_scale = vton::render::CompositorOptions().cover_scale;
  bool cover = true, ceiling = true;
};

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Reads the flags into `args`; returns an exit code when the program should end here
// (--help: 0, a bad flag: 2).
std::optional<int> ParseArgs(int argc, char** argv, Args* args_out) {
  Args& args = *args_out;
  CLI::App app{
      "vton-eval: the paper's accuracy tables on a held-out split (DESIGN.md dataset format) with the\n"
      "shipped ONNX models (or others): detection AP50, side Acc, KeyPointLoc MPJPE and leg mIoU, OPA\n"
      "(Tables 5/8), the keypoint-count ablation (Table 3), Accel on clips with and without the temporal\n"
      "modules (Table 4) and per-network inference time. Clips are read from DIR/clips/clip_*/index.json\n"
      "(vton-synth --clips)."};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--data", args.data, "the split's index.json")->type_name("DIR/index.json")->required()
      ->check(vton::tools::ExistingFile());
  app.add_option("--models", args.models, "folder of detector.onnx, classifier.onnx, keypointloc.onnx")
      ->type_name("DIR")->check(vton::tools::ExistingDirectory());
  app.add_option("--detector", args.detector, "detector model (default: MODELS/detector.onnx)")->type_name("F")
      ->check(vton::tools::ExistingFile());
  app.add_option("--classifier", args.classifier, "side classifier model (default: MODELS/classifier.onnx)")
      ->type_name("F")->check(vton::tools::ExistingFile());
  app.add_option("--keypointloc", args.keypointloc, "KeyPointLoc model (default: MODELS/keypointloc.onnx)")
      ->type_name("F")->check(vton::tools::ExistingFile());
  app.add_option("--keypoints", args.keypoints, "the canonical keypoints")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  app.add_option("--max-images", args.max_images, "evaluate at most N images (0: all)")->type_name("N")
      ->check(vton::tools::AtLeast(0));
  app.add_flag_callback("--no-clips", [&] { args.clips = false; }, "skip Table 4 (the clips)");
  app.add_flag_callback("--no-timing", [&] { args.timing = false; }, "skip the per-network inference times");
  app.add_option("--json", args.json, "also write the figures as JSON")->type_name("FILE");
  vton::tools::AddBackendOption(&app, &args.backend);
  app.add_flag("--side-from-pose", args.side_from_pose, "side from geometry too: PnP fits each crop as both sides");
  app.add_option("--unsettled-two-crops", args.unsettled_two_crops,
                 "clips: a track whose side is unsettled gets two KeyPointLoc crops (as left and as right)")
      ->capture_default_str();
  app.add_option("--track-duplicate-iou", args.track_duplicate_iou,
                 "clips: two tracks overlapping this much follow one shoe, the less confident is dropped (1 = off)")
      ->check(CLI::Range(0.01, 1.0))
      ->capture_default_str();
  app.add_option("--track-max-size-change", args.track_max_size_change,
                 "clips: a track whose box side changes this much since its detection is re-detected (0 = off)")
      ->type_name("X")->check(vton::tools::NumberRule("> 1, or 0 = off", [](double v) { return v == 0 || v > 1; }))
      ->capture_default_str();
  app.add_option("--redetect-on-rejection", args.redetect_on_rejection,
                 "clips: re-detect a track whose pose failed the plausibility rules on a tracked frame")
      ->capture_default_str();
  app.add_option("--detect-every", args.detect_every,
                 "clips: while tracking, the detector still runs on every Nth frame (0 = only when a track is lost)")
      ->type_name("N")->check(CLI::NonNegativeNumber)->capture_default_str();
  app.add_option("--pnp-threshold-box-fraction", args.pnp_threshold_box_fraction,
                 "PnP's inlier threshold is at least this share of the box's longer side (0 = its pixels alone)")
      ->type_name("X")->check(CLI::Range(0.0, 0.99))->capture_default_str();
  app.add_option("--ransac-max-iterations", args.ransac_max_iterations,
                 "PnP: most RANSAC hypotheses per search (a track's previous pose, when it explains the keypoints, needs none)")
      ->type_name("N")->check(CLI::Range(1, 100000))->capture_default_str();
  app.add_option("--roi-from-pose", args.roi_from_pose,
                 "clips: a shown track's next ROI is its model's box at the drawn pose (not its keypoints' box)")
      ->capture_default_str();
  app.add_option("--track-max-leg-share", args.track_max_leg_share,
                 "clips: re-detect a track with this share of its confident keypoints on its leg mask (1 = off)")
      ->type_name("X")->check(CLI::Range(0.01, 1.0))->capture_default_str();
  app.add_option("--nms-covered", args.nms_covered,
                 "detector: of two boxes where the smaller lies this much inside the other (share of its area), the "
                 "lower-scored is dropped (> 1 = off)")
      ->type_name("X")->check(vton::tools::NumberRule("> 0", [](double v) { return v > 0; }))
      ->capture_default_str();
  app.add_option("--score-threshold", args.score_threshold, "detector: the operating threshold of a detection's score")
      ->type_name("X")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  app.add_option("--plausibility", args.plausibility,
                 "the plausibility rules (off: every pose PnP finds is drawn, to measure what the rules keep off the "
                 "screen)")
      ->capture_default_str();
  app.add_option("--max-reprojection-fraction", args.max_reprojection_fraction,
                 "plausibility: the keypoints' reprojection RMS bound, as a share of the box's longer side")
      ->type_name("X")->check(vton::tools::NumberRule("> 0", [](double v) { return v > 0; }))->capture_default_str();
  app.add_option("--min-render-box-iou", args.min_render_box_iou,
                 "plausibility: the least IoU of the drawn shoe's box with the shoe's box (0 = off)")
      ->type_name("X")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  app.add_option("--asset", args.asset, "cover IoU: the catalog shoe drawn at each pose")->capture_default_str();
  app.add_option("--catalog", args.catalog, "the shoe catalog")->type_name("FILE")->check(vton::tools::ExistingFile());
  app.add_option("--cover-scale", args.cover_scale, "cover IoU: the drawn shoe's scale, as the compositor's")
      ->type_name("X")->check(vton::tools::NumberRule("> 0", [](double v) { return v > 0; }))->capture_default_str();
  app.add_flag_callback("--no-cover", [&] { args.cover = false; }, "skip the cover IoU figures");
  app.add_flag_callback("--no-ceiling", [&] { args.ceiling = false; },
                        "skip the cover IoU ceiling search (the slowest figure: ~0.1 s per shoe)");
  app.add_option("--worst", args.worst,
                 "write the worst-covered frames as PREFIX_frames.jpg and PREFIX_clips.jpg (tiles: true shoes "
                 "outlined green, drawn shoes red, each true shoe's cover IoU)")
      ->type_name("PREFIX");
  app.add_option("--pair-log-odds", args.pair_log_odds, "log-odds weight of the pair-of-feet side prior (0 = off)")
      ->type_name("X")->check(vton::tools::NumberRule(">= 0", [](double v) { return v >= 0; }));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (args.detector.empty()) args.detector = args.models + "/detector.onnx";
  if (args.classifier.empty()) args.classifier = args.models + "/classifier.onnx";
  if (args.keypointloc.empty()) args.keypointloc = args.models + "/keypointloc.onnx";
  return std::nullopt;
}

// The evaluation's options from the flags: the models, the backend, the session policy.
evaluation::EvalOptions MakeEvalOptions(const Args& args) {
  evaluation::EvalOptions o;
  o.max_images = args.max_images;
  o.pipeline.detector_model.path = args.detector;
  o.pipeline.classifier_model.path = args.classifier;
  o.pipeline.keypointloc_model.path = args.keypointloc;
  const inference::Backend backend = *inference::ParseBackend(args.backend);  // checked by the flag
  for (auto* m : {&o.pipeline.detector_model, &o.pipeline.classifier_model, &o.pipeline.keypointloc_model}) m->backend = backend;
  o.pipeline.session.side_from_pose = args.side_from_pose;
  o.pipeline.session.unsettled_two_crops = args.unsettled_two_crops;
  o.pipeline.session.pair_log_odds = args.pair_log_odds;
  o.pipeline.session.track_duplicate_iou = args.track_duplicate_iou;
  o.pipeline.session.track_max_size_change = args.track_max_size_change;
  o.pipeline.session.redetect_on_rejection = args.redetect_on_rejection;
  o.pipeline.session.detect_every = args.detect_every;
  o.pipeline.session.roi_from_pose = args.roi_from_pose;
  o.pipeline.session.pnp.ransac_max_iterations = args.ransac_max_iterations;
  o.pipeline.session.pnp_threshold_box_fraction = args.pnp_threshold_box_fraction;
  o.pipeline.session.track_max_leg_share = args.track_max_leg_share;
  o.pipeline.detector.nms_covered = args.nms_covered;
  o.pipeline.detector.score_threshold = args.score_threshold;
  o.pipeline.session.plausibility.enabled = args.plausibility;
  o.pipeline.session.plausibility.max_reprojection_fraction = args.max_reprojection_fraction;
  o.pipeline.session.plausibility.min_render_box_iou = args.min_render_box_iou;
  return o;
}

// Cover IoU's drawn shoe: the catalog shoe's silhouette, fine and coarse (the ceiling search).
absl::Status LoadDrawnShoe(const Args& args, evaluation::EvalOptions* o_out) {
  evaluation::EvalOptions& o = *o_out;
  auto catalog = vton::render::LoadShoeCatalog(args.catalog);
  if (!catalog.ok()) return catalog.status();
  const vton::render::CatalogEntry* entry = nullptr;
  for (const auto& e : *catalog) {
    if (e.id == args.asset) entry = &e;
  }
  if (!entry) return absl::InvalidArgumentError(absl::StrFormat("--asset '%s' is not in %s", args.asset, args.catalog));
  auto fine = vton::render::LoadDrawnSilhouette(*entry, args.cover_scale, 0.002);
  auto coarse = fine.ok() ? vton::render::LoadDrawnSilhouette(*entry, args.cover_scale, 0.006) : fine.status();
  if (!coarse.ok()) return coarse.status();
  o.drawn_shoe = {args.asset, std::make_shared<const shoe::ShoeSilhouette>(std::move(*fine)),
                  std::make_shared<const shoe::ShoeSilhouette>(std::move(*coarse))};
  o.cover_ceiling = args.ceiling;
  absl::FPrintF(stderr, "vton-eval: cover IoU with '%s' at scale %.2f (%zu triangles; %zu for the ceiling search)\n",
                args.asset, args.cover_scale, o.drawn_shoe.silhouette->triangle_count(),
                o.drawn_shoe.coarse->triangle_count());
  return absl::OkStatus();
}

// What the evaluation measured.
struct Figures {
  evaluation::ImageMetrics im;
  evaluation::ClipMetrics clips;
  evaluation::StageTiming stages;
  std::vector<evaluation::NetworkTiming> timing;
};

// The images, then the clips (Table 4), then the networks' times, each with its progress on stderr.
absl::StatusOr<Figures> Measure(const Args& args, const dataset::Dataset& split, const shoe::CanonicalKeypoints& keypoints,
                                const evaluation::EvalOptions& o) {
  Figures f;
  auto t0 = std::chrono::steady_clock::now();
  absl::FPrintF(stderr, "images: detector on frames, classifier + KeyPointLoc + PnP on true boxes ...\n");
  auto im = evaluation::EvaluateImages(split, keypoints, o);
  if (!im.ok()) return im.status();
  f.im = std::move(*im);
  absl::FPrintF(stderr, "images: %d images, %d shoes in %.1f s\n", f.im.images, f.im.shoes, Seconds(t0));
  if (args.clips) {
    auto loaded = evaluation::LoadClips(args.data);
    if (!loaded.ok()) return loaded.status();
    if (!loaded->empty()) {
      t0 = std::chrono::steady_clock::now();
      absl::FPrintF(stderr, "clips: %zu clips, the full pipeline in 3 configurations ...\n", loaded->size());
      auto c = evaluation::EvaluateClips(*loaded, keypoints, o, &f.stages);
      if (!c.ok()) return c.status();
      f.clips = std::move(*c);
      absl::FPrintF(stderr, "clips: done in %.1f s\n", Seconds(t0));
    }
  }
  if (args.timing) {
    absl::FPrintF(stderr, "timing: each network, one thread, batches 1, 2, 8 ...\n");
    cv::setNumThreads(1);  // "one thread" (OpenCV's default is one per core)
    auto t = evaluation::TimeNetworks(split, o);
    if (!t.ok()) return t.status();
    f.timing = std::move(*t);
  }
  return f;
}

// The Markdown tables on stdout.
void PrintReport(const Args& args, const dataset::Dataset& split_ref, const evaluation::EvalOptions& o, const Figures& f) {
  const dataset::Dataset* split = &split_ref;
  const evaluation::ImageMetrics* im = &f.im;
  const evaluation::ClipMetrics& clips = f.clips;
  const evaluation::StageTiming& stages = f.stages;
  const std::vector<evaluation::NetworkTiming>& timing = f.timing;
  absl::PrintF("\nvton-eval on '%s': %d images, %d shoes\n\n", split->split, im->images, im->shoes);
  absl::PrintF("| metric (Tables 5/8) | value | target |\n|---|---|---|\n");
  // A metric whose label the split lacks (real data: no side, keypoints or pose) says so.
  auto row = [](const char* name, int labelled, const std::string& value, const char* target) {
    absl::PrintF("| %s | %s | %s |\n", name, labelled > 0 ? value : std::string("not labelled"), target);
  };
  const int all = im->shoes;
  absl::PrintF("| detection AP50 | %.4f | >= 0.94 |\n", im->ap50);
  absl::PrintF("| detection recall / false positives per image, at the operating threshold %.2f | %.3f / %.3f | |\n",
               o.pipeline.detector.score_threshold, im->recall, im->false_positives_per_image);
  if (im->negative_images > 0) {
    absl::PrintF("| false positives per image with no shoe (%d hard negatives) | %.3f | |\n", im->negative_images,
                 im->false_positives_per_negative);
  }
  row("side Acc, classifier (true boxes)", im->side_shoes, absl::StrFormat("%.4f", im->side_acc), ">= 0.99");
  row("side Acc, classifier + PnP fit of each side's labelling", im->side_shoes,
      absl::StrFormat("%.4f", im->side_acc_with_pose), "");
  row(o.pipeline.session.side_from_pose ? "side Acc, the pipeline's (classifier + PnP + pair of feet)"
                                : "side Acc, the pipeline's (classifier + pair of feet)",
      im->side_shoes, absl::StrFormat("%.4f", im->side_acc_pipeline), "");
  row("KeyPointLoc MPJPE, px in the 160 crop (visible)", im->keypoint_shoes,
      absl::StrFormat("%.2f", im->mpjpe_px_160), "reported");
  row("MPJPE, mm in camera space (recovered pose)", im->pose_shoes, absl::StrFormat("%.1f", im->mpjpe_mm), "reported");
  row("leg mIoU (in the crop)", im->mask_shoes, absl::StrFormat("%.4f", im->leg_miou), ">= 0.835");
  row("OPA mean / median, deg (the pipeline's side)", im->pose_shoes,
      absl::StrFormat("%.2f / %.2f", im->opa_mean_deg, im->opa_median_deg), "mean <= 15");
  row("OPA mean, deg (true side)", im->pose_shoes, absl::StrFormat("%.2f", im->opa_true_side_mean_deg), "");
  row("PnP failures (counted as 90 deg)", im->pose_shoes, absl::StrFormat("%d of %d", im->pnp_failures, all), "");
  {
    std::string why;
    for (const auto& [reason, n] : im->pipeline_rejections) why += absl::StrFormat("%s%s %d", why.empty() ? "" : ", ", reason, n);
    absl::PrintF("| the pipeline on each image: shoes found / poses drawn / hidden by the plausibility rules | %d / %d / %d%s | |\n",
                 im->pipeline_shoes, im->pipeline_shown, im->pipeline_hidden, why.empty() ? "" : " (" + why + ")");
  }
  auto cover_rows = [&](const evaluation::CoverStats& c, const char* where, const char* ceiling_what) {
    absl::PrintF("| %s: drawn-on-shoe rate (cover IoU >= 0.5) | %.3f (%d of %d true shoes) |\n", where,
                 c.drawn_on_shoe_rate(), c.drawn_on_shoe, c.truth_shoes);
    absl::PrintF("| %s: cover IoU median / mean, every true shoe (0 when none drawn) | %.3f / %.3f |\n", where,
                 c.median_cover(), c.mean_cover());
    absl::PrintF("| %s: cover IoU median of the shoes drawn on | %.3f |\n", where, c.median_cover_drawn());
    if (!c.ceiling.empty()) {
      absl::PrintF("| %s: %s, median / mean / share >= 0.5 | %.3f / %.3f / %.3f |\n", where, ceiling_what,
                   c.median_ceiling(), c.mean_ceiling(), c.ceiling_over_half());
    }
    absl::PrintF("| %s: drawn on nothing (IoU < 0.1 with every true shoe) | %d of %d drawn |\n", where,
                 c.drawn_on_nothing, c.drawn_shoes);
  };
  if (im->cover.truth_shoes > 0 || im->cover.drawn_shoes > 0) {
    absl::PrintF("\nWhat the user sees: '%s' drawn at each shown or held pose against the true shoe's silhouette\n\n",
                 o.drawn_shoe.asset_id);
    absl::PrintF("| cover (DESIGN.md) | value |\n|---|---|\n");
    cover_rows(im->cover, "single frames", "ceiling: the best pose of the catalog shoe (search)");
    for (const auto& r : clips.rows) cover_rows(r.cover, r.name.c_str(), "the catalog shoe at the true pose (IoU; not a ceiling)");
  } else if (args.cover) {
    absl::PrintF("\nThis split has no shoe silhouettes (shoe_silhouettes, shoe_labels or shoe_mask): cover IoU is not measured.\n");
  }
  if (im->pose_shoes == 0) {
    absl::PrintF("\nThis split has no pose labels: Table 3 is not measured.\n");
  }
  if (im->pose_shoes > 0) {
    absl::PrintF("\n| Table 3: keypoints used by PnP | OPA mean | OPA median |\n|---|---|---|\n");
    for (const auto& a : im->ablation) absl::PrintF("| %d | %.2f | %.2f |\n", a.keypoints, a.opa_mean_deg, a.opa_median_deg);
  }
  if (!clips.rows.empty()) {
    absl::PrintF("\nTable 4 on %d clips (Accel in px/s^2; ground truth's own Accel over the same frames):\n\n",
                 clips.clips);
    absl::PrintF("| configuration | frames | recall | side Acc | Accel | truth Accel | OPA mean / median | detector runs | ms/frame |\n");
    absl::PrintF("|---|---|---|---|---|---|---|---|---|\n");
    for (const auto& r : clips.rows) {
      absl::PrintF("| %s | %d | %.3f | %.3f | %.0f | %.0f | %.2f / %.2f | %.0f %% | %.2f |\n", r.name, r.frames, r.recall, r.side_acc,
                   r.accel_px_s2, r.accel_truth_px_s2, r.opa_mean_deg, r.opa_median_deg, 100 * r.detector_fraction,
                   r.ms_per_frame);
    }
    absl::PrintF("\nPipeline stage medians (tracking skips detection): detect %.2f ms (when run), classify %.2f ms, "
                 "KeyPointLoc %.2f ms, PnP + filters %.2f ms per frame\n",
                 stages.detect_ms, stages.classify_ms, stages.keypoints_ms, stages.pose_ms);
  }
  if (!timing.empty()) {
    absl::PrintF("\n| network (%s, 1 thread) | batch | ms per call | ms per image | target per image |\n",
                 args.backend == "xnnpack" ? "XNNPACK" : "OpenCV DNN");
    absl::PrintF("|---|---|---|---|---|\n");
    for (const auto& t : timing) {
      const char* target = t.network == "detector" ? "<= 3" : t.network == "classifier" ? "<= 0.5" : "<= 5";
      absl::PrintF("| %s | %d | %.3f | %.3f | %s |\n", t.network, t.batch, t.ms_per_call, t.ms_per_image, target);
    }
  }
}

// The same figures as JSON (--json): a metric a split cannot measure (NaN) is null.
absl::Status WriteJson(const std::string& path, const dataset::Dataset& split_ref, const evaluation::EvalOptions& o,
                       const Figures& f) {
  const dataset::Dataset* split = &split_ref;
  const evaluation::ImageMetrics* im = &f.im;
  const evaluation::ClipMetrics& clips = f.clips;
  const std::vector<evaluation::NetworkTiming>& timing = f.timing;
  // Built with nlohmann/json: a metric a split cannot measure (NaN) is null, and the
  // split's name is escaped.
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr); };
  nlohmann::ordered_json j = {
      {"split", split->split}, {"images", im->images}, {"shoes", im->shoes}, {"ap50", num(im->ap50)},
      {"side_acc", num(im->side_acc)}, {"side_acc_with_pose", num(im->side_acc_with_pose)},
      {"side_acc_pipeline", num(im->side_acc_pipeline)}, {"mpjpe_px_160", num(im->mpjpe_px_160)},
      {"mpjpe_mm", num(im->mpjpe_mm)}, {"leg_miou", num(im->leg_miou)}, {"opa_mean_deg", num(im->opa_mean_deg)},
      {"opa_median_deg", num(im->opa_median_deg)}, {"opa_true_side_mean_deg", num(im->opa_true_side_mean_deg)},
      {"pnp_failures", im->pnp_failures}, {"recall", num(im->recall)},
      {"false_positives_per_image", num(im->false_positives_per_image)}, {"negative_images", im->negative_images},
      {"false_positives_per_negative", num(im->false_positives_per_negative)}, {"side_shoes", im->side_shoes},
      {"keypoint_shoes", im->keypoint_shoes}, {"pose_shoes", im->pose_shoes}, {"mask_shoes", im->mask_shoes},
      {"pipeline_shoes", im->pipeline_shoes}, {"pipeline_shown", im->pipeline_shown},
      {"pipeline_hidden", im->pipeline_hidden}};
  j["ablation"] = nlohmann::ordered_json::array();
  for (const auto& a : im->ablation) {
    j["ablation"].push_back(
        {{"keypoints", a.keypoints}, {"opa_mean_deg", num(a.opa_mean_deg)}, {"opa_median_deg", num(a.opa_median_deg)}});
  }
  j["clips"] = nlohmann::ordered_json::array();
  for (const auto& r : clips.rows) {
    j["clips"].push_back({{"name", r.name}, {"smoothing", r.smoothing}, {"track_skips_detection", r.track_skips_detection},
                          {"frames", r.frames}, {"recall", num(r.recall)}, {"side_acc", num(r.side_acc)},
                          {"accel_px_s2", num(r.accel_px_s2)}, {"accel_truth_px_s2", num(r.accel_truth_px_s2)},
                          {"opa_mean_deg", num(r.opa_mean_deg)}, {"opa_median_deg", num(r.opa_median_deg)},
                          {"detector_fraction", num(r.detector_fraction)}, {"ms_per_frame", num(r.ms_per_frame)}});
  }
  auto cover_json = [&](const evaluation::CoverStats& c) {
    return nlohmann::ordered_json{
        {"truth_shoes", c.truth_shoes}, {"drawn_shoes", c.drawn_shoes}, {"drawn_on_shoe", c.drawn_on_shoe},
        {"drawn_on_shoe_rate", num(c.drawn_on_shoe_rate())}, {"drawn_on_nothing", c.drawn_on_nothing},
        {"cover_iou_median", num(c.median_cover())}, {"cover_iou_mean", num(c.mean_cover())},
        {"cover_iou_median_drawn", num(c.median_cover_drawn())},
        {"ceiling_median", c.ceiling.empty() ? nlohmann::ordered_json(nullptr) : num(c.median_ceiling())},
        {"ceiling_mean", c.ceiling.empty() ? nlohmann::ordered_json(nullptr) : num(c.mean_ceiling())},
        {"ceiling_over_half", c.ceiling.empty() ? nlohmann::ordered_json(nullptr) : num(c.ceiling_over_half())}};
  };
  j["cover_asset"] = o.drawn_shoe.asset_id;
  j["cover"] = cover_json(im->cover);
  for (size_t i = 0; i < clips.rows.size(); ++i) j["clips"][i]["cover"] = cover_json(clips.rows[i].cover);
  j["timing"] = nlohmann::ordered_json::array();
  for (const auto& t : timing) {
    j["timing"].push_back({{"network", t.network}, {"batch", t.batch}, {"ms_per_call", num(t.ms_per_call)},
                           {"ms_per_image", num(t.ms_per_image)}});
  }
  std::ofstream out(path);
  out << j.dump(2) << "\n";
  if (!out) return absl::InternalError(absl::StrFormat("cannot write '%s'", path));
  absl::FPrintF(stderr, "vton-eval: wrote %s\n", path);
  return absl::OkStatus();
}

// The worst-covered frames as contact strips (--worst PREFIX).
absl::Status WriteWorst(const std::string& prefix, const Figures& f) {
  const evaluation::ImageMetrics* im = &f.im;
  const evaluation::ClipMetrics& clips = f.clips;
  for (const auto& [suffix, frames] : {std::pair{"_frames.jpg", &im->worst}, std::pair{"_clips.jpg", &clips.worst}}) {
    const cv::Mat m = evaluation::Strip(*frames);
    if (m.empty()) continue;
    const std::string path = prefix + suffix;
    if (!cv::imwrite(path, m, {cv::IMWRITE_JPEG_QUALITY, 85})) {
      return absl::InternalError(absl::StrFormat("cannot write '%s'", path));
    }
    absl::FPrintF(stderr, "vton-eval: wrote %s (%zu worst-covered frames)\n", path, frames->size());
  }
  return absl::OkStatus();
}

int Fail(const absl::Status& s, int code = 1) {
  absl::FPrintF(stderr, "vton-eval: %s\n", s.ToString());
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  if (auto code = ParseArgs(argc, argv, &args)) return *code;
  auto split = dataset::LoadDataset(args.data);
  if (!split.ok()) return Fail(split.status());
  auto keypoints = shoe::LoadCanonicalKeypoints(args.keypoints);
  if (!keypoints.ok()) return Fail(keypoints.status());
  evaluation::EvalOptions o = MakeEvalOptions(args);
  if (absl::Status s = o.pipeline.Validate(); !s.ok()) return Fail(s, 2);
  if (args.cover) {
    if (absl::Status s = LoadDrawnShoe(args, &o); !s.ok()) return Fail(s, s.code() == absl::StatusCode::kInvalidArgument ? 2 : 1);
  }
  absl::FPrintF(stderr, "vton-eval: split '%s' (%zu images), inference on %s, with\n  %s\n  %s\n  %s\n", split->split,
                split->images.size(), args.backend, args.detector, args.classifier, args.keypointloc);
  auto figures = Measure(args, *split, *keypoints, o);
  if (!figures.ok()) return Fail(figures.status());
  PrintReport(args, *split, o, *figures);
  if (!args.json.empty()) {
    if (absl::Status s = WriteJson(args.json, *split, o, *figures); !s.ok()) return Fail(s);
  }
  if (!args.worst.empty()) {
    if (absl::Status s = WriteWorst(args.worst, *figures); !s.ok()) return Fail(s);
  }
  return 0;
}
