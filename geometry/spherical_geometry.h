// Geometry on the unit trajectory sphere of paraboloid apexes.
//
// Frame (docs/conventions.md §2-3): origin at the centre of the base sphere, z up, the
// reflector below (z < 0). An apex direction is the unit vector of the
// paraboloid axis, which points from the centre AWAY from the source:
//
//   axis(α, ζ) = −(sin ζ cos α, sin ζ sin α, cos ζ)
//
// for source azimuth α (in the xy-plane from +x toward +y) and zenith angle
// ζ = 90° − elevation. So ζ = 0 is the bottom point (0, 0, −1) and the
// calibrated cap is ζ ≤ 40°. Angles are in degrees where the name says
// `_deg`, otherwise in radians; areas of spherical triangles are in
// steradians (multiply by R² for m²).
#pragma once

#include <Eigen/Core>

namespace fastcal::geometry {

// Azimuth and zenith angle of a paraboloid apex, in degrees.
struct AzZen {
  double azimuth_deg = 0.0;  // source azimuth α, in [0, 360)
  double zenith_deg = 0.0;   // source zenith angle ζ, in [0, 180]
};

// Unit apex direction for (azimuth_deg, zenith_deg); any finite angles are
// accepted (azimuth is periodic). Returns NaNs for non-finite input.
Eigen::Vector3d DirectionFromAzZen(double azimuth_deg, double zenith_deg);
inline Eigen::Vector3d DirectionFromAzZen(const AzZen& a) { return DirectionFromAzZen(a.azimuth_deg, a.zenith_deg); }

// Inverse of DirectionFromAzZen. `direction` need not be unit length (it is
// normalised). Azimuth is in [0, 360); at the poles (ζ = 0 or 180, where it
// is undefined) the azimuth is 0. Returns NaNs for a zero or non-finite
// vector.
AzZen AzZenFromDirection(const Eigen::Vector3d& direction);

// Zenith angle in degrees of an apex direction (need not be unit), computed
// stably with atan2 (accurate near 0 and near the 40° rim).
double ZenithDeg(const Eigen::Vector3d& direction);

// Central angle in radians between two directions (need not be unit),
// computed with atan2(|a×b|, a·b): accurate for tiny and near-π angles.
double CentralAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// Signed area in steradians of the spherical triangle with unit vertices
// a, b, c (great-circle edges), by Girard's theorem (spherical excess) in
// the Van Oosterom–Strackee form
//     tan(E/2) = a·(b×c) / (1 + a·b + b·c + c·a),
// evaluated with atan2 so that it is robust for tiny triangles. Positive
// when a, b, c are counterclockwise seen from outside the sphere
// (a·(b×c) > 0). Valid for triangles smaller than a hemisphere; inputs must
// be unit vectors (not checked).
double SignedSphericalTriangleArea(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

// |SignedSphericalTriangleArea(a, b, c)|.
double SphericalTriangleArea(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

// Interior angle in radians at vertex a of the spherical triangle (a, b, c)
// (angle between the great circles a–b and a–c), in [0, π]. Unit inputs.
double SphericalCornerAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

// Arc midpoint of the great-circle arc a–b (unit vectors, not antipodal):
// the normalised chord midpoint (a + b)/|a + b|.
Eigen::Vector3d ArcMidpoint(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// Area in steradians of the spherical cap {ζ ≤ cap_zenith_deg}: 2π(1 − cos ζ).
double CapArea(double cap_zenith_deg);

// Area in steradians between the small circle ζ = cap_zenith_deg and the
// great-circle arc joining two points on it that are `azimuth_span_rad`
// apart (0 < span < π): the thin "sliver" of the cap outside a rim triangle.
// Equals span (1 − cos ζ) − area(pole, r1, r2).
double RimSliverArea(double cap_zenith_deg, double azimuth_span_rad);

}  // namespace fastcal::geometry
