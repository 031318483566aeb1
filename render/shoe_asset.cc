#include "render/shoe_asset.h"

#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cstring>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace vton::render {
namespace {

// tinygltf image callback: decode with OpenCV into RGB(A) bytes.
bool DecodeImage(tinygltf::Image* image, const int /*index*/, std::string* err,
                 std::string* /*warn*/, int /*req_width*/, int /*req_height*/,
                 const unsigned char* bytes, int size, void* /*user*/) {
  cv::Mat decoded = cv::imdecode(cv::Mat(1, size, CV_8UC1, const_cast<unsigned char*>(bytes)),
                                 cv::IMREAD_UNCHANGED);
  if (decoded.empty()) {
    if (err) *err += "image '" + image->uri + "' could not be decoded; ";
    return false;
  }
  if (decoded.depth() != CV_8U) decoded.convertTo(decoded, CV_8U, 1.0 / 257);
  if (decoded.channels() == 1) cv::cvtColor(decoded, decoded, cv::COLOR_GRAY2RGB);
  else if (decoded.channels() == 3) cv::cvtColor(decoded, decoded, cv::COLOR_BGR2RGB);
  else cv::cvtColor(decoded, decoded, cv::COLOR_BGRA2RGBA);
  image->width = decoded.cols;
  image->height = decoded.rows;
  image->component = decoded.channels();
  image->bits = 8;
  image->pixel_type = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  image->image.assign(decoded.data, decoded.data + decoded.total() * decoded.elemSize());
  return true;
}

cv::Mat ImageOf(const tinygltf::Model& m, int texture_index) {
  if (texture_index < 0 || texture_index >= static_cast<int>(m.textures.size())) return {};
  const int src = m.textures[texture_index].source;
  if (src < 0 || src >= static_cast<int>(m.images.size())) return {};
  const tinygltf::Image& img = m.images[src];
  if (img.image.empty() || img.bits != 8) return {};
  cv::Mat mat(img.height, img.width, CV_8UC(img.component), const_cast<unsigned char*>(img.image.data()));
  return mat.clone();
}

// Reads accessor `index` as `n` floats per element (float or normalized integer data).
absl::StatusOr<std::vector<float>> ReadFloats(const tinygltf::Model& m, int index, int n,
                                              const std::string& what) {
  if (index < 0 || index >= static_cast<int>(m.accessors.size())) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " does not exist"));
  }
  const tinygltf::Accessor& a = m.accessors[index];
  if (tinygltf::GetNumComponentsInType(a.type) != n || a.bufferView < 0) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " has ",
                                                   tinygltf::GetNumComponentsInType(a.type),
                                                   " components, expected ", n));
  }
  // Every index from the file is checked before use (tests/fuzz/catalog_fuzz.cc).
  if (a.bufferView >= static_cast<int>(m.bufferViews.size()) || m.bufferViews[a.bufferView].buffer < 0 ||
      m.bufferViews[a.bufferView].buffer >= static_cast<int>(m.buffers.size())) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " has no buffer"));
  }
  const tinygltf::BufferView& bv = m.bufferViews[a.bufferView];
  const tinygltf::Buffer& buf = m.buffers[bv.buffer];
  const int comp_size = tinygltf::GetComponentSizeInBytes(a.componentType);
  if (comp_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " has component type ", a.componentType));
  }
  const size_t stride = bv.byteStride ? bv.byteStride : static_cast<size_t>(comp_size * n);
  const size_t start = bv.byteOffset + a.byteOffset;
  // count <= the buffer's bytes first, so that the product below cannot wrap around.
  if (a.count == 0 || a.count > buf.data.size() || start > buf.data.size() || stride > buf.data.size() ||
      start + stride * (a.count - 1) + comp_size * n > buf.data.size()) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " runs past its buffer"));
  }
  std::vector<float> out(a.count * n);
  for (size_t i = 0; i < a.count; ++i) {
    const unsigned char* p = buf.data.data() + start + i * stride;
    for (int c = 0; c < n; ++c) {
      float v = 0;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: std::memcpy(&v, p + 4 * c, 4); break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: v = p[c] / 255.0f; break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t s;
          std::memcpy(&s, p + 2 * c, 2);
          v = s / 65535.0f;
          break;
        }
        default:
          return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index,
                                                         " has unsupported component type ",
                                                         a.componentType));
      }
      out[i * n + c] = v;
    }
  }
  return out;
}

absl::StatusOr<std::vector<uint32_t>> ReadIndices(const tinygltf::Model& m, int index) {
  if (index < 0 || index >= static_cast<int>(m.accessors.size()) || m.accessors[index].bufferView < 0 ||
      m.accessors[index].bufferView >= static_cast<int>(m.bufferViews.size())) {
    return absl::InvalidArgumentError(absl::StrCat("indices accessor ", index, " has no buffer view"));
  }
  const tinygltf::Accessor& a = m.accessors[index];
  const tinygltf::BufferView& bv = m.bufferViews[a.bufferView];
  if (bv.buffer < 0 || bv.buffer >= static_cast<int>(m.buffers.size())) {
    return absl::InvalidArgumentError(absl::StrCat("indices accessor ", index, " has no buffer"));
  }
  const tinygltf::Buffer& buf = m.buffers[bv.buffer];
  const int size = tinygltf::GetComponentSizeInBytes(a.componentType);
  if (size != 1 && size != 2 && size != 4) {
    return absl::InvalidArgumentError(absl::StrCat("indices accessor ", index, " has component type ", a.componentType));
  }
  const size_t stride = bv.byteStride ? bv.byteStride : size;
  const size_t start = bv.byteOffset + a.byteOffset;
  if (a.count == 0 || a.count > buf.data.size() || start > buf.data.size() || stride > buf.data.size() ||
      start + stride * (a.count - 1) + size > buf.data.size()) {
    return absl::InvalidArgumentError(absl::StrCat("indices accessor ", index, " runs past its buffer"));
  }
  std::vector<uint32_t> out(a.count);
  for (size_t i = 0; i < a.count; ++i) {
    const unsigned char* p = buf.data.data() + start + i * stride;
    if (size == 1) out[i] = p[0];
    else if (size == 2) out[i] = static_cast<uint32_t>(p[0] | (p[1] << 8));
    else std::memcpy(&out[i], p, 4);
  }
  return out;
}

Eigen::Matrix4d NodeMatrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int i = 0; i < 16; ++i) m(i % 4, i / 4) = n.matrix[i];  // column-major
    return m;
  }
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  if (n.translation.size() == 3) t.translate(Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]));
  if (n.rotation.size() == 4) t.rotate(Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
  if (n.scale.size() == 3) t.scale(Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]));
  return t.matrix();
}

}  // namespace

absl::StatusOr<ShoeAssetData> LoadGltfShoe(const std::string& path) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(DecodeImage, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = absl::EndsWithIgnoreCase(path, ".glb")
                      ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                      : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) return absl::InvalidArgumentError(absl::StrCat("glTF '", path, "': ", err));

  ShoeAssetData out;
  if (auto it = model.extensions.find("KHR_materials_variants"); it != model.extensions.end()) {
    const tinygltf::Value& vars = it->second.Get("variants");
    for (size_t i = 0; i < vars.ArrayLen(); ++i) {
      out.variants.push_back(vars.Get(static_cast<int>(i)).Get("name").Get<std::string>());
    }
  }
  for (const tinygltf::Material& mat : model.materials) {
    PbrMaterial pm;
    pm.name = mat.name;
    const auto& pbr = mat.pbrMetallicRoughness;
    for (int c = 0; c < 4 && c < static_cast<int>(pbr.baseColorFactor.size()); ++c) {
      pm.base_color_factor[c] = static_cast<float>(pbr.baseColorFactor[c]);
    }
    pm.metallic_factor = static_cast<float>(pbr.metallicFactor);
    pm.roughness_factor = static_cast<float>(pbr.roughnessFactor);
    pm.base_color = ImageOf(model, pbr.baseColorTexture.index);
    pm.metallic_roughness = ImageOf(model, pbr.metallicRoughnessTexture.index);
    pm.normal = ImageOf(model, mat.normalTexture.index);
    pm.normal_scale = static_cast<float>(mat.normalTexture.scale);
    pm.occlusion = ImageOf(model, mat.occlusionTexture.index);
    pm.occlusion_strength = static_cast<float>(mat.occlusionTexture.strength);
    pm.double_sided = mat.doubleSided;
    out.materials.push_back(std::move(pm));
  }
  if (out.materials.empty()) out.materials.emplace_back();  // glTF default material

  if (model.scenes.empty()) return absl::InvalidArgumentError(absl::StrCat("glTF '", path, "': no scene"));
  const int scene =
      model.defaultScene >= 0 && model.defaultScene < static_cast<int>(model.scenes.size()) ? model.defaultScene : 0;
  absl::Status status = absl::OkStatus();
  // Each node once: a file whose children form a cycle must not recurse forever.
  std::vector<bool> visited(model.nodes.size(), false);
  std::function<void(int, const Eigen::Matrix4d&)> visit = [&](int node, const Eigen::Matrix4d& parent) {
    if (!status.ok() || node < 0 || node >= static_cast<int>(model.nodes.size()) || visited[node]) return;
    visited[node] = true;
    const tinygltf::Node& n = model.nodes[node];
    const Eigen::Matrix4d world = parent * NodeMatrix(n);
    const Eigen::Matrix3d normal_m = world.topLeftCorner<3, 3>().inverse().transpose();
    if (n.mesh >= 0 && n.mesh < static_cast<int>(model.meshes.size())) {
      for (const tinygltf::Primitive& p : model.meshes[n.mesh].primitives) {
        if (p.mode != TINYGLTF_MODE_TRIANGLES && p.mode != -1) continue;
        auto pos_it = p.attributes.find("POSITION");
        if (pos_it == p.attributes.end()) continue;
        auto pos = ReadFloats(model, pos_it->second, 3, "POSITION");
        if (!pos.ok()) { status = pos.status(); return; }
        Primitive prim;
        const size_t nv = pos->size() / 3;
        for (size_t i = 0; i < nv; ++i) {
          const Eigen::Vector4d h = world * Eigen::Vector4d((*pos)[3 * i], (*pos)[3 * i + 1], (*pos)[3 * i + 2], 1);
          prim.positions.push_back(h.head<3>().cast<float>());
        }
        if (auto it = p.attributes.find("NORMAL"); it != p.attributes.end()) {
          auto nrm = ReadFloats(model, it->second, 3, "NORMAL");
          if (!nrm.ok()) { status = nrm.status(); return; }
          if (nrm->size() != 3 * nv) {
            status = absl::InvalidArgumentError(absl::StrCat("NORMAL has ", nrm->size() / 3, " elements, POSITION ", nv));
            return;
          }
          for (size_t i = 0; i < nv; ++i) {
            prim.normals.push_back((normal_m * Eigen::Vector3d((*nrm)[3 * i], (*nrm)[3 * i + 1], (*nrm)[3 * i + 2]))
                                       .normalized().cast<float>());
          }
        }
        if (auto it = p.attributes.find("TEXCOORD_0"); it != p.attributes.end()) {
          auto uv = ReadFloats(model, it->second, 2, "TEXCOORD_0");
          if (!uv.ok()) { status = uv.status(); return; }
          if (uv->size() != 2 * nv) {
            status = absl::InvalidArgumentError(absl::StrCat("TEXCOORD_0 has ", uv->size() / 2, " elements, POSITION ", nv));
            return;
          }
          for (size_t i = 0; i < nv; ++i) prim.uvs.emplace_back((*uv)[2 * i], (*uv)[2 * i + 1]);
        } else {
          prim.uvs.assign(nv, Eigen::Vector2f::Zero());
        }
        if (p.indices >= 0) {
          auto idx = ReadIndices(model, p.indices);
          if (!idx.ok()) { status = idx.status(); return; }
          prim.indices = std::move(*idx);
        } else {
          for (uint32_t i = 0; i < nv; ++i) prim.indices.push_back(i);
        }
        for (uint32_t i : prim.indices) {
          if (i >= nv) { status = absl::InvalidArgumentError(absl::StrCat("index ", i, " >= vertex count ", nv)); return; }
        }
        if (world.topLeftCorner<3, 3>().determinant() < 0) {  // a mirroring node flips the winding
          for (size_t t = 0; t + 2 < prim.indices.size(); t += 3) std::swap(prim.indices[t + 1], prim.indices[t + 2]);
        }
        if (prim.normals.size() != nv) {  // flat-ish normals from the faces
          prim.normals.assign(nv, Eigen::Vector3f::Zero());
          for (size_t t = 0; t + 2 < prim.indices.size(); t += 3) {
            const auto& a = prim.positions[prim.indices[t]];
            const Eigen::Vector3f fn = (prim.positions[prim.indices[t + 1]] - a).cross(prim.positions[prim.indices[t + 2]] - a);
            for (int k = 0; k < 3; ++k) prim.normals[prim.indices[t + k]] += fn;
          }
          for (auto& v : prim.normals) v.normalize();
        }
        prim.material = std::max(0, p.material);
        if (auto it = p.extensions.find("KHR_materials_variants"); it != p.extensions.end()) {
          const tinygltf::Value& maps = it->second.Get("mappings");
          for (size_t k = 0; k < maps.ArrayLen(); ++k) {
            const tinygltf::Value& mp = maps.Get(static_cast<int>(k));
            const int material = mp.Get("material").GetNumberAsInt();
            const tinygltf::Value& vs = mp.Get("variants");
            for (size_t v = 0; v < vs.ArrayLen(); ++v) prim.variant_materials[vs.Get(static_cast<int>(v)).GetNumberAsInt()] = material;
          }
        }
        out.primitives.push_back(std::move(prim));
      }
    }
    for (int child : n.children) visit(child, world);
  };
  for (int node : model.scenes[scene].nodes) visit(node, Eigen::Matrix4d::Identity());
  if (!status.ok()) return absl::InvalidArgumentError(absl::StrCat("glTF '", path, "': ", status.message()));
  if (out.primitives.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("glTF '", path, "': no triangle primitives"));
  }
  const int n_materials = static_cast<int>(out.materials.size());
  for (auto& p : out.primitives) {
    if (p.material >= n_materials) p.material = 0;
    for (auto it = p.variant_materials.begin(); it != p.variant_materials.end();) {
      it = (it->second < 0 || it->second >= n_materials) ? p.variant_materials.erase(it) : std::next(it);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------
// Procedural catalog shoes -> .glb

namespace {

cv::Scalar Rgb(const Eigen::Vector3f& c, float k = 1.0f) {
  return cv::Scalar(std::clamp(255 * c.x() * k, 0.0f, 255.0f), std::clamp(255 * c.y() * k, 0.0f, 255.0f),
                    std::clamp(255 * c.z() * k, 0.0f, 255.0f));
}

// Upper texture (RGB), u along the shoe (columns), v up the upper (rows).
cv::Mat UpperTexture(const ProceduralLook& look, uint32_t seed) {
  const int w = 256, h = 256;
  cv::Mat tex(h, w, CV_8UC3, Rgb(look.upper_rgb));
  cv::Mat noise(h, w, CV_16SC3);  // fabric: zero-mean, seeded
  cv::RNG(seed).fill(noise, cv::RNG::NORMAL, 0, 6);
  cv::Mat base;
  tex.convertTo(base, CV_16SC3);
  cv::Mat fabric = base + noise;
  fabric.convertTo(tex, CV_8UC3);
  auto px = [&](double u, double v) { return cv::Point(static_cast<int>(u * (w - 1)), static_cast<int>(v * (h - 1))); };
  // Toe cap and heel counter, a shade darker.
  cv::rectangle(tex, px(0.80, 0.0), px(1.0, 1.0), Rgb(look.upper_rgb, 0.85), cv::FILLED);
  cv::rectangle(tex, px(0.0, 0.0), px(0.12, 0.55), Rgb(look.upper_rgb, 0.88), cv::FILLED);
  // Side stripe: a swept band in the accent colour.
  std::vector<cv::Point> band;
  for (int i = 0; i <= 20; ++i) band.push_back(px(0.18 + 0.5 * i / 20.0, 0.30 + 0.20 * i / 20.0));
  for (int i = 20; i >= 0; --i) band.push_back(px(0.18 + 0.5 * i / 20.0, 0.40 + 0.22 * i / 20.0));
  cv::fillPoly(tex, std::vector<std::vector<cv::Point>>{band}, Rgb(look.accent_rgb), cv::LINE_AA);
  // Stitching: dashed lines above the sole, around the toe cap and the heel counter.
  auto dashed = [&](cv::Point a, cv::Point b) {
    const int n = static_cast<int>(cv::norm(a - b) / 6);
    for (int i = 0; i < n; i += 2) {
      cv::line(tex, a + (b - a) * i / n, a + (b - a) * (i + 1) / n, Rgb(look.accent_rgb, 0.7), 1, cv::LINE_AA);
    }
  };
  dashed(px(0.0, 0.14), px(1.0, 0.14));
  dashed(px(0.79, 0.14), px(0.79, 0.98));
  dashed(px(0.13, 0.14), px(0.13, 0.56));
  // Laces and eyelets on the top of the instep.
  for (int i = 0; i < 6; ++i) {
    const double u = 0.46 + 0.05 * i;
    cv::line(tex, px(u, 0.86), px(u + 0.05, 0.99), Rgb(look.accent_rgb), 3, cv::LINE_AA);
    cv::line(tex, px(u + 0.05, 0.86), px(u, 0.99), Rgb(look.accent_rgb), 3, cv::LINE_AA);
    cv::circle(tex, px(u, 0.85), 2, Rgb(look.accent_rgb, 0.5), cv::FILLED, cv::LINE_AA);
  }
  return tex;  // Rgb() fills channels in R, G, B order
}

// Sole texture: the sole's triangles use v in [0, 0.08] (underside at 0, rim at 0.08).
cv::Mat SoleTexture(const ProceduralLook& look) {
  const int w = 256, h = 256;
  cv::Mat tex(h, w, CV_8UC3, Rgb(look.sole_rgb));
  // Tread bars on the underside, a foxing line along the rim.
  for (int x = 0; x < w; x += 6) cv::line(tex, {x, 0}, {x + 2, 4}, Rgb(look.sole_rgb, 0.6), 2, cv::LINE_AA);
  cv::line(tex, {0, 16}, {w, 16}, Rgb(look.sole_rgb, 0.8), 2, cv::LINE_AA);
  return tex;
}

int AddBufferView(tinygltf::Model& m, const void* data, size_t bytes, int target) {
  auto& buf = m.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  tinygltf::BufferView bv;
  bv.buffer = 0;
  bv.byteOffset = buf.size();
  bv.byteLength = bytes;
  bv.target = target;
  const auto* p = static_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + bytes);
  m.bufferViews.push_back(bv);
  return static_cast<int>(m.bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model& m, int view, int component, int type, size_t count,
                std::vector<double> mn = {}, std::vector<double> mx = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.minValues = std::move(mn);
  a.maxValues = std::move(mx);
  m.accessors.push_back(a);
  return static_cast<int>(m.accessors.size()) - 1;
}

int AddPngTexture(tinygltf::Model& m, const cv::Mat& rgb, const std::string& name) {
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<unsigned char> png;
  cv::imencode(".png", bgr, png, {cv::IMWRITE_PNG_COMPRESSION, 9});
  tinygltf::Image img;
  img.name = name;
  img.mimeType = "image/png";
  img.bufferView = AddBufferView(m, png.data(), png.size(), 0);
  m.images.push_back(img);
  tinygltf::Texture t;
  t.source = static_cast<int>(m.images.size()) - 1;
  t.sampler = 0;
  m.textures.push_back(t);
  return static_cast<int>(m.textures.size()) - 1;
}

}  // namespace

absl::Status WriteProceduralGlb(const core::shoe::Mesh& mesh, const std::vector<ProceduralLook>& looks,
                                const std::string& path) {
  if (looks.empty()) return absl::InvalidArgumentError("procedural glb: no looks (variants) given");
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "VTONShoes vton-catalog";
  m.buffers.emplace_back();
  tinygltf::Sampler s;
  s.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
  s.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
  s.wrapS = s.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
  m.samplers.push_back(s);

  const size_t nv = mesh.vertices.size();
  std::vector<double> mn(3, 1e9), mx(3, -1e9);
  for (const auto& v : mesh.vertices) {
    for (int c = 0; c < 3; ++c) mn[c] = std::min(mn[c], double(v[c])), mx[c] = std::max(mx[c], double(v[c]));
  }
  const int pos = AddAccessor(m, AddBufferView(m, mesh.vertices.data(), nv * 12, TINYGLTF_TARGET_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, nv, mn, mx);
  const int nrm = AddAccessor(m, AddBufferView(m, mesh.normals.data(), nv * 12, TINYGLTF_TARGET_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, nv);
  // Texture coordinates as the mesh has them: u along the shoe, v from the sole (row 0
  // of each texture) up to the top of the upper.
  const int tex = AddAccessor(m, AddBufferView(m, mesh.uvs.data(), nv * 8, TINYGLTF_TARGET_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, nv);

  tinygltf::Mesh gm;
  gm.name = "shoe";
  for (core::shoe::ShoePart part : {core::shoe::ShoePart::kSole, core::shoe::ShoePart::kUpper}) {
    std::vector<uint32_t> idx;
    for (size_t t = 0; t < mesh.triangles.size(); ++t) {
      if (mesh.triangle_parts[t] != part) continue;
      for (int k = 0; k < 3; ++k) idx.push_back(static_cast<uint32_t>(mesh.triangles[t][k]));
    }
    if (idx.empty()) continue;  // a shape without this part
    tinygltf::Primitive p;
    p.attributes["POSITION"] = pos;
    p.attributes["NORMAL"] = nrm;
    p.attributes["TEXCOORD_0"] = tex;
    p.indices = AddAccessor(m, AddBufferView(m, idx.data(), idx.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                            TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size());
    p.mode = TINYGLTF_MODE_TRIANGLES;
    const int part_offset = part == core::shoe::ShoePart::kSole ? 0 : 1;
    p.material = part_offset;
    tinygltf::Value::Array mappings;
    for (size_t l = 0; l < looks.size(); ++l) {
      tinygltf::Value::Object mp;
      mp["material"] = tinygltf::Value(static_cast<int>(2 * l + part_offset));
      mp["variants"] = tinygltf::Value(tinygltf::Value::Array{tinygltf::Value(static_cast<int>(l))});
      mappings.emplace_back(mp);
    }
    tinygltf::Value::Object ext;
    ext["mappings"] = tinygltf::Value(mappings);
    p.extensions["KHR_materials_variants"] = tinygltf::Value(ext);
    gm.primitives.push_back(p);
  }
  m.meshes.push_back(gm);

  tinygltf::Value::Array variant_names;
  for (size_t l = 0; l < looks.size(); ++l) {
    const ProceduralLook& look = looks[l];
    tinygltf::Material sole, upper;
    sole.name = look.id + "_sole";
    sole.pbrMetallicRoughness.baseColorTexture.index = AddPngTexture(m, SoleTexture(look), sole.name);
    sole.pbrMetallicRoughness.metallicFactor = 0.0;
    sole.pbrMetallicRoughness.roughnessFactor = 0.85;
    upper.name = look.id + "_upper";
    upper.pbrMetallicRoughness.baseColorTexture.index =
        AddPngTexture(m, UpperTexture(look, static_cast<uint32_t>(l + 1)), upper.name);
    upper.pbrMetallicRoughness.metallicFactor = 0.0;
    upper.pbrMetallicRoughness.roughnessFactor = look.roughness;
    upper.doubleSided = true;  // the collar opening shows the inside
    m.materials.push_back(sole);
    m.materials.push_back(upper);
    tinygltf::Value::Object v;
    v["name"] = tinygltf::Value(look.id);
    variant_names.emplace_back(v);
  }
  tinygltf::Value::Object root_ext;
  root_ext["variants"] = tinygltf::Value(variant_names);
  m.extensions["KHR_materials_variants"] = tinygltf::Value(root_ext);
  m.extensionsUsed.push_back("KHR_materials_variants");

  tinygltf::Node node;
  node.name = "shoe";
  node.mesh = 0;
  m.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToFile(&m, path, /*embedImages=*/false, /*embedBuffers=*/true,
                                   /*prettyPrint=*/false, /*writeBinary=*/true)) {
    return absl::InternalError(absl::StrCat("cannot write glb '", path, "'"));
  }
  return absl::OkStatus();
}

}  // namespace vton::render
