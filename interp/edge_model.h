// The aperture-edge model of the edge-model query method (docs/interpolation.md
// "The edge-model method"): per actuator, a model of how its stroke responds to the
// geometric target where the aperture edge passes its node, estimated ONCE from the
// database's own stored strokes (at open time; nothing is added to the file).
//
// The database's calibrations decide each node's aperture membership H_a(P) from its
// base direction (calib::TargetSurface), so the FE stroke S_a(P) has, on the curve
// C_a = {P : angle(P, node_a) = theta_rim}, a step (the paraboloid evaluated along the
// node's displaced direction) and a kink k_a times that of S_G (docs/error-study.md
// section 3). The model of actuator a is
//   G_a(P) = k_a S_G,a(P) + H_a(P) s_a(P),
// with a gain k_a = 1 + kappa_a (one per actuator) and a step s_a(P) that varies along
// C_a (piecewise linear in the azimuth of P about the node). Both are fitted by least
// squares to the stored S_C = S - S0 - S_G of the standard paraboloids within
// fit_halfwidth_edges mean edges of C_a, at one temperature (the knot nearest the middle
// of the range), with a local quadratic for the smooth rest in each sector of C_a:
//   S_C,a(P_i) = q_sector(u_i, v_i) + s_sector H_a(P_i) + kappa_a H_a(P_i) S_G,a(P_i),
// u_i the angle of the node to P_i minus theta_rim, v_i the arc along C_a; kappa_a is
// shared by the sectors (eliminated sector by sector: the fit is a ratio of projected
// inner products). Entries that are not converged or where the actuator is released
// are left out. An actuator with too few points on either side of its edge keeps
// kappa = 0 and s = 0 (the improved method's model).
#pragma once

#include "geometry/paraboloid.h"
#include "mesh/layout.h"

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fastcal::interp {

struct EdgeModelOptions {
  double fit_halfwidth_edges = 2.0;  // points with |angle to the node - theta_rim| below this many mean edges enter the fit
  double sector_arc_edges = 3.0;     // arc length of one sector along C_a, in mean edges
  int min_sector_points = 14;        // a sector is used with at least this many points ...
  int min_side_points = 4;           // ... of which at least this many on each side of the edge
  double max_abs_kappa = 2.0;        // |k_a - 1| larger than this is taken as a failed fit (kappa = 0, s = 0)
  // False (and why, naming the field) unless every field is finite and in range.
  bool Check(std::string* why = nullptr) const;
};

struct EdgeModelSummary {
  int actuators = 0;
  int fitted = 0;    // actuators with a gain and steps
  int rejected = 0;  // fits with |kappa| > max_abs_kappa (kept at the improved model)
  int t_index = 0;   // the temperature the model was fitted at
  double kappa_min = 0, kappa_median = 0, kappa_max = 0;
  double step_abs_median_m = 0, step_abs_max_m = 0;  // over the fitted sectors
  double band_halfwidth_deg = 0;                     // of the query's step band (the layout's longest edge, padded)
  double time_s = 0;
  std::string BriefReport() const;
};

// The fitted model, in the form the query uses.
struct EdgeModel {
  std::vector<double> kappa;  // [A] k_a - 1
  // [P][A] the step s_a at each standard paraboloid, zero beyond 2 band half-widths of
  // the edge (where the query never reads it).
  std::vector<float> step_m;
  // cos of the angle of the node to the axis bounding the query's step band:
  // |angle - theta_rim| <= band half-width <=> band_cos_low <= cos <= band_cos_high.
  double band_cos_low = 0, band_cos_high = 0;
  EdgeModelSummary summary;
};

// Everything the fit needs from an interpolator, without copying its tables:
// sc(t, p) the S_C row of entry (t, p) ([A] m), excluded(t, p, a) true where the entry
// does not count for actuator a (not converged, or a released there).
struct EdgeModelInput {
  const mesh::Layout* layout = nullptr;
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>* node_dirs = nullptr;  // unit base-node directions [A]
  geometry::ParaboloidParams paraboloid;
  const double* sg = nullptr;            // S_G(P_i) [P][A], as the interpolator's (the same evaluation)
  const std::uint8_t* inside = nullptr;  // H_a(P_i) [P][A] (1: in the aperture)
  int num_points = 0, num_actuators = 0, t_index = 0;
  std::function<const double*(int p)> sc;      // S_C of (t_index, p), [A]
  std::function<bool(int p, int a)> excluded;  // at t_index
};

// Fits the model on `threads` worker threads (>= 1; joined before returning). Throws
// std::invalid_argument for bad options or input.
EdgeModel FitEdgeModel(const EdgeModelInput& in, const EdgeModelOptions& options = {}, int threads = 1);

}  // namespace fastcal::interp
