#include "render/shoe_renderer.h"

#include <GLES3/gl3.h>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace vton::render {
namespace {

constexpr const char* kShoeVs = R"(#version 300 es
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_nrm;
layout(location = 2) in vec2 a_uv;
uniform mat4 u_modelview;
uniform mat4 u_projection;
uniform mat3 u_normal_matrix;
uniform mat4 u_mark_from_mesh;
out vec3 v_pos;
out vec3 v_nrm;
out vec2 v_uv;
out vec3 v_mark;
out vec3 v_mark_nrm;
void main() {
  vec4 p = u_modelview * vec4(a_pos, 1.0);
  v_mark = (u_mark_from_mesh * vec4(a_pos, 1.0)).xyz;
  v_mark_nrm = mat3(u_mark_from_mesh) * a_nrm;  // rotation, uniform scale, mirror: y stays up
  v_pos = p.xyz;
  v_nrm = normalize(u_normal_matrix * a_nrm);
  v_uv = a_uv;
  gl_Position = u_projection * p;
})";

// Metallic-roughness shading (GGX specular, Lambert diffuse), hemisphere ambient plus
// one key light, normal mapping with a cotangent frame from screen derivatives (no
// tangents needed), glTF occlusion; alpha from the screen-space occlusion mask.
constexpr const char* kShoeFs = R"(#version 300 es
precision highp float;
in vec3 v_pos;
in vec3 v_nrm;
in vec2 v_uv;
in vec3 v_mark;
in vec3 v_mark_nrm;
uniform bool u_mark;
uniform bool u_lacing;
uniform vec4 u_lacing_span;  // from x, to x, offset at from, offset at to (toward the inner side)
uniform vec2 u_lacing_band;  // half width, period
uniform vec3 u_lacing_rgb;
uniform vec3 u_mark_rgb;
uniform float u_mark_lateral;
uniform vec4 u_mark_segment;
uniform float u_mark_half_width;
uniform sampler2D u_base;
uniform sampler2D u_normal;
uniform sampler2D u_occl;
uniform sampler2D u_mr;
uniform sampler2D u_mask;
uniform vec4 u_base_factor;
uniform float u_metallic;
uniform float u_roughness;
uniform float u_normal_scale;
uniform float u_occl_strength;
uniform bool u_has_normal;
uniform bool u_has_mask;
uniform vec2 u_viewport;
uniform vec3 u_key_dir;
uniform vec3 u_key_rgb;
uniform vec3 u_sky;
uniform vec3 u_ground;
uniform vec3 u_up;
uniform float u_exposure;
out vec4 o;
void main() {
  vec4 tex = texture(u_base, v_uv);
  vec3 albedo = pow(tex.rgb, vec3(2.2)) * u_base_factor.rgb;  // the glTF factor is linear
  float base_alpha = tex.a * u_base_factor.a;
  // The side mark (SideMark): a stripe on the shoe's outer side, in canonical space.
  if (u_mark && v_mark.z * u_mark_lateral > 0.018) {
    vec2 a = u_mark_segment.xy, b = u_mark_segment.zw, q = v_mark.xy - a;
    float t = clamp(dot(q, b - a) / dot(b - a, b - a), 0.0, 1.0);
    if (length(q - t * (b - a)) < u_mark_half_width * (1.0 - 0.6 * t)) albedo = pow(u_mark_rgb, vec3(2.2));
  }
  // Offset lacing (SideMark::lacing): on up-facing surfaces above the sole, a band of
  // lace crossings whose centre line runs off the centre toward the inner side (-z for a
  // right shoe, +z for a left one).
  if (u_lacing && v_mark.y > 0.025 && normalize(v_mark_nrm).y > 0.5) {
    float t = (v_mark.x - u_lacing_span.x) / (u_lacing_span.y - u_lacing_span.x);
    if (t >= 0.0 && t <= 1.0) {
      float centre = -u_mark_lateral * mix(u_lacing_span.z, u_lacing_span.w, t);
      if (abs(v_mark.z - centre) < u_lacing_band.x) {
        float lace = fract((v_mark.x - u_lacing_span.x) / u_lacing_band.y) < 0.5 ? 1.0 : 0.3;
        albedo = pow(u_lacing_rgb * lace, vec3(2.2));
      }
    }
  }
  vec3 n = normalize(v_nrm);
  if (!gl_FrontFacing) n = -n;
  if (u_has_normal) {
    vec3 dp1 = dFdx(v_pos), dp2 = dFdy(v_pos);
    vec2 duv1 = dFdx(v_uv), duv2 = dFdy(v_uv);
    vec3 dp2perp = cross(dp2, n), dp1perp = cross(n, dp1);
    vec3 t = dp2perp * duv1.x + dp1perp * duv2.x;
    vec3 b = dp2perp * duv1.y + dp1perp * duv2.y;
    float m = max(dot(t, t), dot(b, b));
    if (m > 1e-20) {
      float inv = inversesqrt(m);
      vec3 tn = texture(u_normal, v_uv).xyz * 2.0 - 1.0;
      tn.y = -tn.y;  // glTF v runs down the image, the map's +Y up
      tn.xy *= u_normal_scale;
      n = normalize(mat3(t * inv, b * inv, n) * tn);
    }
  }
  float ao = mix(1.0, texture(u_occl, v_uv).r, u_occl_strength);
  vec4 mr = texture(u_mr, v_uv);
  float rough = clamp(mr.g * u_roughness, 0.05, 1.0);
  float metal = clamp(mr.b * u_metallic, 0.0, 1.0);
  vec3 v = normalize(-v_pos);
  vec3 l = normalize(u_key_dir);
  vec3 h = normalize(l + v);
  float ndl = max(dot(n, l), 0.0);
  float ndv = max(dot(n, v), 1e-3);
  float ndh = max(dot(n, h), 0.0);
  vec3 f0 = mix(vec3(0.04), albedo, metal);
  vec3 diffuse = albedo * (1.0 - metal);
  float a2 = rough * rough * rough * rough;
  float dd = ndh * ndh * (a2 - 1.0) + 1.0;
  float d = a2 / (3.14159 * dd * dd);
  float k = (rough + 1.0) * (rough + 1.0) / 8.0;
  float g = (ndl / (ndl * (1.0 - k) + k)) * (ndv / (ndv * (1.0 - k) + k));
  vec3 f = f0 + (1.0 - f0) * pow(1.0 - max(dot(h, v), 0.0), 5.0);
  vec3 spec = d * g * f / max(4.0 * ndl * ndv, 1e-3);
  float hemi = 0.5 + 0.5 * dot(n, normalize(u_up));
  vec3 ambient = mix(u_ground, u_sky, hemi);
  vec3 color = (diffuse + f0 * 0.5) * ambient * ao + (diffuse + spec) * u_key_rgb * ndl;
  color = pow(clamp(color * u_exposure, 0.0, 1.0), vec3(1.0 / 2.2));
  float alpha = 1.0;
  if (u_has_mask) {
    alpha = 1.0 - texture(u_mask, vec2(gl_FragCoord.x / u_viewport.x, 1.0 - gl_FragCoord.y / u_viewport.y)).r;
  }
  o = vec4(color, alpha * base_alpha);
})";

constexpr const char* kFlatVs = R"(#version 300 es
layout(location = 0) in vec3 a_pos;
uniform mat4 u_mvp;
void main() { gl_Position = u_mvp * vec4(a_pos, 1.0); })";

constexpr const char* kFlatFs = R"(#version 300 es
precision mediump float;
uniform vec4 u_color;
out vec4 o;
void main() { o = u_color; })";

constexpr const char* kLabelVs = R"(#version 300 es
layout(location = 0) in vec3 a_pos;
uniform mat4 u_modelview;
uniform mat4 u_projection;
out float v_depth_mm;
void main() {
  vec4 p = u_modelview * vec4(a_pos, 1.0);
  v_depth_mm = -p.z * 1000.0;
  gl_Position = u_projection * p;
})";

constexpr const char* kLabelFs = R"(#version 300 es
precision highp float;
in float v_depth_mm;
uniform float u_id;
out vec4 o;
void main() {
  float d = clamp(floor(v_depth_mm + 0.5), 0.0, 65535.0);
  float hi = floor(d / 256.0);
  o = vec4(u_id / 255.0, hi / 255.0, (d - 256.0 * hi) / 255.0, 1.0);
})";

constexpr const char* kBgVs = R"(#version 300 es
layout(location = 0) in vec2 a_ndc;
out vec2 v_uv;
void main() {
  v_uv = vec2(0.5 * (a_ndc.x + 1.0), 0.5 * (1.0 - a_ndc.y));  // row 0 of the frame on top
  gl_Position = vec4(a_ndc, 1.0, 1.0);
})";

constexpr const char* kBgFs = R"(#version 300 es
precision mediump float;
in vec2 v_uv;
uniform sampler2D u_tex;
out vec4 o;
void main() { o = vec4(texture(u_tex, v_uv).bgr, 1.0); })";

constexpr const char* kShadowVs = R"(#version 300 es
layout(location = 0) in vec2 a_ndc;
uniform mat4 u_mvp;
uniform vec2 u_half;
out vec2 v_e;
void main() {
  v_e = a_ndc;
  gl_Position = u_mvp * vec4(a_ndc.x * u_half.x, 0.001, a_ndc.y * u_half.y, 1.0);
})";

constexpr const char* kShadowFs = R"(#version 300 es
precision mediump float;
in vec2 v_e;
uniform float u_strength;
uniform sampler2D u_mask;
uniform bool u_has_mask;
uniform vec2 u_viewport;
out vec4 o;
void main() {
  float r2 = dot(v_e, v_e);
  float a = u_strength * exp(-3.0 * r2) * (1.0 - smoothstep(0.7, 1.0, r2));
  if (u_has_mask) {
    a *= 1.0 - texture(u_mask, vec2(gl_FragCoord.x / u_viewport.x, 1.0 - gl_FragCoord.y / u_viewport.y)).r;
  }
  o = vec4(0.0, 0.0, 0.0, a);
})";

absl::StatusOr<unsigned> Compile(GLenum type, const char* src, const char* name) {
  const GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetShaderInfoLog(s, sizeof(log), nullptr, log);
    glDeleteShader(s);
    return absl::InternalError(absl::StrCat("shader ", name, " does not compile: ", log));
  }
  return s;
}

absl::StatusOr<unsigned> Link(const char* vs, const char* fs, const char* name) {
  auto v = Compile(GL_VERTEX_SHADER, vs, name);
  if (!v.ok()) return v.status();
  auto f = Compile(GL_FRAGMENT_SHADER, fs, name);
  if (!f.ok()) return f.status();
  const GLuint p = glCreateProgram();
  glAttachShader(p, *v);
  glAttachShader(p, *f);
  glLinkProgram(p);
  glDeleteShader(*v);
  glDeleteShader(*f);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetProgramInfoLog(p, sizeof(log), nullptr, log);
    return absl::InternalError(absl::StrCat("program ", name, " does not link: ", log));
  }
  return p;
}

unsigned UploadTexture(const cv::Mat& rgb, bool mipmap, bool repeat = false) {
  GLuint t = 0;
  glGenTextures(1, &t);
  glBindTexture(GL_TEXTURE_2D, t);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  cv::Mat c = rgb.isContinuous() ? rgb : rgb.clone();
  const GLenum fmt = c.channels() == 4 ? GL_RGBA : (c.channels() == 1 ? GL_RED : GL_RGB);
  const GLenum ifmt = c.channels() == 4 ? GL_RGBA8 : (c.channels() == 1 ? GL_R8 : GL_RGB8);
  glTexImage2D(GL_TEXTURE_2D, 0, ifmt, c.cols, c.rows, 0, fmt, GL_UNSIGNED_BYTE, c.data);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, mipmap ? GL_LINEAR_MIPMAP_LINEAR : GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, repeat ? GL_REPEAT : GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, repeat ? GL_REPEAT : GL_CLAMP_TO_EDGE);
  if (mipmap) glGenerateMipmap(GL_TEXTURE_2D);
  return t;
}

void SetMat4(unsigned prog, const char* name, const Eigen::Matrix4d& m) {
  const Eigen::Matrix4f f = m.cast<float>();  // Eigen is column-major, as GL wants
  glUniformMatrix4fv(glGetUniformLocation(prog, name), 1, GL_FALSE, f.data());
}

void BindTex(unsigned prog, const char* name, int unit, unsigned tex) {
  glActiveTexture(GL_TEXTURE0 + unit);
  glBindTexture(GL_TEXTURE_2D, tex);
  glUniform1i(glGetUniformLocation(prog, name), unit);
}

Eigen::Vector2f Viewport() {
  GLint vp[4];
  glGetIntegerv(GL_VIEWPORT, vp);
  return {static_cast<float>(vp[2]), static_cast<float>(vp[3])};
}

}  // namespace

GpuShoe::~GpuShoe() {
  for (const Prim& p : prims_) {
    glDeleteVertexArrays(1, &p.vao);
    glDeleteBuffers(1, &p.vbo);
    glDeleteBuffers(1, &p.ebo);
  }
  if (!textures_.empty()) glDeleteTextures(static_cast<GLsizei>(textures_.size()), textures_.data());
}

absl::StatusOr<std::unique_ptr<ShoeRenderer>> ShoeRenderer::Create() {
  std::unique_ptr<ShoeRenderer> r(new ShoeRenderer());
  auto shoe = Link(kShoeVs, kShoeFs, "shoe");
  if (!shoe.ok()) return shoe.status();
  auto flat = Link(kFlatVs, kFlatFs, "flat");
  if (!flat.ok()) return flat.status();
  auto bg = Link(kBgVs, kBgFs, "background");
  if (!bg.ok()) return bg.status();
  auto shadow = Link(kShadowVs, kShadowFs, "shadow");
  if (!shadow.ok()) return shadow.status();
  auto label = Link(kLabelVs, kLabelFs, "label");
  if (!label.ok()) return label.status();
  r->label_prog_ = *label;
  r->shoe_prog_ = *shoe;
  r->flat_prog_ = *flat;
  r->bg_prog_ = *bg;
  r->shadow_prog_ = *shadow;
  const float quad[] = {-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1};
  glGenVertexArrays(1, &r->quad_vao_);
  glBindVertexArray(r->quad_vao_);
  glGenBuffers(1, &r->quad_vbo_);
  glBindBuffer(GL_ARRAY_BUFFER, r->quad_vbo_);
  glBufferData(GL_ARRAY_BUFFER, sizeof(quad), quad, GL_STATIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 0, nullptr);
  glGenVertexArrays(1, &r->scratch_vao_);
  glBindVertexArray(r->scratch_vao_);
  glGenBuffers(1, &r->scratch_vbo_);
  glBindBuffer(GL_ARRAY_BUFFER, r->scratch_vbo_);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  glBindVertexArray(0);
  r->white_tex_ = UploadTexture(cv::Mat(1, 1, CV_8UC3, cv::Scalar::all(255)), false);
  r->flat_normal_tex_ = UploadTexture(cv::Mat(1, 1, CV_8UC3, cv::Scalar(128, 128, 255)), false);
  glGenTextures(1, &r->bg_tex_);
  glGenTextures(1, &r->occ_tex_);
  if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
    return absl::InternalError(absl::StrCat("renderer set-up: GL error ", err));
  }
  return r;
}

ShoeRenderer::~ShoeRenderer() {
  for (unsigned p : {shoe_prog_, flat_prog_, bg_prog_, shadow_prog_, label_prog_}) glDeleteProgram(p);
  glDeleteVertexArrays(1, &quad_vao_);
  glDeleteVertexArrays(1, &scratch_vao_);
  glDeleteBuffers(1, &quad_vbo_);
  glDeleteBuffers(1, &scratch_vbo_);
  const unsigned tex[] = {bg_tex_, occ_tex_, white_tex_, flat_normal_tex_};
  glDeleteTextures(4, tex);
  if (!background_textures_.empty()) {
    glDeleteTextures(static_cast<GLsizei>(background_textures_.size()), background_textures_.data());
  }
}

absl::StatusOr<std::unique_ptr<GpuShoe>> ShoeRenderer::Upload(const ShoeAssetData& asset) {
  std::unique_ptr<GpuShoe> g(new GpuShoe());
  g->variants_ = asset.variants;
  for (const PbrMaterial& m : asset.materials) {
    GpuShoe::Mat gm;
    auto tex = [&](const cv::Mat& img, unsigned fallback) {
      if (img.empty()) return fallback;
      const unsigned t = UploadTexture(img, true, m.repeat);
      g->textures_.push_back(t);
      return t;
    };
    gm.base = tex(m.base_color, white_tex_);
    gm.normal = tex(m.normal, flat_normal_tex_);
    gm.has_normal = !m.normal.empty();
    // glTF often packs occlusion into the metallic-roughness image: share the texture.
    if (!m.occlusion.empty() && m.occlusion.data == m.metallic_roughness.data) {
      gm.occlusion = gm.metal_rough = tex(m.occlusion, white_tex_);
    } else {
      gm.occlusion = tex(m.occlusion, white_tex_);
      gm.metal_rough = tex(m.metallic_roughness, white_tex_);
    }
    gm.base_factor = m.base_color_factor;
    gm.metallic = m.metallic_factor;
    gm.roughness = m.roughness_factor;
    gm.normal_scale = m.normal_scale;
    gm.occlusion_strength = m.occlusion.empty() ? 0.0f : m.occlusion_strength;
    gm.double_sided = m.double_sided;
    g->mats_.push_back(gm);
  }
  for (const Primitive& p : asset.primitives) {
    GpuShoe::Prim gp;
    std::vector<float> interleaved;
    interleaved.reserve(p.positions.size() * 8);
    for (size_t i = 0; i < p.positions.size(); ++i) {
      interleaved.insert(interleaved.end(), {p.positions[i].x(), p.positions[i].y(), p.positions[i].z(),
                                             p.normals[i].x(), p.normals[i].y(), p.normals[i].z(),
                                             p.uvs[i].x(), p.uvs[i].y()});
    }
    glGenVertexArrays(1, &gp.vao);
    glBindVertexArray(gp.vao);
    glGenBuffers(1, &gp.vbo);
    glBindBuffer(GL_ARRAY_BUFFER, gp.vbo);
    glBufferData(GL_ARRAY_BUFFER, interleaved.size() * 4, interleaved.data(), GL_STATIC_DRAW);
    for (int a = 0; a < 3; ++a) glEnableVertexAttribArray(a);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 32, reinterpret_cast<void*>(0));
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 32, reinterpret_cast<void*>(12));
    glVertexAttribPointer(2, 2, GL_FLOAT, GL_FALSE, 32, reinterpret_cast<void*>(24));
    glGenBuffers(1, &gp.ebo);
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, gp.ebo);
    glBufferData(GL_ELEMENT_ARRAY_BUFFER, p.indices.size() * 4, p.indices.data(), GL_STATIC_DRAW);
    glBindVertexArray(0);
    gp.count = static_cast<int>(p.indices.size());
    gp.material = p.material;
    gp.variant_materials = p.variant_materials;
    g->prims_.push_back(gp);
  }
  if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
    return absl::InternalError(absl::StrCat("uploading a shoe: GL error ", err));
  }
  return g;
}

unsigned ShoeRenderer::UploadBackground(const cv::Mat& image_bgr) {
  const unsigned t = UploadTexture(image_bgr, false);  // BGR bytes; the shader swizzles
  background_textures_.push_back(t);
  return t;
}

void ShoeRenderer::DrawBackground(unsigned texture) {
  glClear(GL_DEPTH_BUFFER_BIT);
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_BLEND);
  glUseProgram(bg_prog_);
  BindTex(bg_prog_, "u_tex", 0, texture);
  glBindVertexArray(quad_vao_);
  glDrawArrays(GL_TRIANGLES, 0, 6);
}

void ShoeRenderer::DrawBackground(const cv::Mat& frame_bgr) {
  glBindTexture(GL_TEXTURE_2D, bg_tex_);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  cv::Mat c = frame_bgr.isContinuous() ? frame_bgr : frame_bgr.clone();
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, c.cols, c.rows, 0, GL_RGB, GL_UNSIGNED_BYTE, c.data);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  DrawBackground(bg_tex_);
}

void ShoeRenderer::SetOcclusionMask(const cv::Mat& mask) {
  has_occlusion_ = !mask.empty();
  if (!has_occlusion_) return;
  cv::Mat m8;
  if (mask.type() == CV_32FC1) mask.convertTo(m8, CV_8U, 255.0);
  else m8 = mask.isContinuous() ? mask : mask.clone();
  glBindTexture(GL_TEXTURE_2D, occ_tex_);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_R8, m8.cols, m8.rows, 0, GL_RED, GL_UNSIGNED_BYTE, m8.data);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
}

void ShoeRenderer::DrawContactShadow(const Eigen::Matrix4d& modelview, const Eigen::Matrix4d& projection,
                                     float length_m, float width_m, float strength) {
  glEnable(GL_DEPTH_TEST);
  glDepthMask(GL_FALSE);
  glDisable(GL_CULL_FACE);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  glUseProgram(shadow_prog_);
  SetMat4(shadow_prog_, "u_mvp", projection * modelview);
  glUniform2f(glGetUniformLocation(shadow_prog_, "u_half"), 0.5f * length_m, 0.5f * width_m);
  glUniform1f(glGetUniformLocation(shadow_prog_, "u_strength"), strength);
  glUniform1i(glGetUniformLocation(shadow_prog_, "u_has_mask"), has_occlusion_);
  const Eigen::Vector2f vp = Viewport();
  glUniform2f(glGetUniformLocation(shadow_prog_, "u_viewport"), vp.x(), vp.y());
  BindTex(shadow_prog_, "u_mask", 0, occ_tex_);
  glBindVertexArray(quad_vao_);
  glDrawArrays(GL_TRIANGLES, 0, 6);
  glDepthMask(GL_TRUE);
}

void ShoeRenderer::DrawShoe(const GpuShoe& shoe, int variant, const Eigen::Matrix4d& modelview,
                            const Eigen::Matrix4d& projection, const Lighting& light,
                            const Eigen::Vector4f& tint, unsigned base_texture_override, const SideMark& mark) {
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  const Eigen::Matrix3d m3 = modelview.topLeftCorner<3, 3>();
  glFrontFace(m3.determinant() < 0 ? GL_CW : GL_CCW);  // a mirrored (left) shoe flips winding
  glUseProgram(shoe_prog_);
  SetMat4(shoe_prog_, "u_modelview", modelview);
  SetMat4(shoe_prog_, "u_projection", projection);
  const Eigen::Matrix3f nm = m3.inverse().transpose().cast<float>();
  glUniformMatrix3fv(glGetUniformLocation(shoe_prog_, "u_normal_matrix"), 1, GL_FALSE, nm.data());
  const Eigen::Vector3f kd = light.key_direction.normalized(), up = light.up.normalized();
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_key_dir"), kd.x(), kd.y(), kd.z());
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_key_rgb"), light.key_rgb.x(), light.key_rgb.y(), light.key_rgb.z());
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_sky"), light.sky_rgb.x(), light.sky_rgb.y(), light.sky_rgb.z());
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_ground"), light.ground_rgb.x(), light.ground_rgb.y(), light.ground_rgb.z());
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_up"), up.x(), up.y(), up.z());
  glUniform1f(glGetUniformLocation(shoe_prog_, "u_exposure"), light.exposure);
  glUniform1i(glGetUniformLocation(shoe_prog_, "u_has_mask"), has_occlusion_);
  const Eigen::Vector2f vp = Viewport();
  glUniform2f(glGetUniformLocation(shoe_prog_, "u_viewport"), vp.x(), vp.y());
  BindTex(shoe_prog_, "u_mask", 4, occ_tex_);
  glUniform1i(glGetUniformLocation(shoe_prog_, "u_mark"), mark.enabled);
  const Eigen::Matrix4f mark_from_mesh = mark.canonical_from_mesh.cast<float>();
  glUniformMatrix4fv(glGetUniformLocation(shoe_prog_, "u_mark_from_mesh"), 1, GL_FALSE, mark_from_mesh.data());
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_mark_rgb"), mark.rgb.x(), mark.rgb.y(), mark.rgb.z());
  glUniform1f(glGetUniformLocation(shoe_prog_, "u_mark_lateral"), mark.side == core::shoe::Side::kRight ? 1.0f : -1.0f);
  glUniform4f(glGetUniformLocation(shoe_prog_, "u_mark_segment"), mark.from_xy.x(), mark.from_xy.y(), mark.to_xy.x(),
              mark.to_xy.y());
  glUniform1f(glGetUniformLocation(shoe_prog_, "u_mark_half_width"), mark.half_width_m);
  glUniform1i(glGetUniformLocation(shoe_prog_, "u_lacing"), mark.lacing);
  glUniform4f(glGetUniformLocation(shoe_prog_, "u_lacing_span"), mark.lacing_from_x, mark.lacing_to_x,
              mark.lacing_offset_m.x(), mark.lacing_offset_m.y());
  glUniform2f(glGetUniformLocation(shoe_prog_, "u_lacing_band"), mark.lacing_half_width_m, mark.lacing_period_m);
  glUniform3f(glGetUniformLocation(shoe_prog_, "u_lacing_rgb"), mark.lacing_rgb.x(), mark.lacing_rgb.y(),
              mark.lacing_rgb.z());
  for (const auto& p : shoe.prims_) {
    int mi = p.material;
    if (auto it = p.variant_materials.find(variant); it != p.variant_materials.end()) mi = it->second;
    const GpuShoe::Mat& m = shoe.mats_.at(mi);
    if (m.double_sided) glDisable(GL_CULL_FACE);
    else glEnable(GL_CULL_FACE);
    BindTex(shoe_prog_, "u_base", 0, base_texture_override ? base_texture_override : m.base);
    BindTex(shoe_prog_, "u_normal", 1, m.normal);
    BindTex(shoe_prog_, "u_occl", 2, m.occlusion);
    BindTex(shoe_prog_, "u_mr", 3, m.metal_rough);
    const Eigen::Vector4f f = m.base_factor.cwiseProduct(tint);
    glUniform4f(glGetUniformLocation(shoe_prog_, "u_base_factor"), f[0], f[1], f[2], f[3]);
    glUniform1f(glGetUniformLocation(shoe_prog_, "u_metallic"), m.metallic);
    glUniform1f(glGetUniformLocation(shoe_prog_, "u_roughness"), m.roughness);
    glUniform1f(glGetUniformLocation(shoe_prog_, "u_normal_scale"), m.normal_scale);
    glUniform1f(glGetUniformLocation(shoe_prog_, "u_occl_strength"), m.occlusion_strength);
    glUniform1i(glGetUniformLocation(shoe_prog_, "u_has_normal"), m.has_normal);
    glBindVertexArray(p.vao);
    glDrawElements(GL_TRIANGLES, p.count, GL_UNSIGNED_INT, nullptr);
  }
  glBindVertexArray(0);
  glDisable(GL_CULL_FACE);
  glFrontFace(GL_CCW);
}

void ShoeRenderer::DrawLabel(const GpuShoe& shoe, const Eigen::Matrix4d& modelview,
                             const Eigen::Matrix4d& projection, int id) {
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  glUseProgram(label_prog_);
  SetMat4(label_prog_, "u_modelview", modelview);
  SetMat4(label_prog_, "u_projection", projection);
  glUniform1f(glGetUniformLocation(label_prog_, "u_id"), static_cast<float>(id));
  for (const auto& p : shoe.prims_) {
    glBindVertexArray(p.vao);
    glDrawElements(GL_TRIANGLES, p.count, GL_UNSIGNED_INT, nullptr);
  }
  glBindVertexArray(0);
}

void ShoeRenderer::DecodeLabel(const cv::Mat& label_bgr, cv::Mat* id, cv::Mat* depth_mm) {
  std::vector<cv::Mat> ch;
  cv::split(label_bgr, ch);  // B = depth low byte, G = depth high byte, R = id
  *id = ch[2];
  cv::Mat hi, lo;
  ch[1].convertTo(hi, CV_16U, 256.0);
  ch[0].convertTo(lo, CV_16U);
  *depth_mm = hi + lo;
}

void ShoeRenderer::DrawTrianglesFlat(const std::vector<Eigen::Vector3f>& tris, const Eigen::Matrix4d& modelview,
                                     const Eigen::Matrix4d& projection, const Eigen::Vector4f& rgba) {
  if (tris.empty()) return;
  glEnable(GL_DEPTH_TEST);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  glUseProgram(flat_prog_);
  SetMat4(flat_prog_, "u_mvp", projection * modelview);
  glUniform4f(glGetUniformLocation(flat_prog_, "u_color"), rgba[0], rgba[1], rgba[2], rgba[3]);
  glBindVertexArray(scratch_vao_);
  glBindBuffer(GL_ARRAY_BUFFER, scratch_vbo_);
  glBufferData(GL_ARRAY_BUFFER, tris.size() * 12, tris.data(), GL_STREAM_DRAW);
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(tris.size()));
  glBindVertexArray(0);
}

}  // namespace vton::render
