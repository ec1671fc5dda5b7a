// Element laws: energy, internal force and consistent tangent.
//
// Cable (two ends xa, xb; unstressed length L0' at the current temperature):
//   L = |xb - xa|,  e = (xb - xa) / L,
//   N = EA (L - L0') / L0'  if L > L0',  else 0 (slack: no force, no stiffness),
//   energy  W = EA (L - L0')^2 / (2 L0')  (taut), 0 (slack),
//   force on the element's end b (the internal force vector, = dW/dxb) = N e, on a: -N e,
//   tangent d(N e)/dxb = (EA/L0') e e^T + (N/L) (I - e e^T)  (material + geometric).
// Exact for any displacement (total Lagrangian with the engineering-strain law).
#pragma once

#include "fem/structure.h"

#include <Eigen/Core>

namespace fastcal::fem {

struct CableResponse {
  double length_m = 0;          // current length L
  double tension_n = 0;         // N (>= 0)
  double energy_j = 0;          // W
  Vec3 force_b = Vec3::Zero();  // dW/dxb = N e
  Mat3 k_bb = Mat3::Zero();     // d(force_b)/dxb; the element tangent is [k -k; -k k]
  bool slack = false;
};

// Requires L0' > 0. A zero-length cable (xa == xb) is reported slack with zero
// stiffness rather than dividing by zero.
CableResponse EvaluateCable(const Vec3& xa, const Vec3& xb, double ea_n, double unstressed_length_m);

// The same law given the chord d = xb - xa [m] directly (the assembler forms d from
// reference chords and displacement differences, which keeps its round-off at
// eps |d| instead of eps |x|).
inline CableResponse EvaluateCableChord(const Vec3& d, double ea_n, double l0) {
  CableResponse r;
  const double length = d.norm();
  r.length_m = length;
  if (!(length > l0) || length == 0.0) {
    r.slack = true;
    return r;
  }
  const Vec3 e = d / length;
  const double stiff = ea_n / l0;
  const double n = stiff * (length - l0);
  r.tension_n = n;
  r.energy_j = 0.5 * stiff * (length - l0) * (length - l0);
  r.force_b = n * e;
  const double g = n / length;
  r.k_bb = (stiff - g) * (e * e.transpose());
  r.k_bb.diagonal().array() += g;
  return r;
}

// Linear 3-D frame element: global 12x12 stiffness (DOF order ux uy uz rx ry rz at
// node i, then node j) and the global equivalent nodal force of a free thermal
// elongation alpha*dT (the force that the element exerts when its ends are held).
using Mat12 = Eigen::Matrix<double, 12, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;
Mat12 BeamStiffness(const Beam& beam, const Vec3& xi, const Vec3& xj);
Vec12 BeamThermalForce(const Beam& beam, const Vec3& xi, const Vec3& xj, double delta_t_k);

}  // namespace fastcal::fem
