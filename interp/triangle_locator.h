// Locating the triangle of a layout that contains a query apex direction
// (paper §3.8 "searching the spherical triangle").
//
// Method: every direction of the cap is mapped to the gnomonic plane
// tangent at the bottom apex, g = (x, y)/(−z). Great circles map to straight
// lines, so the spherical triangles are exactly straight-edged there; a
// uniform grid of cells holds, per cell, the triangles whose (padded)
// bounding box meets it. A query computes its cell and tests only those
// candidates: O(1) per query, no linear scan.
//
// Containment test: P is inside triangle (a, b, c) (counterclockwise) iff
// P·n_ab ≥ 0, P·n_bc ≥ 0, P·n_ca ≥ 0 with n_ab = (a×b)/|a×b|; the margin
// min_k P·n_k is the sine of the angular distance to the nearest edge
// circle (positive inside). Among the candidates the triangle with the
// largest margin wins, ties going to the lowest triangle id: a point on a
// shared edge or vertex gets one valid triangle, deterministically.
//
// The rim edges are great-circle chords of the rim circle ζ = cap, so a
// thin sliver of the cap (≤ ≈ 9 cm wide at the default layout) lies outside
// every triangle; such a point is assigned to the rim triangle whose rim
// edge spans its azimuth (status kRimSliver; its area coordinates are
// slightly negative and the shape functions extrapolate by < 1 % of the
// triangle's height).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "mesh/layout.h"

namespace fastcal::interp {

enum class LocateStatus {
  kInside,            // inside (or on the boundary of) `triangle`
  kRimSliver,         // in the cap, in the rim sliver next to `triangle`
  kOutsideCap,        // zenith > cap_zenith_deg + tolerance: not calibrated
  kOutsideLayout,     // in the cap but in no triangle (partial layout, hole)
  kInvalidDirection,  // zero or non-finite direction
};

// "inside", "rim sliver", …: for messages.
const char* LocateStatusName(LocateStatus status);

struct LocateResult {
  LocateStatus status = LocateStatus::kInvalidDirection;
  mesh::TriangleId triangle = -1;  // valid for kInside and kRimSliver only
  double margin = 0.0;             // min_k P·n_k for `triangle` (sine of the angular
                                   // distance to the nearest edge circle; < 0 outside)
  double zenith_deg = 0.0;         // zenith of the query (NaN if invalid)

  // True when `triangle` can be interpolated in (kInside or kRimSliver).
  bool ok() const { return status == LocateStatus::kInside || status == LocateStatus::kRimSliver; }
};

struct TriangleLocatorOptions {
  // Grid cells per triangle (cell count ≈ this × number of triangles).
  double cells_per_triangle = 2.0;
  // A point at most this far (sine of angle) outside an edge circle counts
  // as on the edge (kInside). 1e-12 ≈ 0.3 nm on the trajectory sphere.
  double edge_tolerance = 1e-12;
  // Zenith tolerance beyond the cap rim, degrees.
  double cap_tolerance_deg = 1e-12;

  // False (and why) unless cells_per_triangle in [0.1, 100] and the
  // tolerances are finite and ≥ 0.
  bool Check(std::string* why) const;
};

class TriangleLocator {
 public:
  // Builds the grid. The layout must be valid (mesh::ValidateLayout) and lie
  // below the horizon of the gnomonic plane (every vertex at zenith < 80°);
  // only copies of its geometry are kept, not a reference. Throws
  // std::invalid_argument naming the bad option, point or triangle.
  explicit TriangleLocator(const mesh::Layout& layout, const TriangleLocatorOptions& options = TriangleLocatorOptions());

  // Locates `direction` (any length > 0). Never throws; const and without
  // internal state, so safe to call from several threads.
  LocateResult Locate(const Eigen::Vector3d& direction) const;
  // Same for an apex given by angles in degrees.
  LocateResult Locate(double azimuth_deg, double zenith_deg) const;
  // Reference implementation with the same rule over ALL triangles (linear
  // scan; for tests and debugging only). Same statuses, except that rim
  // slivers are also searched among all triangles.
  LocateResult LocateBruteForce(const Eigen::Vector3d& direction) const;

  // Containment margin of unit direction p in `triangle` (see above).
  double Margin(mesh::TriangleId triangle, const Eigen::Vector3d& p) const;

  int num_triangles() const { return static_cast<int>(normals_.size()); }
  int num_cells() const { return nx_ * ny_; }
  // Largest number of candidates in one cell.
  int max_candidates() const { return max_candidates_; }

 private:
  struct TriangleGeom {
    // Inward unit normals of edges 1–2, 2–3, 3–1 as plain xyz triples
    // (the hot loop of Locate; plain doubles stay fast in Debug builds).
    double n[3][3];
    double Dot(int k, const double* p) const { return n[k][0] * p[0] + n[k][1] * p[1] + n[k][2] * p[2]; }
    double Margin(const double* p) const {
      const double a = Dot(0, p), b = Dot(1, p), c = Dot(2, p);
      return a < b ? (a < c ? a : c) : (b < c ? b : c);
    }
  };
  struct RimEdge {
    mesh::TriangleId triangle;
    int edge;              // 0, 1, 2
    Eigen::Vector2d a, b;  // xy of the edge's vertices
  };
  // True if unit p is outside rim edge e's circle, within its azimuth span.
  bool InRimSliver(const RimEdge& e, const Eigen::Vector3d& p) const;
  LocateResult Prelude(const Eigen::Vector3d& direction, Eigen::Vector3d* p) const;

  TriangleLocatorOptions options_;
  double cap_zenith_deg_ = 40.0;
  std::vector<TriangleGeom> normals_;
  std::vector<std::vector<int>> rim_edges_of_triangle_;  // indices in rim_edges_
  std::vector<RimEdge> rim_edges_;
  // Grid over [x0, x0 + nx·cell] × [y0, y0 + ny·cell] in the gnomonic plane.
  double x0_ = 0.0, y0_ = 0.0, cell_ = 1.0;
  int nx_ = 1, ny_ = 1;
  std::vector<int> cell_start_;                   // CSR: candidates of cell c are
  std::vector<mesh::TriangleId> cell_triangles_;  // [start[c], start[c+1])
  int max_candidates_ = 0;
};

}  // namespace fastcal::interp
