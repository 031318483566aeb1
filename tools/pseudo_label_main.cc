// vton-pseudo-label: KeyPointLoc keypoints for real photos from their shoe masks
// (core/evaluation/pseudo_labels.h): the networks' pose of each labelled shoe, refined
// to its mask with the catalog shoe, gives the 40 keypoints and the side.
//
//   vton-pseudo-label --data DIR/index.json --out DIR/NAME.json [--models DIR]
//                     [--min-iou X] [--min-side-confidence P] [--max-turn DEG] [--max-images N] [--asset ID] [--shard I/N]
//
// The labelled index goes next to the input (its paths are relative to that folder).
// Run it on a render split first: there the true keypoints are known, and the summary
// gives the labels' error beside KeyPointLoc's own.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>

#include "absl/strings/str_format.h"
#include "core/evaluation/pseudo_labels.h"
#include "render/catalog.h"
#include "render/compositor.h"
#include "tools/flags.h"

using namespace vton::core;

int main(int argc, char** argv) {
  std::string data, out, models = VTON_SOURCE_DIR "/assets/models";
  std::string keypoints_path = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
  std::string catalog_path = VTON_SOURCE_DIR "/assets/shoes/catalog.json", asset = "materials_variants_shoe";
  double cover_scale = 1.0;  // the canonical keypoints' own size (the compositor draws at 1.04)
  evaluation::PseudoLabelOptions o;
  CLI::App app{"vton-pseudo-label: KeyPointLoc keypoints for real photos, fitted to their shoe masks"};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--data", data, "the split's index.json (with shoe masks or silhouettes)")
      ->type_name("DIR/index.json")->required()->check(vton::tools::ExistingFile());
  app.add_option("--out", out, "the labelled index, in the same folder as --data")->type_name("DIR/NAME.json")->required();
  app.add_option("--models", models, "folder of classifier.onnx and keypointloc.onnx")->type_name("DIR")
      ->check(vton::tools::ExistingDirectory());
  app.add_option("--keypoints", keypoints_path, "the canonical keypoints")->type_name("FILE");
  app.add_option("--catalog", catalog_path, "the shoe catalog")->type_name("FILE")->check(vton::tools::ExistingFile());
  app.add_option("--asset", asset, "the catalog shoe fitted to the masks");
  app.add_option("--cover-scale", cover_scale, "the fitted shoe's scale (1: the size the keypoints live on)")->check(CLI::Range(0.5, 2.0));
  app.add_option("--min-iou", o.min_iou, "keep a label whose fitted pose covers the mask at least this well")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--min-side-confidence", o.min_side_confidence,
                 "keep a label whose side (classifier and pair of feet) has at least this probability")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--max-turn", o.max_turn_deg, "... and turned at most this far from the networks' pose (deg)")
      ->check(CLI::Range(1.0, 180.0));
  std::string shard;
  app.add_option("--shard", shard, "label only images i with i % N == I, and write only those (to run N processes)")
      ->type_name("I/N");
  app.add_option("--max-images", o.max_images, "label at most N images (0: all)")->type_name("N")
      ->check(vton::tools::AtLeast(0));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  namespace fs = std::filesystem;
  if (fs::absolute(out).parent_path().lexically_normal() != fs::absolute(data).parent_path().lexically_normal()) {
    absl::FPrintF(stderr, "vton-pseudo-label: --out '%s' must be in the folder of --data '%s' (its paths are relative)\n",
                  out, data);
    return 2;
  }
  if (fs::absolute(out).lexically_normal() == fs::absolute(data).lexically_normal()) {
    absl::FPrintF(stderr, "vton-pseudo-label: --out '%s' would overwrite --data\n", out);
    return 2;
  }
  auto split = dataset::LoadDataset(data);
  auto keypoints = split.ok() ? shoe::LoadCanonicalKeypoints(keypoints_path) : split.status();
  if (!keypoints.ok()) {
    absl::FPrintF(stderr, "vton-pseudo-label: %s\n", keypoints.status().ToString());
    return 1;
  }
  if (!shard.empty()) {
    int index = -1, count = 0;
    int read = 0;
    if (std::sscanf(shard.c_str(), "%d/%d%n", &index, &count, &read) != 2 || read != static_cast<int>(shard.size()) ||
        count < 1 || index < 0 || index >= count) {
      absl::FPrintF(stderr, "vton-pseudo-label: --shard '%s' is not I/N with 0 <= I < N\n", shard);
      return 2;
    }
    std::vector<dataset::ImageAnnotation> mine;
    for (size_t i = index; i < split->images.size(); i += count) mine.push_back(std::move(split->images[i]));
    split->images = std::move(mine);
  }
  o.pipeline.detector_model.path = models + "/detector.onnx";
  o.pipeline.classifier_model.path = models + "/classifier.onnx";
  o.pipeline.keypointloc_model.path = models + "/keypointloc.onnx";
  auto catalog = vton::render::LoadShoeCatalog(catalog_path);
  if (!catalog.ok()) {
    absl::FPrintF(stderr, "vton-pseudo-label: %s\n", catalog.status().ToString());
    return 1;
  }
  const vton::render::CatalogEntry* entry = nullptr;
  for (const auto& e : *catalog) {
    if (e.id == asset) entry = &e;
  }
  if (!entry) {
    absl::FPrintF(stderr, "vton-pseudo-label: --asset '%s' is not in %s\n", asset, catalog_path);
    return 2;
  }
  auto fine = vton::render::LoadDrawnSilhouette(*entry, cover_scale, 0.002);
  auto coarse = fine.ok() ? vton::render::LoadDrawnSilhouette(*entry, cover_scale, 0.006) : fine.status();
  if (!coarse.ok()) {
    absl::FPrintF(stderr, "vton-pseudo-label: %s\n", coarse.status().ToString());
    return 1;
  }
  o.drawn_shoe = {asset, std::make_shared<const shoe::ShoeSilhouette>(std::move(*fine)),
                  std::make_shared<const shoe::ShoeSilhouette>(std::move(*coarse))};
  const auto t0 = std::chrono::steady_clock::now();
  absl::FPrintF(stderr, "vton-pseudo-label: %zu images of '%s', fitting '%s' (min IoU %.2f, max turn %.0f deg)\n",
                split->images.size(), data, asset, o.min_iou, o.max_turn_deg);
  auto report = evaluation::PseudoLabel(*keypoints, o, &*split, stderr);
  if (!report.ok()) {
    absl::FPrintF(stderr, "vton-pseudo-label: %s\n", report.status().ToString());
    return 1;
  }
  if (o.max_images > 0 && static_cast<size_t>(o.max_images) < split->images.size()) split->images.resize(o.max_images);
  if (absl::Status s = dataset::SaveDataset(*split, out); !s.ok()) {
    absl::FPrintF(stderr, "vton-pseudo-label: %s\n", s.ToString());
    return 1;
  }
  absl::PrintF("%s", evaluation::FormatPseudoLabelReport(*report));
  absl::PrintF("wrote %s in %.0f s\n", out,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}
