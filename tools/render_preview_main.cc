// vton-render-preview: renders every catalog shoe (default variant) from three views on
// a plain background through the try-on compositor, as one PNG sheet.
//
//   vton-render-preview [--out FILE] [--catalog FILE]
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "absl/strings/str_format.h"
#include "core/geometry/rigid3.h"
#include "render/compositor.h"
#include "render/egl_context.h"
#include "tools/flags.h"

using namespace vton;

int main(int argc, char** argv) {
  std::string out = "catalog_preview.png", catalog_path = VTON_SOURCE_DIR "/assets/shoes/catalog.json";
  CLI::App app{
      "vton-render-preview: renders every catalog shoe (default variant) from three views on a plain\n"
      "background through the try-on compositor, as one PNG sheet."};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--out", out, "the PNG sheet to write")->type_name("FILE");
  app.add_option("--catalog", catalog_path, "the shoe catalog")->type_name("FILE")
      ->check(vton::tools::ExistingFile());
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto ctx = render::EglContext::Create();
  auto catalog = render::LoadShoeCatalog(catalog_path);
  if (!ctx.ok() || !catalog.ok()) {
    absl::FPrintF(stderr, "error: %s %s\n", ctx.status().ToString(), catalog.status().ToString());
    return 1;
  }
  auto comp = render::TryOnCompositor::Create(*catalog);
  if (!comp.ok()) {
    absl::FPrintF(stderr, "error: %s\n", comp.status().ToString());
    return 1;
  }
  const core::geometry::Intrinsics k{300, 300, 159.5, 119.5, 320, 240};
  cv::Mat bg(240, 320, CV_8UC3, cv::Scalar(200, 200, 200));
  std::vector<cv::Mat> rows;
  const Eigen::Vector3d eyes[] = {{0.35, 0.35, -0.45}, {-0.45, 0.30, 0.35}, {0.02, 0.60, 0.02}};
  for (const auto& e : *catalog) {
    std::vector<cv::Mat> tiles;
    for (int v = 0; v < 3; ++v) {
      render::ShoeToDraw s{e.id, "", v == 1 ? core::shoe::Side::kRight : core::shoe::Side::kLeft,
                           core::geometry::LookAt(eyes[v], {0, 0.04, 0}, Eigen::Vector3d::UnitY())};
      auto img = (*comp)->Composite(bg, k, {s}, {});
      if (!img.ok()) {
        absl::FPrintF(stderr, "error: %s: %s\n", e.id, img.status().ToString());
        return 1;
      }
      cv::putText(*img, absl::StrFormat("%s %s", e.id, core::shoe::SideName(s.side)), {4, 14},
                  cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 160), 1, cv::LINE_AA);
      tiles.push_back(*img);
    }
    cv::Mat row;
    cv::hconcat(tiles, row);
    rows.push_back(row);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  cv::imwrite(out, sheet);
  absl::PrintF("wrote %s (%dx%d) with %zu shoes\n", out, sheet.cols, sheet.rows, catalog->size());
  return 0;
}
