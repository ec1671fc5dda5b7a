// Convenience: locate an apex and compute its six-node weights in one call.
#pragma once

#include <Eigen/Core>

#include "interp/shape_functions.h"
#include "interp/triangle_locator.h"
#include "mesh/layout.h"

namespace fastcal::interp {

struct SpatialWeights {
  LocateResult location;  // status, triangle, margin, zenith
  Weights6 weights;       // valid only if location.ok()
};

// Locates `direction` with `locator` (built from `layout`) and, if it is in
// the calibrated cap (kInside or kRimSliver), fills the six ids and weights.
// Otherwise `weights` is left zero and location.status says why. Never
// throws for a locator built from the same layout.
SpatialWeights ComputeSpatialWeights(const mesh::Layout& layout, const TriangleLocator& locator, const Eigen::Vector3d& direction,
                                     AreaCoordinateScheme scheme = AreaCoordinateScheme::kGnomonic);

}  // namespace fastcal::interp
