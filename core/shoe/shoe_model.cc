#include "core/shoe/shoe_model.h"

#include <algorithm>
#include <Eigen/Geometry>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace vton::core::shoe {
namespace {

double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// The sole outline and profiles as functions of s = 0 (heel tip) .. 1 (toe tip).
// Profile describes a RIGHT shoe: with +x toe and +y up, +z is the wearer's right, which
// is a right shoe's lateral side. The left shoe is this one mirrored in z.
struct Profile {
  const ShoeParams& p;

  double X(double s) const { return (s - 0.5) * p.length; }

  // Half-width before side-specific shaping.
  double HalfWidth(double s) const {
    double w = 0.5 * (p.heel_width + (p.ball_width - p.heel_width) * Smoothstep(0.12, 0.70, s));
    if (s > 0.70) {  // toe: round (exponent 0.5) to pointed (1.5)
      const double t = (s - 0.70) / 0.30;
      w *= std::pow(std::max(0.0, 1.0 - t * t), 0.5 + p.toe_pointiness);
    }
    if (s < 0.14) {  // heel cup: round
      const double t = (0.14 - s) / 0.14;
      w *= std::sqrt(std::max(0.0, 1.0 - t * t));
    }
    return w;
  }
  // Lateral (+z) and medial (-z) edges; the medial side narrows at the arch and the
  // toe points slightly medially, as a real last does.
  double ZLateral(double s) const { return HalfWidth(s) * (1.0 - 0.04 * Smoothstep(0.7, 1.0, s)); }
  double ZMedial(double s) const {
    const double arch = p.arch_inset * std::exp(-std::pow((s - 0.42) / 0.14, 2));
    return -HalfWidth(s) * (1.0 - arch) * (1.0 + 0.04 * Smoothstep(0.7, 1.0, s));
  }
  double ZMid(double s) const { return 0.5 * (ZLateral(s) + ZMedial(s)); }

  // Underside of the sole: flat, origin at the centre, lifted at the toe (toe spring).
  double YBottom(double s) const {
    const double t = std::max(0.0, (s - 0.62) / 0.38);
    return p.toe_spring * t * t;
  }
  double SoleTop(double s) const {
    return YBottom(s) + p.sole_thickness +
           (p.heel_height - p.sole_thickness) * (1.0 - Smoothstep(0.22, 0.48, s));
  }
  // Height of the upper's top line above the sole top.
  double UpperHeight(double s) const {
    const double toe = p.toe_box_height * (1.0 - 0.45 * Smoothstep(0.80, 1.0, s));
    const double heel_region = std::max(p.instep_height, 1.25 * p.collar_height);
    const double mid = heel_region + (p.instep_height - heel_region) * Smoothstep(0.0, 0.45, s);
    return mid + (toe - mid) * Smoothstep(0.45, 0.85, s);
  }
  double OpeningEnd() const { return p.collar_length / p.length; }
  double CollarHeight(double s) const {
    return p.collar_height * (1.0 - 0.30 * Smoothstep(0.0, OpeningEnd(), s));
  }
};

}  // namespace

const char* SideName(Side side) { return side == Side::kLeft ? "left" : "right"; }

absl::Status ShoeParams::Validate() const {
  const std::pair<const char*, double> fields[] = {
      {"length", length},           {"ball_width", ball_width},
      {"heel_width", heel_width},   {"toe_pointiness", toe_pointiness},
      {"arch_inset", arch_inset},   {"sole_thickness", sole_thickness},
      {"heel_height", heel_height}, {"toe_spring", toe_spring},
      {"sole_flare", sole_flare},   {"toe_box_height", toe_box_height},
      {"instep_height", instep_height}, {"collar_height", collar_height},
      {"collar_length", collar_length}};
  for (const auto& [name, v] : fields) {
    if (!std::isfinite(v) || v < 0) {
      return absl::InvalidArgumentError(absl::StrCat("shoe params: ", name, " = ", v,
                                                     " is invalid (must be finite and >= 0)"));
    }
  }
  if (length < 0.05 || length > 0.6) {
    return absl::InvalidArgumentError(
        absl::StrCat("shoe params: length = ", length, " m is outside [0.05, 0.6]"));
  }
  if (heel_width <= 0 || ball_width < heel_width) {
    return absl::InvalidArgumentError(absl::StrCat("shoe params: ball_width = ", ball_width,
                                                   " must be >= heel_width = ", heel_width,
                                                   " > 0"));
  }
  if (arch_inset >= 0.6 || toe_pointiness > 1) {
    return absl::InvalidArgumentError(absl::StrCat("shoe params: arch_inset = ", arch_inset,
                                                   " must be < 0.6 and toe_pointiness = ",
                                                   toe_pointiness, " <= 1"));
  }
  if (collar_length >= 0.8 * length || collar_height <= 0 || instep_height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("shoe params: collar_length = ", collar_length,
                     " must be < 0.8 * length, and collar_height, instep_height > 0"));
  }
  return absl::OkStatus();
}

Mesh::Bounds3f Mesh::Bounds() const {
  Bounds3f b;
  if (vertices.empty()) return b;
  b.min = b.max = vertices.front();
  for (const auto& v : vertices) {
    b.min = b.min.cwiseMin(v);
    b.max = b.max.cwiseMax(v);
  }
  return b;
}

void Mesh::ComputeNormals() {
  normals.assign(vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& t : triangles) {
    const Eigen::Vector3f n =
        (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]);  // area-weighted
    for (int k = 0; k < 3; ++k) normals[t[k]] += n;
  }
  for (auto& n : normals) {
    const float len = n.norm();
    n = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f::UnitY();
  }
}

absl::StatusOr<Mesh> BuildShoeMesh(const ShoeParams& params, Side side) {
  if (absl::Status s = params.Validate(); !s.ok()) return s;
  const Profile prof{params};
  constexpr int kHalf = 36;   // outline samples per side, heel tip to toe tip
  constexpr int kRings = 14;  // rings of the upper from the sole up
  constexpr int kOutline = 2 * kHalf;

  // Outline, closed loop: heel tip, lateral side to the toe tip, medial side back.
  // Cosine spacing in s puts more samples at the rounded ends.
  std::vector<double> s_of(kOutline);
  std::vector<Eigen::Vector2d> xz(kOutline);
  for (int i = 0; i < kOutline; ++i) {
    const bool lateral = i <= kHalf;
    const int k = lateral ? i : kOutline - i;
    const double s = 0.5 * (1.0 - std::cos(M_PI * k / kHalf));
    s_of[i] = s;
    const double z = (k == 0 || k == kHalf) ? prof.ZMid(s)
                                            : (lateral ? prof.ZLateral(s) : prof.ZMedial(s));
    xz[i] = {prof.X(s), z};
  }

  Mesh mesh;
  auto add_vertex = [&](const Eigen::Vector3d& p, const Eigen::Vector2d& uv) {
    mesh.vertices.push_back(p.cast<float>());
    mesh.uvs.push_back(uv.cast<float>());
    return static_cast<int>(mesh.vertices.size()) - 1;
  };
  // Quad a-b-c-d counter-clockwise seen from outside.
  auto add_quad = [&](int a, int b, int c, int d, ShoePart part) {
    mesh.triangles.emplace_back(a, b, c);
    mesh.triangles.emplace_back(a, c, d);
    mesh.triangle_parts.push_back(part);
    mesh.triangle_parts.push_back(part);
  };
  auto add_tri = [&](int a, int b, int c, ShoePart part) {
    mesh.triangles.emplace_back(a, b, c);
    mesh.triangle_parts.push_back(part);
  };

  // ---- Sole: underside, side wall (flared), and its top rim joins the upper.
  std::vector<int> bottom(kOutline), rim(kOutline);
  for (int i = 0; i < kOutline; ++i) {
    const double s = s_of[i];
    const Eigen::Vector2d centre(prof.X(s), prof.ZMid(s));
    Eigen::Vector2d out = xz[i] - centre;
    const double len = out.norm();
    // Flare outward; at the tips push along x.
    const Eigen::Vector2d dir = len > 1e-9 ? Eigen::Vector2d(out / len)
                                           : Eigen::Vector2d(s < 0.5 ? -1.0 : 1.0, 0.0);
    const Eigen::Vector2d flared = xz[i] + params.sole_flare * dir;
    bottom[i] = add_vertex({flared.x(), prof.YBottom(s), flared.y()}, {s, 0.0});
    rim[i] = add_vertex({flared.x(), prof.SoleTop(s), flared.y()}, {s, 0.08});
  }
  for (int i = 0; i < kOutline; ++i) {
    const int j = (i + 1) % kOutline;
    add_quad(bottom[i], bottom[j], rim[j], rim[i], ShoePart::kSole);
  }
  // Underside: a ladder between lateral k and medial k (same s), fans at the tips.
  auto lat = [&](int k) { return k; };
  auto med = [&](int k) { return (kOutline - k) % kOutline; };
  for (int k = 0; k < kHalf; ++k) {
    if (k == 0) {
      add_tri(bottom[lat(0)], bottom[med(1)], bottom[lat(1)], ShoePart::kSole);
    } else if (k == kHalf - 1) {
      add_tri(bottom[lat(k)], bottom[med(k)], bottom[lat(kHalf)], ShoePart::kSole);
    } else {
      add_quad(bottom[lat(k)], bottom[med(k)], bottom[med(k + 1)], bottom[lat(k + 1)],
               ShoePart::kSole);
    }
  }
  // ---- Upper: a dome lofted over the outline toward a spine, open at the collar.
  const double spine_lo = 0.07, spine_hi = 0.90;
  std::vector<std::vector<int>> ring(kOutline, std::vector<int>(kRings + 1));
  for (int i = 0; i < kOutline; ++i) {
    const double s = s_of[i];
    const double s_c = std::clamp(s, spine_lo, spine_hi);
    const Eigen::Vector2d spine(prof.X(s_c), prof.ZMid(s_c));
    const double h = prof.UpperHeight(s_c);
    const bool open = s_c < prof.OpeningEnd();
    const double theta_max =
        open ? std::asin(std::min(1.0, prof.CollarHeight(s_c) / h)) : 0.5 * M_PI;
    for (int j = 0; j <= kRings; ++j) {
      const double theta = theta_max * j / kRings;
      const double c = std::cos(theta), sn = std::sin(theta);
      // Slightly squarer than an ellipse at the sides (superellipse exponent).
      const double horizontal = std::pow(c, 0.8);
      const Eigen::Vector2d q = spine + (xz[i] - spine) * horizontal;
      const double y = prof.SoleTop(s) + (prof.SoleTop(s_c) - prof.SoleTop(s)) * sn + h * sn;
      ring[i][j] = add_vertex({q.x(), y, q.y()}, {s, 0.08 + 0.92 * theta / (0.5 * M_PI)});
    }
  }
  for (int i = 0; i < kOutline; ++i) {
    const int n = (i + 1) % kOutline;
    // Ledge: flared sole rim to the upper's first ring.
    add_quad(rim[i], rim[n], ring[n][0], ring[i][0], ShoePart::kSole);
    for (int j = 0; j < kRings; ++j) {
      // Closed columns meet at the spine, so only the collar opening stays open;
      // the zero-area quads between two closed tops are dropped below.
      add_quad(ring[i][j], ring[n][j], ring[n][j + 1], ring[i][j + 1], ShoePart::kUpper);
    }
  }
  // Drop degenerate triangles (zero area where columns meet at the spine).
  Mesh clean = mesh;
  clean.triangles.clear();
  clean.triangle_parts.clear();
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    const float area2 = (mesh.vertices[tri[1]] - mesh.vertices[tri[0]])
                            .cross(mesh.vertices[tri[2]] - mesh.vertices[tri[0]])
                            .norm();
    if (area2 > 1e-10f) {
      clean.triangles.push_back(tri);
      clean.triangle_parts.push_back(mesh.triangle_parts[t]);
    }
  }
  clean.ComputeNormals();
  if (side == Side::kLeft) return MirrorZ(clean);
  return clean;
}

Mesh MirrorZ(const Mesh& mesh) {
  Mesh out = mesh;
  for (auto& v : out.vertices) v.z() = -v.z();
  for (auto& n : out.normals) n.z() = -n.z();
  for (auto& t : out.triangles) std::swap(t[1], t[2]);
  return out;
}

const std::vector<CatalogShape>& ProceduralCatalog() {
  static const std::vector<CatalogShape>* catalog = [] {
    auto* c = new std::vector<CatalogShape>();
    ShoeParams canonical;  // the defaults: an everyday runner
    c->push_back({"canonical", "Canonical runner", canonical});

    ShoeParams court = canonical;  // high-top basketball shoe
    court.ball_width = 0.112;
    court.heel_width = 0.078;
    court.sole_thickness = 0.028;
    court.heel_height = 0.036;
    court.toe_spring = 0.010;
    court.toe_box_height = 0.056;
    court.instep_height = 0.095;
    court.collar_height = 0.135;
    court.collar_length = 0.120;
    c->push_back({"court_hightop", "Court high-top", court});

    ShoeParams loafer = canonical;  // low slip-on with a thin sole
    loafer.ball_width = 0.094;
    loafer.heel_width = 0.062;
    loafer.toe_pointiness = 0.35;
    loafer.sole_thickness = 0.010;
    loafer.heel_height = 0.024;
    loafer.toe_spring = 0.008;
    loafer.sole_flare = 0.003;
    loafer.toe_box_height = 0.036;
    loafer.instep_height = 0.060;
    loafer.collar_height = 0.045;
    loafer.collar_length = 0.150;
    c->push_back({"loafer", "Slip-on loafer", loafer});

    ShoeParams boot = canonical;  // ankle boot with a tall shaft
    boot.ball_width = 0.106;
    boot.heel_width = 0.074;
    boot.sole_thickness = 0.026;
    boot.heel_height = 0.042;
    boot.toe_spring = 0.012;
    boot.toe_box_height = 0.055;
    boot.instep_height = 0.105;
    boot.collar_height = 0.180;
    boot.collar_length = 0.105;
    c->push_back({"chelsea_boot", "Chelsea boot", boot});

    ShoeParams pump = canonical;  // pointed pump on a high heel
    pump.length = 0.255;
    pump.ball_width = 0.084;
    pump.heel_width = 0.056;
    pump.toe_pointiness = 1.0;
    pump.arch_inset = 0.25;
    pump.sole_thickness = 0.008;
    pump.heel_height = 0.075;
    pump.toe_spring = 0.006;
    pump.sole_flare = 0.002;
    pump.toe_box_height = 0.030;
    pump.instep_height = 0.055;
    pump.collar_height = 0.050;
    pump.collar_length = 0.140;
    c->push_back({"pump", "Pointed pump", pump});

    ShoeParams trail = canonical;  // chunky trail runner: wide, thick, strong toe spring
    trail.length = 0.295;
    trail.ball_width = 0.114;
    trail.heel_width = 0.080;
    trail.sole_thickness = 0.034;
    trail.heel_height = 0.046;
    trail.toe_spring = 0.028;
    trail.sole_flare = 0.010;
    trail.toe_box_height = 0.054;
    trail.instep_height = 0.088;
    trail.collar_height = 0.078;
    c->push_back({"trail_runner", "Chunky trail runner", trail});
    return c;
  }();
  return *catalog;
}

}  // namespace vton::core::shoe
