#pragma once

#include <Eigen/Core>
#include <array>
#include <map>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/shoe/shoe_model.h"

namespace vton::render {

// A shoe asset on the CPU, as read from glTF 2.0: triangle primitives with node
// transforms baked in (asset space, metres), metallic-roughness materials with their
// textures decoded, and the colour variants of KHR_materials_variants.
struct PbrMaterial {
  std::string name;
  Eigen::Vector4f base_color_factor = Eigen::Vector4f::Ones();
  float metallic_factor = 1.0f;
  float roughness_factor = 1.0f;
  float normal_scale = 1.0f;
  float occlusion_strength = 1.0f;
  // Textures (CV_8UC3 or CV_8UC4, RGB(A) order, row 0 = texture coordinate v = 0);
  // empty when absent. ORM: occlusion in R, roughness in G, metalness in B (glTF).
  cv::Mat base_color;
  cv::Mat normal;
  cv::Mat occlusion;           // R channel used
  cv::Mat metallic_roughness;  // G roughness, B metalness
  bool double_sided = false;
  bool repeat = false;  // textures wrap (tiled floors) instead of clamping
};

struct Primitive {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector2f> uvs;  // glTF convention: (0, 0) = top-left of the texture
  std::vector<uint32_t> indices;
  int material = 0;                        // default material
  std::map<int, int> variant_materials;    // variant index -> material
};

struct ShoeAssetData {
  std::vector<Primitive> primitives;
  std::vector<PbrMaterial> materials;
  std::vector<std::string> variants;  // KHR_materials_variants names, in file order
};

// Loads a .gltf or .glb file. Images are decoded with OpenCV. Errors name the file
// and what is missing (no triangles, an unsupported primitive mode, a bad accessor).
absl::StatusOr<ShoeAssetData> LoadGltfShoe(const std::string& path);

// Procedural textures of a catalog shoe (deterministic in `seed`), in asset texture
// space: the mesh's uvs are (along 0 heel .. 1 toe, around/up).
struct ProceduralLook {
  std::string id;                       // variant id, e.g. "white"
  Eigen::Vector3f upper_rgb{0.9f, 0.9f, 0.9f};
  Eigen::Vector3f accent_rgb{0.1f, 0.1f, 0.1f};  // stitching, laces, eyelets
  Eigen::Vector3f sole_rgb{0.95f, 0.95f, 0.92f};
  float roughness = 0.7f;
};

// Writes a procedural shoe as a self-contained .glb: sole and upper primitives with
// PNG textures (stitching, lace and sole tread drawn procedurally) and one
// KHR_materials_variants variant per look. The mesh is written as built (a RIGHT shoe).
absl::Status WriteProceduralGlb(const core::shoe::Mesh& right_shoe,
                                const std::vector<ProceduralLook>& looks,
                                const std::string& path);

}  // namespace vton::render
