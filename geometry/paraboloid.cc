#include "geometry/paraboloid.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::geometry {

const char* ParaboloidConventionName(ParaboloidConvention c) { return c == ParaboloidConvention::kFast ? "fast" : "cumcm"; }

ParaboloidConvention ParseParaboloidConvention(const std::string& name) {
  if (name == "fast") return ParaboloidConvention::kFast;
  if (name == "cumcm") return ParaboloidConvention::kCumcm;
  throw std::invalid_argument(fmt::format("paraboloid convention \"{}\" is neither \"fast\" nor \"cumcm\"", name));
}

bool ParaboloidParams::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(std::isfinite(sphere_radius_m) && sphere_radius_m > 0))
    return fail(fmt::format("sphere_radius_m = {} must be finite and > 0", sphere_radius_m));
  if (!(std::isfinite(aperture_diameter_m) && aperture_diameter_m > 0 && 0.5 * aperture_diameter_m < sphere_radius_m))
    return fail(
        fmt::format("aperture_diameter_m = {} must be > 0 and below the sphere's diameter {}", aperture_diameter_m, 2 * sphere_radius_m));
  if (convention == ParaboloidConvention::kFast && !(std::isfinite(focal_ratio) && focal_ratio > 0))
    return fail(fmt::format("focal_ratio = {} must be finite and > 0", focal_ratio));
  if (convention == ParaboloidConvention::kCumcm && !(std::isfinite(cumcm_focal_fraction) && cumcm_focal_fraction > 0))
    return fail(fmt::format("cumcm_focal_fraction = {} must be finite and > 0", cumcm_focal_fraction));
  return true;
}

Vec3 AxisFromPointing(double azimuth_deg, double zenith_deg) {
  if (!std::isfinite(azimuth_deg) || !std::isfinite(zenith_deg))
    throw std::invalid_argument(fmt::format("pointing ({}, {}) deg is not finite", azimuth_deg, zenith_deg));
  // The same vector as DirectionFromAzZen; kept in this form (degrees to radians as
  // x * pi / 180) because every stored calibration's axis was computed so.
  const double a = azimuth_deg * M_PI / 180, z = zenith_deg * M_PI / 180;
  return -Vec3(std::sin(z) * std::cos(a), std::sin(z) * std::sin(a), std::cos(z));
}

Paraboloid::Paraboloid(const ParaboloidParams& c, const Vec3& axis) : axis_(axis.normalized()) {
  if (!axis.allFinite() || axis.norm() == 0) throw std::invalid_argument("paraboloid axis is not a finite non-zero vector");
  Init(c);
}

Paraboloid::Paraboloid(const ParaboloidParams& c, double azimuth_deg, double zenith_deg)
    : Paraboloid(c, AxisFromPointing(azimuth_deg, zenith_deg)) {}

void Paraboloid::Init(const ParaboloidParams& c) {
  std::string why;
  if (!c.Check(&why)) throw std::invalid_argument("paraboloid: " + why);
  r_ = c.sphere_radius_m;
  const double a = 0.5 * c.aperture_diameter_m;
  const double sag = r_ - std::sqrt(r_ * r_ - a * a);  // depth of the sphere's rim below its vertex
  if (c.convention == ParaboloidConvention::kFast) {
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

double Paraboloid::RhoPrime(double c) const {
  const double s = std::sqrt(c * c * (1 - q_) + q_);
  const double den = c + s;
  return -2 * (r_ + h_) * (1 + c * (1 - q_) / s) / (den * den);
}

void GeometricStrokes(const Paraboloid& p, const std::vector<Vec3>& base, double* out) {
  for (size_t i = 0; i < base.size(); ++i) {
    out[i] = p.InAperture(base[i]) ? -p.Deviation(base[i].normalized().dot(p.axis())) : 0.0;
  }
}

}  // namespace fastcal::geometry
