#include "interp/shape_functions.h"

#include <stdexcept>
#include <string>

#include "interp/area_coordinates.h"

namespace fastcal::interp {

std::array<double, 6> QuadraticShapeFunctions(const Eigen::Vector3d& L) {
  const double l1 = L[0], l2 = L[1], l3 = L[2];
  return {l1 * (2.0 * l1 - 1.0), l2 * (2.0 * l2 - 1.0), l3 * (2.0 * l3 - 1.0), 4.0 * l1 * l2, 4.0 * l2 * l3, 4.0 * l3 * l1};
}

Eigen::Vector3d TriangleAreaCoordinates(const mesh::Layout& layout, mesh::TriangleId triangle, const Eigen::Vector3d& direction,
                                        AreaCoordinateScheme scheme) {
  if (triangle < 0 || triangle >= static_cast<mesh::TriangleId>(layout.triangles.size()))
    throw std::invalid_argument("triangle id " + std::to_string(triangle) + " is not in the layout (" +
                                std::to_string(layout.triangles.size()) + " triangles)");
  const Eigen::Vector3d& a = layout.NodeDirection(triangle, 0);
  const Eigen::Vector3d& b = layout.NodeDirection(triangle, 1);
  const Eigen::Vector3d& c = layout.NodeDirection(triangle, 2);
  if (scheme == AreaCoordinateScheme::kSphericalArea) return SphericalAreaCoordinates(a, b, c, direction.normalized()).coordinates;
  return GnomonicCoordinates(a, b, c, direction);
}

Weights6 ShapeWeights(const mesh::Layout& layout, mesh::TriangleId triangle, const Eigen::Vector3d& direction,
                      AreaCoordinateScheme scheme) {
  const Eigen::Vector3d L = TriangleAreaCoordinates(layout, triangle, direction, scheme);
  Weights6 w;
  w.ids = layout.triangles[triangle];
  w.weights = QuadraticShapeFunctions(L);
  return w;
}

}  // namespace fastcal::interp
