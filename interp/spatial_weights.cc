#include "interp/spatial_weights.h"

namespace fastcal::interp {

SpatialWeights ComputeSpatialWeights(const mesh::Layout& layout, const TriangleLocator& locator, const Eigen::Vector3d& direction,
                                     AreaCoordinateScheme scheme) {
  SpatialWeights out;
  out.location = locator.Locate(direction);
  if (out.location.ok()) out.weights = ShapeWeights(layout, out.location.triangle, direction, scheme);
  return out;
}

}  // namespace fastcal::interp
