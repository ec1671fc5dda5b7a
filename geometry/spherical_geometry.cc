#include "geometry/spherical_geometry.h"

#include <cmath>
#include <limits>

#include <Eigen/Geometry>

namespace fastcal::geometry {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kRadToDeg = 180.0 / kPi;
}  // namespace

Eigen::Vector3d DirectionFromAzZen(double azimuth_deg, double zenith_deg) {
  const double a = azimuth_deg * kDegToRad;
  const double z = zenith_deg * kDegToRad;
  const double s = std::sin(z);
  return Eigen::Vector3d(-s * std::cos(a), -s * std::sin(a), -std::cos(z));
}

AzZen AzZenFromDirection(const Eigen::Vector3d& direction) {
  AzZen out;
  const double n = direction.norm();
  if (!(n > 0.0) || !std::isfinite(n)) {
    out.azimuth_deg = std::numeric_limits<double>::quiet_NaN();
    out.zenith_deg = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  // Source vector s = −direction; zenith is the angle of s from +z.
  const double sx = -direction.x(), sy = -direction.y(), sz = -direction.z();
  const double rho = std::hypot(sx, sy);
  out.zenith_deg = std::atan2(rho, sz) * kRadToDeg;
  if (rho == 0.0) {
    out.azimuth_deg = 0.0;
  } else {
    double az = std::atan2(sy, sx) * kRadToDeg;
    if (az < 0.0) az += 360.0;
    if (az >= 360.0) az -= 360.0;
    out.azimuth_deg = az;
  }
  return out;
}

double ZenithDeg(const Eigen::Vector3d& d) { return std::atan2(std::hypot(d.x(), d.y()), -d.z()) * kRadToDeg; }

double CentralAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

double SignedSphericalTriangleArea(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double triple = a.dot(b.cross(c));
  const double denom = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
  // atan2 returns the half excess in (−π, π]; for triangles smaller than a
  // hemisphere denom > 0 and the result is in (−π/2, π/2).
  return 2.0 * std::atan2(triple, denom);
}

double SphericalTriangleArea(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return std::abs(SignedSphericalTriangleArea(a, b, c));
}

double SphericalCornerAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // Normals of the planes (a, b) and (a, c); the corner angle is the angle
  // between them.
  const Eigen::Vector3d nb = a.cross(b);
  const Eigen::Vector3d nc = a.cross(c);
  return std::atan2(nb.cross(nc).norm(), nb.dot(nc));
}

Eigen::Vector3d ArcMidpoint(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return (a + b).normalized(); }

double CapArea(double cap_zenith_deg) {
  // 2π(1 − cos ζ) = 4π sin²(ζ/2), the latter without cancellation.
  const double s = std::sin(0.5 * cap_zenith_deg * kDegToRad);
  return 4.0 * kPi * s * s;
}

double RimSliverArea(double cap_zenith_deg, double azimuth_span_rad) {
  const Eigen::Vector3d pole(0.0, 0.0, -1.0);
  const Eigen::Vector3d r1 = DirectionFromAzZen(0.0, cap_zenith_deg);
  const Eigen::Vector3d r2 = DirectionFromAzZen(azimuth_span_rad * kRadToDeg, cap_zenith_deg);
  const double s = std::sin(0.5 * cap_zenith_deg * kDegToRad);
  const double sector = azimuth_span_rad * 2.0 * s * s;  // span (1 − cos ζ)
  return sector - SphericalTriangleArea(pole, r1, r2);
}

}  // namespace fastcal::geometry
