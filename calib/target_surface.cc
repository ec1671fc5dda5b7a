#include "calib/target_surface.h"

#include <cmath>

namespace fastcal::calib {

TargetSurface::TargetSurface(const Paraboloid& p, const std::vector<Vec3>& base, bool membership_from_current_direction)
    : p_(p), base_(base), from_current_(membership_from_current_direction) {
  in_aperture_.resize(base.size());
  for (size_t i = 0; i < base.size(); ++i) {
    in_aperture_[i] = p_.InAperture(base[i]);
    num_aperture_ += in_aperture_[i];
  }
}

double TargetSurface::ShapeError(int i, const Vec3& x, Vec3* grad) const {
  const double len = x.norm();
  const Vec3 xh = x / len;
  const double c = xh.dot(p_.axis());
  if (from_current_ ? c < p_.rim_cos() : !in_aperture_[i]) {
    if (grad) *grad = xh;
    return len - p_.sphere_radius_m();
  }
  if (grad) *grad = xh - p_.RhoPrime(c) * (p_.axis() - c * xh) / len;
  return len - p_.Rho(c);
}

double BlendedTarget::ShapeError(int node, const Vec3& x, Vec3* grad) const {
  Vec3 g_to, g_from;
  const double e_to = to->ShapeError(node, x, grad ? &g_to : nullptr);
  double e_from;
  if (from) {
    e_from = from->ShapeError(node, x, grad ? &g_from : nullptr);
  } else {
    e_from = x.norm() - to->paraboloid().sphere_radius_m();
    g_from = x.normalized();
  }
  if (grad) *grad = (1 - lambda) * g_from + lambda * g_to;
  return (1 - lambda) * e_from + lambda * e_to;
}

Eigen::VectorXd TargetSurface::GeometricStrokes() const {
  Eigen::VectorXd s(static_cast<int>(base_.size()));
  geometry::GeometricStrokes(p_, base_, s.data());
  return s;
}

}  // namespace fastcal::calib
