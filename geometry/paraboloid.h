// The working paraboloid of FAST (paper eq. 12; docs/conventions.md §4-5).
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
// Conventions (ParaboloidParams::convention; the model file's [paraboloid] convention):
//   fast:  f = focal_ratio R; h such that the paraboloid meets the sphere on the rim
//          of the illuminated aperture (radius a = aperture/2): h = a^2/(4f) - (R - sqrt(R^2 - a^2)).
//   cumcm: the focus lies on the concentric sphere of radius R - F, F = cumcm_focal_fraction R,
//          so f = F + h; h is chosen by the same rim condition (solved by fixed point).
// The illuminated aperture: the nodes whose angle to the axis is at most
// theta_rim = asin(a / R) (in the base state).
#pragma once

#include <Eigen/Core>

#include <cmath>

#include <string>
#include <vector>

namespace fastcal::geometry {

using Vec3 = Eigen::Vector3d;

enum class ParaboloidConvention { kFast, kCumcm };
// "fast" or "cumcm" (the names of the model file and the database).
const char* ParaboloidConventionName(ParaboloidConvention c);
// Parses a name; throws std::invalid_argument naming the value otherwise.
ParaboloidConvention ParseParaboloidConvention(const std::string& name);

// The few numbers that fix the working paraboloid of every pointing (the model file's
// [sphere] radius and [paraboloid] table, the database's /base/node_positions_m attrs).
struct ParaboloidParams {
  ParaboloidConvention convention = ParaboloidConvention::kFast;
  double sphere_radius_m = 300.4;       // R, of the base sphere
  double focal_ratio = 0.4611;          // f / R (convention fast)
  double cumcm_focal_fraction = 0.466;  // F / R (convention cumcm)
  double aperture_diameter_m = 300;     // of the illuminated aperture, < 2 R
  // True if every field is finite and in range; otherwise `why` names the field.
  bool Check(std::string* why = nullptr) const;
};

// Unit axis of the paraboloid for a pointing; angles in degrees. The one azimuth /
// zenith convention of the project: the same vector as DirectionFromAzZen
// (spherical_geometry.h); throws std::invalid_argument on non-finite angles.
Vec3 AxisFromPointing(double azimuth_deg, double zenith_deg);

class Paraboloid {
 public:
  // Throws std::invalid_argument on a non-finite or impossible geometry (the message
  // of ParaboloidParams::Check, or the axis).
  Paraboloid(const ParaboloidParams& params, const Vec3& axis);
  Paraboloid(const ParaboloidParams& params, double azimuth_deg, double zenith_deg);

  const Vec3& axis() const { return axis_; }
  double sphere_radius_m() const { return r_; }
  double vertex_offset_m() const { return h_; }  // h
  double focal_length_m() const { return f_; }
  double rim_cos() const { return cos_rim_; }  // cos(theta_rim)

  // Polar radius of the paraboloid at angle theta to the axis (c = cos theta) [m].
  double Rho(double c) const { return 2 * (r_ + h_) / (c + std::sqrt(c * c * (1 - q_) + q_)); }
  // d rho / d c.
  double RhoPrime(double c) const;
  // Rho(c) and RhoPrime(c) with one square root (the same values, bit for bit; inline
  // for the query's vectorised loops). Defined for |c| <= 1 (the root's argument is
  // >= min(1, q) > 0 there).
  void RhoAndPrime(double c, double* rho, double* rho_prime) const {
    const double s = std::sqrt(c * c * (1 - q_) + q_);
    const double den = c + s;
    *rho = 2 * (r_ + h_) / den;
    *rho_prime = -2 * (r_ + h_) * (1 + c * (1 - q_) / s) / (den * den);
  }
  // Radial deviation d(theta) = rho - R [m].
  double Deviation(double c) const { return Rho(c) - r_; }
  // True if a point in direction x (any length) is inside the illuminated aperture.
  bool InAperture(const Vec3& x) const { return x.normalized().dot(axis_) >= cos_rim_; }

 private:
  void Init(const ParaboloidParams& params);
  Vec3 axis_;
  double r_ = 0, h_ = 0, f_ = 0, q_ = 0, cos_rim_ = 0;
};

// The geometric strokes S_G of eq. 12-13 in this project's convention (strokes positive
// toward the centre) for nodes at the given base positions (any length; only their
// directions matter): -d(theta_i) where the direction is in the aperture, 0 elsewhere
// [m]. out has base_positions_m.size() values.
void GeometricStrokes(const Paraboloid& p, const std::vector<Vec3>& base_positions_m, double* out);

}  // namespace fastcal::geometry
