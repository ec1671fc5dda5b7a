// Six-node quadratic interpolation on a spherical triangle of a layout
// (paper eq. 5–6; docs/interpolation.md).
//
// Shape functions of area coordinates (L1, L2, L3):
//   Φ_i = L_i (2 L_i − 1), i = 1, 2, 3 (vertices),
//   Φ4 = 4 L1 L2 (midpoint of edge 1–2), Φ5 = 4 L2 L3 (2–3), Φ6 = 4 L3 L1 (3–1).
// With the gnomonic coordinates (interp/area_coordinates.h) the arc
// midpoints of the layout are exactly at (½, ½, 0), so each Φ_i is 1 at its
// own node and 0 at the other five: nodal values are reproduced exactly and
// the interpolant is continuous across shared edges.
#pragma once

#include <array>

#include <Eigen/Core>

#include "mesh/layout.h"

namespace fastcal::interp {

// Which area coordinates feed the shape functions.
enum class AreaCoordinateScheme {
  kGnomonic,       // default: exact at all six nodes, continuous
  kSphericalArea,  // paper eq. 2 literally; NOT exact at the midpoints
};

// Point ids and weights of one interpolation: value(P) = Σ w[k] · y[ids[k]].
// Order as in the topology table: three vertices, then midpoints 1–2, 2–3,
// 3–1. The weights sum to 1 (to rounding).
struct Weights6 {
  std::array<mesh::PointId, 6> ids{};
  std::array<double, 6> weights{};
};

// Φ_1..Φ_6 at area coordinates L (any L; the sum of Φ is (ΣL)(2ΣL − 1)).
std::array<double, 6> QuadraticShapeFunctions(const Eigen::Vector3d& L);

// Area coordinates of `direction` (any length > 0) in triangle `triangle`
// of `layout` under `scheme`.
Eigen::Vector3d TriangleAreaCoordinates(const mesh::Layout& layout, mesh::TriangleId triangle, const Eigen::Vector3d& direction,
                                        AreaCoordinateScheme scheme = AreaCoordinateScheme::kGnomonic);

// Interpolation weights of `direction` in `triangle` (normally the one
// returned by TriangleLocator). A direction slightly outside the triangle
// (rim sliver) gives the quadratic extrapolation. Throws
// std::invalid_argument if `triangle` is not a row of the topology table;
// returns NaN weights for a zero or non-finite direction.
Weights6 ShapeWeights(const mesh::Layout& layout, mesh::TriangleId triangle, const Eigen::Vector3d& direction,
                      AreaCoordinateScheme scheme = AreaCoordinateScheme::kGnomonic);

}  // namespace fastcal::interp
