#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace vton::core::shoe {

enum class Side : uint8_t { kLeft = 0, kRight = 1 };
const char* SideName(Side side);  // "left" / "right"

// Shoe model space (DESIGN.md): metres, origin at the sole's centre, +x toe, +y up; a
// right shoe is the left one mirrored in z. Note: DESIGN.md puts a left shoe's lateral
// side at +z, but with +x toe and +y up a right-handed frame has +z on the wearer's
// right, the MEDIAL side of a left shoe. We keep the axes and the mirror rule and build
// shoes as they are worn: a left shoe's lateral (outer) side is -z, its arch at +z.
//
// Parameters of the procedural shoe, all in metres.
struct ShoeParams {
  double length = 0.280;           // heel tip to toe tip
  double ball_width = 0.102;       // widest, at the ball of the foot
  double heel_width = 0.068;
  double toe_pointiness = 0.0;     // 0 round toe .. 1 pointed toe
  double arch_inset = 0.18;        // medial waist narrowing at the arch, fraction of width
  double sole_thickness = 0.022;   // under the forefoot
  double heel_height = 0.034;      // sole thickness under the heel (a pump's heel is high)
  double toe_spring = 0.016;       // lift of the sole's underside at the toe tip
  double sole_flare = 0.006;       // how far the sole sticks out beyond the upper
  double toe_box_height = 0.048;   // upper height above the sole at the toe box
  double instep_height = 0.082;    // upper height at the instep
  double collar_height = 0.070;    // height of the collar opening's rim at the heel
  double collar_length = 0.110;    // how far the opening reaches from the heel toward the toe

  // OK when every value is finite and the shape is buildable; names the bad field.
  absl::Status Validate() const;
};

enum class ShoePart : uint8_t { kSole = 0, kUpper = 1 };

// A triangle mesh in shoe model space. Triangles wind counter-clockwise seen from
// outside; `normals` are per-vertex unit normals; `uvs` are (along the shoe 0 heel .. 1
// toe, around/up) for procedural texturing; `triangle_parts` says which part each
// triangle belongs to. The upper is open at the collar, so the mesh is not closed.
struct Mesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector2f> uvs;
  std::vector<Eigen::Vector3i> triangles;
  std::vector<ShoePart> triangle_parts;

  struct Bounds3f {
    Eigen::Vector3f min = Eigen::Vector3f::Zero();
    Eigen::Vector3f max = Eigen::Vector3f::Zero();
    Eigen::Vector3f sizes() const { return max - min; }
  };
  Bounds3f Bounds() const;
  void ComputeNormals();
};

// Builds the left shoe for `params`, or the right shoe (the left mirrored in z).
absl::StatusOr<Mesh> BuildShoeMesh(const ShoeParams& params, Side side);

// Mirror in z (left <-> right), keeping triangles wound outward.
Mesh MirrorZ(const Mesh& mesh);

// The procedural catalog: clearly different shapes. "canonical" is the shoe the 40
// keypoints are defined on (DESIGN.md); every other shape is aligned to it.
struct CatalogShape {
  std::string id;
  std::string name;
  ShoeParams params;
};
const std::vector<CatalogShape>& ProceduralCatalog();

}  // namespace vton::core::shoe
