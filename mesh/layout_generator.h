// Generators of layouts of standard paraboloids.
//
// GenerateCapLayout meshes the calibrated cap {ζ ≤ cap_zenith_deg} of the
// trajectory sphere (paper Fig. 5) with six-node spherical triangles of
// nearly equal arc edges:
//   1. the bottom apex (ζ = 0, point 0), B rim vertices evenly spaced on the
//      rim circle ζ = cap_zenith_deg EXACTLY, and V − 1 − B interior
//      vertices on concentric rings (counts ∝ sin ζ);
//   2. rings stitched into a triangulated disc (shortest-diagonal rule);
//   3. relaxation (DistMesh style): repulsive-only springs of rest length
//      1.2 × the ideal equilateral edge move the interior vertices (apex and
//      rim fixed), alternating with spherical Delaunay edge flips;
//   4. every edge gets its arc midpoint (v_a + v_b)/|v_a + v_b| as a point.
// A triangulated disc has T = 2V − 2 − B triangles, E = 3V − 3 − B edges and
// V + E = 4V − 3 − B six-node points; the paper's 4101 points and 2004
// triangles are V = 1049, B = 92 (E = 3052), the default.
// Ids: vertices first (apex 0, interior ring by ring, rim last), then
// midpoints in order of first use. Triangles are counterclockwise seen from
// outside the sphere.
//
// The rim edges are great-circle chords of the rim small circle, so the
// triangles leave thin slivers of the cap uncovered (sagitta ≈ 9 cm at the
// default size, ≈ 5e-4 of the cap area); interp::TriangleLocator assigns a
// sliver point to its rim triangle (see docs/interpolation.md).
#pragma once

#include <string>
#include <vector>

#include "mesh/layout.h"
#include "mesh/layout_validation.h"

namespace fastcal::mesh {

struct CapLayoutOptions {
  // Radius of the trajectory sphere in metres (converts arcs to metres).
  double trajectory_radius_m = 300.4;
  // Rim of the cap, degrees of zenith angle (field angle = 2 × this).
  double cap_zenith_deg = 40.0;
  // Number of triangle vertices (apex + interior + rim). Default 1049: with
  // 92 rim vertices this is the paper's 2004 triangles / 4101 points. Set
  // to 0 to derive it from edge_length_m.
  int num_vertices = 1049;
  // Number of vertices on the rim. Default 92 (see num_vertices); 0 derives
  // it from edge_length_m.
  int num_rim_vertices = 92;
  // Target vertex-to-vertex edge length in metres on the trajectory sphere,
  // used only for the counts set to 0. At R = 300.4 m the paper's counts
  // correspond to a mean edge of ≈ 12.4 m, not the "near 11 m" of the text
  // (11 m edges would give ≈ 2500 triangles).
  double edge_length_m = 12.4;
  // Relaxation sweeps (Delaunay flip passes every 10 sweeps); 0 keeps the
  // stitched rings as they are.
  int relaxation_iterations = 800;

  // False (and why) if a value is out of range: radius > 0, 0 < cap < 90,
  // edge in (0, cap arc / 2] when used, rim ≥ 6, vertices ≥ rim + 4,
  // counts ≤ 10^6,
  // 0 ≤ relaxation_iterations ≤ 100000.
  bool Check(std::string* why) const;
};

struct CapLayoutSummary {
  int num_vertices = 0;                 // V used (after deriving counts)
  int num_rim_vertices = 0;             // B used
  std::vector<int> ring_counts;         // initial rings: apex, interior…, rim
  int relaxation_iterations = 0;        // sweeps done
  int num_flips = 0;                    // Delaunay edge flips done
  double last_relaxation_move_m = 0.0;  // largest vertex move, last sweep
  LayoutStats stats;                    // of the generated layout
  LayoutValidationSummary validation;   // ValidateLayout of the result (ok)

  std::string BriefReport() const;
};

// Meshes the cap and validates the result (mesh::ValidateLayout). Throws
// std::invalid_argument (naming the bad value) if options.Check fails, and
// std::runtime_error with the validation report if the counts cannot be
// meshed validly (e.g. 20 vertices with a rim of 6). `summary` may be null.
Layout GenerateCapLayout(const CapLayoutOptions& options = CapLayoutOptions(), CapLayoutSummary* summary = nullptr);

// A small layout for tests: a hexagonal patch of 6·n_rings² near-equilateral
// six-node triangles (1 + 3 n (n+1) vertices) centred on the apex
// (center_azimuth_deg, center_zenith_deg), edge ≈ edge_length_m on a sphere
// of radius trajectory_radius_m (lattice mapped by gnomonic projection from
// the tangent plane at the centre). Point 0 is the centre, then the
// vertices ring by ring, then the midpoints. It does not cover the cap: validate it
// with require_cap_coverage = false. Throws std::invalid_argument for
// n_rings < 1, a non-positive or too large edge (patch wider than 60°), or
// non-finite angles.
Layout SmallLayout(double center_azimuth_deg, double center_zenith_deg, double edge_length_m, int n_rings,
                   double trajectory_radius_m = 300.4);

// The part of `layout` made of the given triangles (in that order; no repeats): the
// points they use, renumbered in order of first use (the triangles' rows read
// left to right), the same radius and cap. E.g. one triangle of SmallLayout as a
// six-point layout for the error study's convergence patches. Throws
// std::out_of_range naming a triangle id that is not in the layout, and
// std::invalid_argument for an empty or repeating list.
Layout SubLayout(const Layout& layout, const std::vector<TriangleId>& triangles);

// Adds the arc-midpoint points and fills ids 3..5 of every triangle whose
// vertex ids 0..2 are set (ids 3..5 are overwritten). Appends the midpoints
// after the existing points; a shared edge gets one midpoint.
void AddEdgeMidpoints(Layout* layout);

}  // namespace fastcal::mesh
