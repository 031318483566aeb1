#pragma once

#include <Eigen/Core>
#include <map>
#include <memory>
#include <string>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "core/shoe/shoe_model.h"
#include "render/shoe_asset.h"

namespace vton::render {

// Light in the OpenGL camera frame (x right, y up, looking down -z).
struct Lighting {
  Eigen::Vector3f key_direction{-0.3f, 0.8f, 0.5f};   // toward the light (normalized on use)
  Eigen::Vector3f key_rgb{1.0f, 0.97f, 0.92f};
  Eigen::Vector3f sky_rgb{0.55f, 0.58f, 0.62f};       // hemisphere ambient from above
  Eigen::Vector3f ground_rgb{0.22f, 0.20f, 0.18f};    // ... and from below
  Eigen::Vector3f up{0.0f, 1.0f, 0.0f};               // world up in the camera frame
  float exposure = 1.0f;
};

// A side cue for synthetic data: real shoes differ between feet mostly by what is on
// their outer side (a logo, a stripe), which the procedural shoes lack. The mark is a
// tapering stripe from from_xy to to_xy (canonical model space x toe, y up, metres) on
// the outer side (+z for a right shoe, -z for a left one, DESIGN.md), in rgb.
struct SideMark {
  bool enabled = false;
  core::shoe::Side side = core::shoe::Side::kRight;
  Eigen::Matrix4d canonical_from_mesh = Eigen::Matrix4d::Identity();  // the drawn side's canonical space
  Eigen::Vector2f from_xy{-0.09f, 0.05f}, to_xy{0.05f, 0.025f};
  float half_width_m = 0.008f;
  Eigen::Vector3f rgb{1, 1, 1};
  // Offset lacing, the cue seen from above and in front, where the outer side is edge-on:
  // real lacing and throats run off the shoe's centre line toward the inner (big-toe)
  // side, the more so toward the toe. A band of lace crossings on the up-facing surfaces
  // between x = lacing_from_x (ankle end) and lacing_to_x (toe end); its centre line lies
  // lacing_offset_m.x() (ankle end) to .y() (toe end) toward the inner side.
  bool lacing = false;
  float lacing_from_x = -0.04f, lacing_to_x = 0.07f;
  Eigen::Vector2f lacing_offset_m{0.002f, 0.018f};
  float lacing_half_width_m = 0.011f;
  float lacing_period_m = 0.012f;  // one lace crossing and one gap
  Eigen::Vector3f lacing_rgb{0.95f, 0.95f, 0.95f};
};

// A shoe asset uploaded to the GPU of the current context (VAOs, buffers, textures).
class GpuShoe {
 public:
  ~GpuShoe();
  GpuShoe(const GpuShoe&) = delete;
  GpuShoe& operator=(const GpuShoe&) = delete;
  const std::vector<std::string>& variants() const { return variants_; }
  // GL name of the base-colour texture of the first material (0 if none).
  unsigned base_texture() const { return mats_.empty() ? 0 : mats_[0].base; }

 private:
  friend class ShoeRenderer;
  GpuShoe() = default;
  struct Prim {
    unsigned vao = 0, vbo = 0, ebo = 0;
    int count = 0;
    int material = 0;
    std::map<int, int> variant_materials;
  };
  struct Mat {
    unsigned base = 0, normal = 0, occlusion = 0, metal_rough = 0;
    Eigen::Vector4f base_factor;
    float metallic = 1, roughness = 1, normal_scale = 1, occlusion_strength = 1;
    bool has_normal = false;
    bool double_sided = false;
  };
  std::vector<Prim> prims_;
  std::vector<Mat> mats_;
  std::vector<unsigned> textures_;
  std::vector<std::string> variants_;
};

// Draws try-on layers into the currently bound framebuffer of the current context:
// the camera frame as background, soft contact shadows, and glTF shoes with
// metallic-roughness shading (hemisphere ambient + one key light, normal and
// occlusion maps), optionally hidden where a screen-space occlusion mask (the leg) is
// set. Matrices are OpenGL modelview/projection (core/pose/gl_camera.h). Not
// thread-safe: use on the render thread that owns the context.
class ShoeRenderer {
 public:
  static absl::StatusOr<std::unique_ptr<ShoeRenderer>> Create();
  ~ShoeRenderer();

  absl::StatusOr<std::unique_ptr<GpuShoe>> Upload(const ShoeAssetData& asset);

  // The frame (CV_8UC3 BGR, row 0 on top) fills the viewport; depth is cleared.
  void DrawBackground(const cv::Mat& frame_bgr);
  // The same for an image uploaded once with UploadBackground (a texture the renderer
  // owns until it is destroyed): for backgrounds drawn many times.
  unsigned UploadBackground(const cv::Mat& image_bgr);
  void DrawBackground(unsigned texture);
  // Screen-space occluder in [0, 1] (CV_8U 0..255 or CV_32F), row 0 on top, any size
  // (stretched to the viewport): shoe and shadow pixels are hidden by its value.
  // Empty = nothing hides the shoe.
  void SetOcclusionMask(const cv::Mat& mask);
  // Soft elliptical shadow on the ground plane y = 0 of the model, under the sole.
  void DrawContactShadow(const Eigen::Matrix4d& modelview, const Eigen::Matrix4d& projection,
                         float length_m, float width_m, float strength = 0.55f);
  // One shoe. `variant` indexes asset variants (-1 = default materials); `tint`
  // multiplies the base colour and `base_texture_override`, when not 0, replaces every
  // base-colour texture (domain randomization; defaults = as authored).
  void DrawShoe(const GpuShoe& shoe, int variant, const Eigen::Matrix4d& modelview,
                const Eigen::Matrix4d& projection, const Lighting& lighting,
                const Eigen::Vector4f& tint = Eigen::Vector4f::Ones(), unsigned base_texture_override = 0,
                const SideMark& mark = {});
  // Label pass: every fragment gets R = id / 255 and, in G (high byte) and B (low
  // byte), its distance along the view axis in millimetres (0..65535). Decode with
  // DecodeLabel(). Draw into a target without multisampling so labels are not blended.
  void DrawLabel(const GpuShoe& shoe, const Eigen::Matrix4d& modelview,
                 const Eigen::Matrix4d& projection, int id);
  // Raw triangles in model space with a flat colour (legs and other proxies).
  void DrawTrianglesFlat(const std::vector<Eigen::Vector3f>& triangle_vertices,
                         const Eigen::Matrix4d& modelview, const Eigen::Matrix4d& projection,
                         const Eigen::Vector4f& rgba);

  // Label image (CV_8UC3 BGR from a label pass) -> id (CV_8U) and depth in mm (CV_16U).
  static void DecodeLabel(const cv::Mat& label_bgr, cv::Mat* id, cv::Mat* depth_mm);

 private:
  ShoeRenderer() = default;
  unsigned label_prog_ = 0;
  unsigned shoe_prog_ = 0, flat_prog_ = 0, bg_prog_ = 0, shadow_prog_ = 0;
  unsigned quad_vao_ = 0, quad_vbo_ = 0, bg_tex_ = 0, occ_tex_ = 0, scratch_vao_ = 0, scratch_vbo_ = 0;
  unsigned white_tex_ = 0, flat_normal_tex_ = 0;
  bool has_occlusion_ = false;
  std::vector<unsigned> background_textures_;
};

}  // namespace vton::render
