// The target surface of a virtual calibration (paper eq. 12): the working paraboloid
// (geometry/paraboloid.h) inside the illuminated aperture, the base sphere outside.
#pragma once

#include "geometry/paraboloid.h"

#include <Eigen/Core>

#include <vector>

namespace fastcal::calib {

using geometry::Paraboloid;
using Vec3 = Eigen::Vector3d;

// The target surface of a calibration: the paraboloid inside the aperture, the
// base sphere outside. Aperture membership is fixed per node from its base-state
// direction. Shape error of a node at x: g = |x| - target radius along x's direction.
// Because the paraboloid is evaluated along the CURRENT direction but membership is
// decided by the BASE direction, the target radius of a node jumps by d(x) when the
// aperture edge passes its base direction (docs/error-study.md, section 3).
// membership_from_current_direction = true (an experiment of the error study, not
// used by the database build) decides membership from x's direction instead: the
// target radius is then continuous in x (d = 0 on the rim), with a kink;
// in_aperture() and num_aperture_nodes() still report the base-state membership.
class TargetSurface {
 public:
  TargetSurface(const Paraboloid& p, const std::vector<Vec3>& base_positions_m, bool membership_from_current_direction = false);
  const Paraboloid& paraboloid() const { return p_; }
  bool in_aperture(int node) const { return in_aperture_[node]; }
  int num_aperture_nodes() const { return num_aperture_; }
  // Shape error [m] and its gradient with respect to x.
  double ShapeError(int node, const Vec3& x, Vec3* gradient = nullptr) const;
  // The geometric stroke S_G of eq. 12-13 in this project's convention (strokes
  // positive toward the centre): -d(theta_i) for aperture nodes, 0 elsewhere [m].
  Eigen::VectorXd GeometricStrokes() const;

 private:
  Paraboloid p_;
  std::vector<Vec3> base_;
  std::vector<bool> in_aperture_;
  int num_aperture_ = 0;
  bool from_current_ = false;
};

// A target part way between two target surfaces, for continuation: the target radius
// along x is (1 - lambda) r_from + lambda r_to; from = nullptr means the base sphere.
struct BlendedTarget {
  const TargetSurface* from = nullptr;
  const TargetSurface* to = nullptr;
  double lambda = 1.0;
  double ShapeError(int node, const Vec3& x, Vec3* gradient = nullptr) const;
};

}  // namespace fastcal::calib
