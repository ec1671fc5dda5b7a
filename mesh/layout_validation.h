// Validation of a layout given as a coordinate table and a topology table
// (generated here or read from a user's files by a higher layer).
#pragma once

#include <string>
#include <vector>

#include "mesh/layout.h"

namespace fastcal::mesh {

struct LayoutValidationOptions {
  // The triangles must cover the whole cap {ζ ≤ layout.cap_zenith_deg}: one
  // boundary loop, all boundary vertices on the rim, area balance. Set false
  // for partial layouts (e.g. SmallLayout).
  bool require_cap_coverage = true;
  // |‖direction‖ − 1| and the angle between `direction` and the direction of
  // (azimuth_deg, zenith_deg) of each point, radians (1e-9 rad = 0.3 µm).
  double direction_tolerance_rad = 1e-9;
  // Largest angle between a midpoint and the arc midpoint of its edge,
  // radians. The six-node interpolation reproduces nodal values only to
  // about this over the edge's angle, hence the tight default.
  double midpoint_tolerance_rad = 1e-9;
  // Two points closer than this (radians) are duplicates (1e-6 rad = 0.3 mm).
  double duplicate_separation_rad = 1e-6;
  // Smallest allowed corner angle of a triangle, degrees (degeneracy).
  double min_corner_angle_deg = 5.0;
  // Boundary vertices must lie within this of the rim zenith, degrees; no
  // point may lie farther than this outside the cap.
  double rim_tolerance_deg = 1e-9;
  // |Σ triangle areas + Σ rim slivers − cap area| / cap area, and
  // |Σ corner angles − 360°| at interior vertices relative to 360°.
  double area_relative_tolerance = 1e-9;
  // At most this many messages are kept (all errors are still counted).
  int max_messages = 50;

  // False (and why) unless all tolerances are finite and > 0 and
  // max_messages >= 1.
  bool Check(std::string* why) const;
};

struct LayoutValidationSummary {
  bool ok = false;                    // no error found
  int num_errors = 0;                 // errors found (≥ messages.size())
  std::vector<std::string> messages;  // first errors, each naming the
                                      // triangle / point id and the value
  double area_sr = 0.0;               // Σ triangle areas
  double rim_sliver_area_sr = 0.0;    // Σ rim slivers (coverage check only)
  double cap_area_sr = 0.0;           // 2π(1 − cos ζ_cap)

  // "valid layout" or the count and the messages, one per line.
  std::string BriefReport() const;
};

// Checks, in order (later checks are skipped when ids are broken):
//  layout: trajectory_radius_m > 0, cap_zenith_deg in (0, 90);
//  points: finite unit directions agreeing with their angles; no duplicates;
//  ids: every triangle id in [0, points), every point used, a point is
//    either a vertex or a midpoint, a triangle's vertices are distinct;
//  geometry: triangles counterclockwise seen from outside and not degenerate
//    (corner angles ≥ min_corner_angle_deg); every midpoint at the arc
//    midpoint of its edge;
//  topology: an edge is used by at most two triangles, in opposite
//    directions, with the same midpoint id; V − E + T = 1 (a disc);
//  coverage (require_cap_coverage): one boundary loop, its vertices on the
//    rim, no point outside the cap, corner angles summing to 360° around
//    every interior vertex, Σ areas + Σ rim slivers = cap area.
// Throws std::invalid_argument if options.Check fails; layout errors are
// reported in the summary, never thrown.
LayoutValidationSummary ValidateLayout(const Layout& layout, const LayoutValidationOptions& options = LayoutValidationOptions());

}  // namespace fastcal::mesh
