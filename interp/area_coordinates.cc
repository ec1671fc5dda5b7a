#include "interp/area_coordinates.h"

#include <limits>

#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"

namespace fastcal::interp {

Eigen::Vector3d GnomonicCoordinates(const Eigen::Vector3d& v1, const Eigen::Vector3d& v2, const Eigen::Vector3d& v3,
                                    const Eigen::Vector3d& p) {
  const Eigen::Vector3d vol(p.dot(v2.cross(v3)), p.dot(v3.cross(v1)), p.dot(v1.cross(v2)));
  const double sum = vol.sum();
  if (!(sum > 0.0) && !(sum < 0.0)) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  // For a clockwise triangle all V_i change sign together: the ratio is the
  // same. A negative sum with a counterclockwise triangle means p is on the
  // far side; callers never pass that (documented).
  return vol / sum;
}

SphericalAreaCoordinatesResult SphericalAreaCoordinates(const Eigen::Vector3d& v1, const Eigen::Vector3d& v2, const Eigen::Vector3d& v3,
                                                        const Eigen::Vector3d& p) {
  using geometry::SignedSphericalTriangleArea;
  SphericalAreaCoordinatesResult r;
  r.area_sr = geometry::SignedSphericalTriangleArea(v1, v2, v3);
  r.sub_areas_sr = Eigen::Vector3d(geometry::SignedSphericalTriangleArea(p, v2, v3), geometry::SignedSphericalTriangleArea(v1, p, v3),
                                   geometry::SignedSphericalTriangleArea(v1, v2, p));
  if (r.area_sr == 0.0) {
    r.coordinates = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  } else {
    r.coordinates = r.sub_areas_sr / r.area_sr;
  }
  return r;
}

}  // namespace fastcal::interp
