// vton-keypoints: keypoint selection on the canonical shoe (paper §3.4, Table 2).
//
//   vton-keypoints                 print the table for J = 8, 12, 16, 20, 40
//   vton-keypoints --write PATH    also write the 40 keypoints (the shipped file is
//                                  assets/keypoints/canonical_shoe_40.json)
//   vton-keypoints --export-obj DIR  write every procedural catalog shape (left shoe)
//                                  as a Wavefront OBJ, to look at in any 3D viewer
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "core/shoe/canonical_keypoints.h"
#include "core/shoe/keypoint_selection.h"
#include "core/shoe/shoe_model.h"
#include "tools/flags.h"

namespace shoe = vton::core::shoe;

namespace {

void PrintRow(const char* model, int j, const shoe::KeypointSelection& sel, double unit_scale,
              int views) {
  const auto& c = sel.conditioning;
  absl::PrintF("%-6s %4d %10.3f   %9.3f %9.3f %9.3f   %3d / %5.1f of %d\n", model, j,
               c.condition_number, unit_scale * c.singular_values[0],
               unit_scale * c.singular_values[1], unit_scale * c.singular_values[2],
               sel.min_visible, sel.mean_visible, views);
}

bool ExportObj(const std::string& dir) {
  for (const auto& shape : shoe::ProceduralCatalog()) {
    auto mesh = shoe::BuildShoeMesh(shape.params, shoe::Side::kLeft);
    if (!mesh.ok()) {
      absl::FPrintF(stderr, "error: %s: %s\n", shape.id, mesh.status().ToString());
      return false;
    }
    const std::string path = dir + "/" + shape.id + ".obj";
    std::ofstream out(path);
    out << "# " << shape.name << ", VTONShoes procedural catalog, model space in metres\n";
    for (const auto& v : mesh->vertices) out << absl::StrFormat("v %.6f %.6f %.6f\n", v.x(), v.y(), v.z());
    for (const auto& n : mesh->normals) out << absl::StrFormat("vn %.4f %.4f %.4f\n", n.x(), n.y(), n.z());
    for (const auto& t : mesh->triangles) {
      out << absl::StrFormat("f %d//%d %d//%d %d//%d\n", t[0] + 1, t[0] + 1, t[1] + 1, t[1] + 1,
                             t[2] + 1, t[2] + 1);
    }
    if (!out) {
      absl::FPrintF(stderr, "error: cannot write %s\n", path);
      return false;
    }
    const auto size = mesh->Bounds().sizes();
    absl::PrintF("wrote %-28s %5zu triangles, %.0f x %.0f x %.0f mm\n", path,
                 mesh->triangles.size(), 1000 * size.x(), 1000 * size.y(), 1000 * size.z());
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string write_path, obj_dir;
  CLI::App app{
      "vton-keypoints: keypoint selection on the canonical shoe (paper §3.4, Table 2). With no flags it\n"
      "prints the table for J = 8, 12, 16, 20, 40."};
  vton::tools::UseToolDefaults(&app);
  app.add_option("--write", write_path,
                 "also write the 40 keypoints (shipped: assets/keypoints/canonical_shoe_40.json)")
      ->type_name("PATH");
  app.add_option("--export-obj", obj_dir,
                 "instead: every procedural catalog shape (left shoe) as DIR/ID.obj")
      ->type_name("DIR");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (!obj_dir.empty()) return ExportObj(obj_dir) ? 0 : 1;
  shoe::KeypointSelectionOptions options;
  const int views = options.view_samples;

  auto mesh = shoe::BuildShoeMesh(shoe::ProceduralCatalog().front().params, shoe::Side::kLeft);
  if (!mesh.ok()) {
    absl::FPrintF(stderr, "error: %s\n", mesh.status().ToString());
    return 1;
  }
  std::vector<Eigen::Vector3d> shoe_pts, shoe_nrm;
  for (size_t i = 0; i < mesh->vertices.size(); ++i) {
    shoe_pts.push_back(mesh->vertices[i].cast<double>());
    shoe_nrm.push_back(mesh->normals[i].cast<double>());
  }
  const shoe::SurfaceCandidates box = shoe::BoxSurfaceCandidates({6, 4, 2}, 1.0);

  absl::PrintF("Keypoint selection (paper Table 2): singular values of the centred point set\n");
  absl::PrintF("canonical shoe: %zu mesh vertices as candidates, singular values in mm;\n",
               shoe_pts.size());
  absl::PrintF("cube: the paper's centred 6x4x2 box, %zu surface grid points.\n", box.points.size());
  absl::PrintF("visible = points facing the camera, fewest / mean over %d views of the sphere\n\n",
               views);
  absl::PrintF("%-6s %4s %10s   %29s   %s\n", "model", "J", "cond", "singular values", "visible");
  {
    // The paper's reference row: the 8 corners of the box.
    std::vector<Eigen::Vector3d> corners;
    for (int i = 0; i < 8; ++i) corners.emplace_back(i & 1 ? 3 : -3, i & 2 ? 2 : -2, i & 4 ? 1 : -1);
    const shoe::Conditioning c = shoe::ComputeConditioning(corners);
    absl::PrintF("%-6s %4d %10.3f   %9.3f %9.3f %9.3f   (the 8 corners, paper Table 2)\n",
                 "cube", 8, c.condition_number, c.singular_values[0], c.singular_values[1],
                 c.singular_values[2]);
  }
  for (const char* model : {"cube", "shoe"}) {
    const bool is_shoe = std::string(model) == "shoe";
    for (int j : {8, 12, 16, 20, 40}) {
      options.count = j;
      auto sel = is_shoe ? shoe::SelectKeypoints(shoe_pts, shoe_nrm, options)
                         : shoe::SelectKeypoints(box.points, box.normals, options);
      if (!sel.ok()) {
        absl::FPrintF(stderr, "error: %s J=%d: %s\n", model, j, sel.status().ToString());
        return 1;
      }
      PrintRow(model, j, *sel, is_shoe ? 1000.0 : 1.0, views);
    }
  }

  if (!write_path.empty()) {
    options.count = shoe::kNumKeypoints;
    auto kps = shoe::SelectCanonicalKeypoints(options);
    if (!kps.ok()) {
      absl::FPrintF(stderr, "error: %s\n", kps.status().ToString());
      return 1;
    }
    if (auto s = shoe::SaveCanonicalKeypoints(*kps, write_path); !s.ok()) {
      absl::FPrintF(stderr, "error: %s\n", s.ToString());
      return 1;
    }
    absl::PrintF("\nwrote %d keypoints to %s\n", kps->size(), write_path);
  }
  return 0;
}
