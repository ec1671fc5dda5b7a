// The working paraboloid of FAST (paper eq. 12, DESIGN.md section 3).
//
// Frame: origin at the sphere centre, z up. A source at azimuth alpha (from +x toward
// +y) and zenith angle zeta has the unit vector (sin zeta cos alpha, sin zeta sin
// alpha, cos zeta); the paraboloid axis points from the centre away from the source,
// axis = -(that). Its apex (vertex) is at (R + h) axis, focal length f. In polar form
// about the centre, with c = cos(theta) the cosine of the angle to the axis,
//   rho(c) = 2 (R + h) / (c + sqrt(c^2 (1 - q) + q)),  q = (R + h) / f,
// which equals eq. 12's 2f(-c + sqrt(c^2 + (R+h) sin^2/f)) / sin^2 and is regular at
// theta = 0. The radial deviation from the sphere is d = rho - R.
//
// Conventions (model file [paraboloid] convention):
//   fast:  f = focal_ratio R; h such that the paraboloid meets the sphere on the rim
//          of the illuminated aperture (radius a = aperture/2): h = a^2/(4f) - (R - sqrt(R^2 - a^2)).
//   cumcm: the focus lies on the concentric sphere of radius R - F, F = cumcm_focal_fraction R,
//          so f = F + h; h is chosen by the same rim condition (solved by fixed point).
// The illuminated aperture: the nodes whose angle to the axis is at most
// theta_rim = asin(a / R) (in the base state).
#pragma once

#include "models/reflector_model.h"

#include <Eigen/Core>

namespace fastcal::calib {

using fem::Vec3;

// Unit axis of the paraboloid for a pointing; angles in degrees.
Vec3 AxisFromPointing(double azimuth_deg, double zenith_deg);

class Paraboloid {
 public:
  // Throws std::invalid_argument on a non-finite or impossible geometry.
  Paraboloid(const models::ModelConfig& config, const Vec3& axis);
  Paraboloid(const models::ModelConfig& config, double azimuth_deg, double zenith_deg);

  const Vec3& axis() const { return axis_; }
  double sphere_radius_m() const { return r_; }
  double vertex_offset_m() const { return h_; }  // h
  double focal_length_m() const { return f_; }
  double rim_cos() const { return cos_rim_; }     // cos(theta_rim)

  // Polar radius of the paraboloid at angle theta to the axis (c = cos theta) [m].
  double Rho(double c) const;
  // d rho / d c.
  double RhoPrime(double c) const;
  // Radial deviation d(theta) = rho - R [m].
  double Deviation(double c) const { return Rho(c) - r_; }
  // True if a point in direction x (any length) is inside the illuminated aperture.
  bool InAperture(const Vec3& x) const { return x.normalized().dot(axis_) >= cos_rim_; }

 private:
  void Init(const models::ModelConfig& config);
  Vec3 axis_;
  double r_ = 0, h_ = 0, f_ = 0, q_ = 0, cos_rim_ = 0;
};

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
  TargetSurface(const Paraboloid& p, const std::vector<Vec3>& base_positions_m,
                bool membership_from_current_direction = false);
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
