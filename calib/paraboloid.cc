#include "calib/paraboloid.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::calib {

Vec3 AxisFromPointing(double azimuth_deg, double zenith_deg) {
  if (!std::isfinite(azimuth_deg) || !std::isfinite(zenith_deg))
    throw std::invalid_argument(fmt::format("pointing ({}, {}) deg is not finite", azimuth_deg, zenith_deg));
  const double a = azimuth_deg * M_PI / 180, z = zenith_deg * M_PI / 180;
  return -Vec3(std::sin(z) * std::cos(a), std::sin(z) * std::sin(a), std::cos(z));
}

Paraboloid::Paraboloid(const models::ModelConfig& c, const Vec3& axis) : axis_(axis.normalized()) {
  if (!axis.allFinite() || axis.norm() == 0) throw std::invalid_argument("paraboloid axis is not a finite non-zero vector");
  Init(c);
}

Paraboloid::Paraboloid(const models::ModelConfig& c, double azimuth_deg, double zenith_deg)
    : Paraboloid(c, AxisFromPointing(azimuth_deg, zenith_deg)) {}

void Paraboloid::Init(const models::ModelConfig& c) {
  r_ = c.sphere_radius_m;
  const double a = 0.5 * c.aperture_diameter_m;
  if (!(a < r_)) throw std::invalid_argument("aperture radius must be below the sphere radius");
  const double sag = r_ - std::sqrt(r_ * r_ - a * a);  // depth of the sphere's rim below its vertex
  if (c.paraboloid == models::ParaboloidConvention::kFast) {
    f_ = c.focal_ratio * r_;
    h_ = a * a / (4 * f_) - sag;
  } else {
    const double big_f = c.cumcm_focal_fraction * r_;
    h_ = 0;
    for (int k = 0; k < 100; ++k) {
      const double next = a * a / (4 * (big_f + h_)) - sag;
      if (std::abs(next - h_) < 1e-15) break;
      h_ = next;
    }
    f_ = big_f + h_;
  }
  q_ = (r_ + h_) / f_;
  cos_rim_ = std::sqrt(1 - (a / r_) * (a / r_));
}

double Paraboloid::Rho(double c) const { return 2 * (r_ + h_) / (c + std::sqrt(c * c * (1 - q_) + q_)); }

double Paraboloid::RhoPrime(double c) const {
  const double s = std::sqrt(c * c * (1 - q_) + q_);
  const double den = c + s;
  return -2 * (r_ + h_) * (1 + c * (1 - q_) / s) / (den * den);
}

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
  Eigen::VectorXd s = Eigen::VectorXd::Zero(static_cast<int>(base_.size()));
  for (size_t i = 0; i < base_.size(); ++i)
    if (in_aperture_[i]) s[i] = -p_.Deviation(base_[i].normalized().dot(p_.axis()));
  return s;
}

}  // namespace fastcal::calib
