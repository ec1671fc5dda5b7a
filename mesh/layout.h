// The layout of standard paraboloids on the trajectory sphere (docs/interpolation.md §2,
// paper §3.2 and Fig. 5): a coordinate table (one row per standard
// paraboloid / apex point) and a topology table (one row per six-node
// spherical triangle).
//
// Conventions (checked by ValidateLayout):
//  - Point ids are 0-based and contiguous: id i is points[i].
//  - A triangle row is {v1, v2, v3, m12, m23, m31}: three vertex ids,
//    counterclockwise seen from OUTSIDE the sphere (v1·(v2×v3) > 0), then
//    the ids of the midpoints of edges 1–2, 2–3, 3–1.
//  - Edges are great-circle arcs; a midpoint is the arc midpoint
//    (v_a + v_b)/|v_a + v_b| (see docs/interpolation.md for why).
//  - A shared edge has the same midpoint id in both triangles.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace fastcal::mesh {

using PointId = std::int32_t;     // row of the coordinate table
using TriangleId = std::int32_t;  // row of the topology table

// One standard paraboloid apex. The three fields are redundant on purpose
// (the database stores both forms); ValidateLayout checks they agree.
struct ApexPoint {
  double azimuth_deg = 0.0;                                     // in [0, 360)
  double zenith_deg = 0.0;                                      // in [0, cap]
  Eigen::Vector3d direction = Eigen::Vector3d(0.0, 0.0, -1.0);  // unit axis
};

// Six point ids of a six-node triangle: vertices 1, 2, 3 then midpoints of
// edges 1–2, 2–3, 3–1.
using TriangleNodes = std::array<PointId, 6>;

struct Layout {
  // Radius of the trajectory sphere in metres; used only to convert arcs and
  // areas to metres (all geometry is on the unit sphere).
  double trajectory_radius_m = 300.4;
  // Zenith angle of the rim of the calibrated cap, degrees (field angle is
  // twice this).
  double cap_zenith_deg = 40.0;
  // Coordinate table, indexed by PointId.
  std::vector<ApexPoint> points;
  // Topology table, indexed by TriangleId.
  std::vector<TriangleNodes> triangles;

  // Makes an ApexPoint from a direction (normalised) or from angles.
  static ApexPoint PointFromDirection(const Eigen::Vector3d& direction);
  static ApexPoint PointFromAzZen(double azimuth_deg, double zenith_deg);

  // Unit direction of vertex k (0, 1, 2) or node k (0..5) of triangle t.
  // No bounds checks: call on a validated layout.
  const Eigen::Vector3d& NodeDirection(TriangleId t, int k) const { return points[static_cast<std::size_t>(triangles[t][k])].direction; }
};

// Counts and edge statistics of a layout. Edge lengths are great-circle arcs
// between triangle VERTICES (not the half-edges to midpoints), in metres on
// the trajectory sphere; each edge counted once.
struct LayoutStats {
  int num_points = 0;            // rows of the coordinate table
  int num_vertices = 0;          // points used as triangle vertices
  int num_midpoints = 0;         // points used as edge midpoints
  int num_triangles = 0;         // rows of the topology table
  int num_edges = 0;             // distinct vertex–vertex edges
  int num_boundary_edges = 0;    // edges used by one triangle only
  int euler_characteristic = 0;  // V − E + T (1 for a disc)
  double edge_min_m = 0.0;
  double edge_mean_m = 0.0;
  double edge_max_m = 0.0;
  double edge_rms_spread = 0.0;       // standard deviation / mean of edge lengths
  double min_corner_angle_deg = 0.0;  // smallest triangle corner angle
  double max_corner_angle_deg = 0.0;  // largest triangle corner angle
  double total_area_sr = 0.0;         // sum of triangle areas, steradians

  // One line per quantity, for logs and reports.
  std::string Report() const;
};

// Statistics of a layout. Ids must be in range (validate first); otherwise
// out-of-range ids are skipped.
LayoutStats ComputeLayoutStats(const Layout& layout);

}  // namespace fastcal::mesh
