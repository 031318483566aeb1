// vton-annotate-view: draws a dataset's annotations over its images so a person can
// check them -- leg mask (magenta), box and side, the canonical shoe's wireframe
// projected with the stored model/view/projection matrices, and the 40 keypoints
// (filled: visible; ring: hidden, coloured by what hides it) -- and a contact sheet.
//
//   vton-annotate-view --index DIR/index.json [--out OUTDIR] [--sheet FILE.png]
//                      [--count N] [--cols C] [--tile-width PX] [--plain]
//   --plain: the images alone (to see what the networks see)
#include <algorithm>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "absl/strings/str_format.h"
#include "core/dataset/dataset.h"
#include "core/pose/gl_camera.h"
#include "core/shoe/shoe_model.h"
#include "tools/flags.h"

namespace fs = std::filesystem;
using namespace vton::core;

namespace {

// Model space point -> frame pixel through P * V * M (the stored GL matrices).
bool ProjectGl(const dataset::ShoeAnnotation& s, int w, int h, const Eigen::Vector3d& p, cv::Point2f* out) {
  const Eigen::Vector4d clip = s.projection * s.view * s.model * p.homogeneous();
  if (clip.w() <= 1e-6) return false;
  const Eigen::Vector3d win = pose::GlWindowFromClip(clip, w, h);
  const Eigen::Vector2d px = pose::CvPixelFromGlWindow(win.head<2>(), h);
  *out = cv::Point2f(float(px.x()), float(px.y()));
  return true;
}

cv::Mat Draw(const dataset::Dataset& ds, const dataset::ImageAnnotation& im, const shoe::Mesh& left,
             const shoe::Mesh& right, bool plain) {
  cv::Mat img = cv::imread(ds.root + "/" + im.file, cv::IMREAD_COLOR);
  if (img.empty()) img = cv::Mat(im.height, im.width, CV_8UC3, cv::Scalar(40, 40, 40));
  if (plain) return img;
  if (!im.mask.empty()) {
    const cv::Mat mask = cv::imread(ds.root + "/" + im.mask, cv::IMREAD_GRAYSCALE);
    if (mask.size() == img.size()) {
      cv::Mat tint(img.size(), CV_8UC3, cv::Scalar(255, 0, 255));
      cv::Mat blended;
      cv::addWeighted(img, 0.6, tint, 0.4, 0, blended);
      blended.copyTo(img, mask > 127);
    }
  }
  for (const auto& s : im.shoes) {
    const cv::Scalar colour = s.side == shoe::Side::kLeft ? cv::Scalar(80, 220, 80) : cv::Scalar(0, 160, 255);
    const shoe::Mesh& mesh = s.side == shoe::Side::kLeft ? left : right;
    for (size_t t = 0; t < mesh.triangles.size(); t += 7) {  // a sparse wireframe
      cv::Point2f p[3];
      bool ok = true;
      for (int k = 0; k < 3; ++k) ok &= ProjectGl(s, im.width, im.height, mesh.vertices[mesh.triangles[t][k]].cast<double>(), &p[k]);
      if (!ok) continue;
      for (int k = 0; k < 3; ++k) cv::line(img, p[k], p[(k + 1) % 3], colour * 0.6, 1, cv::LINE_AA);
    }
    cv::rectangle(img, cv::Rect2f(s.box_px.x, s.box_px.y, s.box_px.width, s.box_px.height), colour, 2);
    cv::putText(img, absl::StrFormat("%s %s", shoe::SideName(s.side), s.asset), {int(s.box_px.x), int(s.box_px.y) - 4},
                cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv::LINE_AA);
    for (size_t k = 0; k < s.keypoints_px.size(); ++k) {
      const cv::Point2f p(float(s.keypoints_px[k].x()), float(s.keypoints_px[k].y()));
      const char why = k < s.hidden_by.size() ? s.hidden_by[k] : '.';
      if (s.visible[k]) {
        cv::circle(img, p, 3, cv::Scalar(0, 255, 255), cv::FILLED, cv::LINE_AA);
      } else if (why != 'o') {
        const cv::Scalar c = why == 'L' ? cv::Scalar(255, 0, 255) : why == 'S' ? cv::Scalar(255, 128, 0) : cv::Scalar(128, 128, 128);
        cv::circle(img, p, 3, c, 1, cv::LINE_AA);
      }
    }
  }
  return img;
}

}  // namespace

int main(int argc, char** argv) {
  std::string index, out_dir, sheet;
  int count = 16, cols = 4, tile_width = 320;
  bool plain = false;
  CLI::App app{
      "vton-annotate-view: draws a dataset's annotations over its images so a person can check them --\n"
      "leg mask (magenta), box and side, the canonical shoe's wireframe projected with the stored\n"
      "model/view/projection matrices, and the 40 keypoints (filled: visible; ring: hidden, coloured by\n"
      "what hides it) -- and a contact sheet."};
  vton::tools::UseToolDefaults(&app);
  constexpr int kMaxInt = std::numeric_limits<int>::max();
  app.add_option("--index", index, "the dataset's index.json")->type_name("DIR/index.json")->required()
      ->check(vton::tools::ExistingFile());
  auto* outputs = app.add_option_group("Output", "at least one of --out and --sheet");
  outputs->add_option("--out", out_dir, "write every image, annotated, as OUTDIR/NNNNNN.png")->type_name("OUTDIR");
  outputs->add_option("--sheet", sheet, "write a contact sheet of the first --count images")->type_name("FILE.png");
  outputs->require_option(1, 0);
  app.add_option("--count", count, "images on the contact sheet")->type_name("N");
  app.add_option("--cols", cols, "tiles per row of the sheet (less counts as 1)")->type_name("C")
      ->transform(CLI::Bound(1, kMaxInt).description(""));
  app.add_option("--tile-width", tile_width, "tile width on the sheet (less than 32 counts as 32)")->type_name("PX")
      ->transform(CLI::Bound(32, kMaxInt).description(""));
  app.add_flag("--plain", plain, "the images alone (to see what the networks see)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto ds = dataset::LoadDataset(index);
  if (!ds.ok()) {
    absl::FPrintF(stderr, "error: %s\n", ds.status().ToString());
    return 1;
  }
  const auto& params = shoe::ProceduralCatalog().front().params;
  const shoe::Mesh left = *shoe::BuildShoeMesh(params, shoe::Side::kLeft);
  const shoe::Mesh right = *shoe::BuildShoeMesh(params, shoe::Side::kRight);
  if (!out_dir.empty()) fs::create_directories(out_dir);
  std::vector<cv::Mat> tiles;
  const int n = std::min<int>(count, static_cast<int>(ds->images.size()));
  for (int i = 0; i < static_cast<int>(ds->images.size()) && (i < n || !out_dir.empty()); ++i) {
    cv::Mat img = Draw(*ds, ds->images[i], left, right, plain);
    if (!out_dir.empty()) cv::imwrite(absl::StrFormat("%s/%06d.png", out_dir, i), img);
    if (i < n) {
      cv::Mat tile;
      cv::resize(img, tile, {tile_width, tile_width * img.rows / img.cols}, 0, 0, cv::INTER_AREA);
      tiles.push_back(tile);
    }
  }
  if (!sheet.empty() && !tiles.empty()) {
    std::vector<cv::Mat> rows;
    for (size_t r = 0; r * cols < tiles.size(); ++r) {
      std::vector<cv::Mat> row;
      for (int c = 0; c < cols; ++c) {
        const size_t k = r * cols + c;
        row.push_back(k < tiles.size() ? tiles[k] : cv::Mat::zeros(tiles[0].size(), CV_8UC3));
      }
      cv::Mat joined;
      cv::hconcat(row, joined);
      rows.push_back(joined);
    }
    cv::Mat all;
    cv::vconcat(rows, all);
    cv::imwrite(sheet, all);
    absl::PrintF("wrote contact sheet %s (%d images)\n", sheet, static_cast<int>(tiles.size()));
  }
  if (!out_dir.empty()) absl::PrintF("wrote %zu annotated images to %s\n", ds->images.size(), out_dir);
  return 0;
}
