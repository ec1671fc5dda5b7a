// Area coordinates of a direction in a spherical triangle (paper eq. 2–4;
// scheme and trade-offs in docs/interpolation.md).
//
// Two coordinate systems are provided:
//  - GnomonicCoordinates (used for interpolation): barycentric coordinates
//    of the central (gnomonic) projection of P onto the plane of the
//    triangle's vertices, λ_i = V_i / (V_1 + V_2 + V_3) with
//    V_1 = P·(v2×v3), V_2 = P·(v3×v1), V_3 = P·(v1×v2). The arc midpoint of
//    an edge projects onto the chord midpoint, so it has coordinates exactly
//    (½, ½, 0); on an edge the coordinates depend only on the edge's two
//    vertices (the opposite coordinate is 0), so interpolation is continuous
//    across shared edges.
//  - SphericalAreaCoordinates (the paper's literal eq. 2): L_i = A_i / A_0
//    with Girard areas A_1 = area(P23), A_2 = area(1P3), A_3 = area(12P).
//    The arc midpoint of an edge does NOT get (½, ½, 0) and on an edge the
//    coordinates depend on the opposite vertex: kept for comparison only.
// Both are exactly 1 at their own vertex, sum to 1, are ≥ 0 inside the
// triangle and negative outside across the corresponding edge; they agree
// to O(h²) for a triangle of angular size h.
#pragma once

#include <Eigen/Core>

namespace fastcal::interp {

// Gnomonic area coordinates (λ1, λ2, λ3) of direction p (any length > 0)
// in the triangle v1, v2, v3 (unit vectors, counterclockwise or not, the
// triangle smaller than a hemisphere, p on the triangle's side of the sphere
// so that V_1 + V_2 + V_3 > 0). Returns NaNs if V_1 + V_2 + V_3 is not > 0.
Eigen::Vector3d GnomonicCoordinates(const Eigen::Vector3d& v1, const Eigen::Vector3d& v2, const Eigen::Vector3d& v3,
                                    const Eigen::Vector3d& p);

struct SphericalAreaCoordinatesResult {
  Eigen::Vector3d coordinates;   // L_i = A_i / A_0
  Eigen::Vector3d sub_areas_sr;  // signed A_1, A_2, A_3, steradians
  double area_sr = 0.0;          // signed A_0 (> 0 when counterclockwise)
};

// The paper's spherical area coordinates of unit direction p in triangle
// v1, v2, v3 (unit vectors). Sub-areas are signed with the orientation of
// (v1, v2, v3), so A_1 + A_2 + A_3 = A_0 also for p outside the triangle.
// NaN coordinates for a degenerate triangle (A_0 = 0).
SphericalAreaCoordinatesResult SphericalAreaCoordinates(const Eigen::Vector3d& v1, const Eigen::Vector3d& v2, const Eigen::Vector3d& v3,
                                                        const Eigen::Vector3d& p);

}  // namespace fastcal::interp
