#pragma once

#include "core/geometry/rigid3.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::shoe {

// Smooth synthetic foot motion for clips (demo, synthetic video data). World frame:
// metres, +y up, ground at y = 0, the person facing +x at yaw 0 (so +z is their right).
struct FootMotion {
  double step_period_s = 1.2;  // one step cycle per foot
  double heel_lift_rad = 0.45; // heel-off pitch about the toe
  double lift_m = 0.05;        // foot clearance in swing
  double stride_m = 0.0;       // forward travel per cycle (0 = stepping in place)
  double turn_rate_rad_s = 0;  // body yaw rate (turning on the spot)
  double yaw0_rad = 0;
  double stance_width_m = 0.2; // distance between the feet
  double phase_offset = 0.5;   // right foot's phase relative to the left
  bool crossed = false;        // legs crossed: each foot on the other's side
};

// world_from_model of one foot's shoe (canonical model space of that side) at time t.
geometry::Rigid3d WorldFromFoot(const FootMotion& motion, Side side, double t_s);

}  // namespace vton::core::shoe
