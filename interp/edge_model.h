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
//
// Two refinements, also fitted once (docs/interpolation.md "Local gaps" and "Released
// nodes: the two branches"): the local gaps (the jump of the model's residual across the
// edge at each paraboloid near it, from a one-sided local fit, added to the step) and the
// released-node branches (ReleasedBranches below, a correction of the query where an
// actuator's held / tracking status changes within a triangle).
#pragma once

#include "geometry/paraboloid.h"
#include "mesh/layout.h"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fastcal::interp {

struct EdgeModelOptions {
  // Points with |angle to the node - theta_rim| below this many mean edges enter the fit
  // (1.0 with the coupling: on the full default database 0.0463 mm RMS against 0.0512 at
  // 2.0, docs/error-study.md; the band is narrower because the coupling now models what
  // the wider band's quadratic had to average over).
  double fit_halfwidth_edges = 1.0;
  double sector_arc_edges = 3.0;     // arc length of one sector along C_a, in mean edges
  int min_sector_points = 14;        // a sector is used with at least this many points ...
  int min_side_points = 4;           // ... of which at least this many on each side of the edge
  double max_abs_kappa = 2.0;        // |k_a - 1| larger than this is taken as a failed fit (kappa = 0, s = 0)
  // The local gap refinement: at every paraboloid within the query's step band of an
  // actuator's edge, the jump across the edge of the model's residual R = S_C - kappa S_G
  // - H s (its own value minus a local fit of the other side's R within this many mean
  // edges) is added to its step (0: off; off by default since the coupling: with it the
  // gaps' one-sided extrapolations add more error than they remove, docs/error-study.md).
  double gap_radius_edges = 0.0;
  int gap_min_points = 3;             // fewer other-side points: no gap; else a plane ...
  int gap_quadratic_min_points = 10;  // ... or a quadratic from this many on
  double gap_max_m = 0.02;            // a larger |gap| is taken as a failed extrapolation (dropped)
  // The released-node branches (ReleasedBranches below): an entry's other branch is
  // fitted from the entries of that branch within this many mean edges (0: off).
  double released_radius_edges = 2.0;
  int released_min_points = 3;  // fewer such entries: no gap (d = 0); a quadratic from 10 on, else a plane
  // How the query's correction chooses the branch (ReleasedBranches; docs/error-study.md):
  // 0: C = f(sum v d) - sum v f(d), the hats v throughout; 1: the same with the six-node
  // weights w (an experiment: C = 0 is then not guaranteed where the gaps agree);
  // 2: the hats choose, the six-node weights carry: C = sigma sum w d - sum w f(d) with
  // sigma = clamp(1/2 + sign sum v d / (2 released_switch_width sum v |d|), 0, 1) (where
  // sum v |d| = 0: 1 if no gap of the six is on the held side, else 0).
  int released_choice = 2;
  double released_switch_width = 0.05;  // choice 2: in [0, 1] (0: a hard switch, a jump inside the triangle)
  // The coupling through the net (docs/interpolation.md "Coupling through the net"):
  // where the edge passes a neighbour b of actuator a, b's target kinks and steps and a's
  // stroke responds through the cables. Each actuator a gets a ratio r_ab per neighbour b
  // (base nodes within this many median nearest-node distances; 0: off), fitted with its
  // gain and steps, and the query adds r_ab times b's edge jump J_b (below) where b's
  // membership changes within the triangle.
  double coupling_radius_spacings = 1.5;
  double max_abs_coupling = 1.0;  // an actuator whose fitted |r_ab| exceeds this keeps its fit without coupling
  // Base nodes closer than this many mean edges of the layout are not coupled: their
  // edges are not resolved by the layout (the coupling column is then nearly the
  // actuator's own kink and step, and the fit trades one for the other).
  double coupling_min_separation_edges = 0.5;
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
  int gaps = 0;                                      // local gaps added to the steps (gap_radius_edges)
  double gap_abs_median_m = 0, gap_abs_max_m = 0;
  // The released-node branches: (triangle, actuator) records, branch gaps wanted,
  // fitted, and fitted but of the wrong sign (set to 0), and their time (part of time_s).
  int released_records = 0, released_wanted = 0, released_fitted = 0, released_zeroed = 0;
  double released_time_s = 0;
  // The coupling: actuators fitted with it, falling back without it (a ratio above
  // max_abs_coupling or a rank-deficient fit), the ratios kept, their |r| median and
  // largest, the per-triangle source lists' total length, and the coupling pass's time.
  int coupled_actuators = 0, coupling_fallbacks = 0, couplings = 0;
  double coupling_abs_median = 0, coupling_abs_max = 0;
  long long coupling_sources = 0;
  double coupling_radius_deg = 0, coupling_min_separation_deg = 0;  // the neighbours' annulus (base-node angles)
  double coupling_time_s = 0;
  double time_s = 0;
  std::string BriefReport() const;
};

// The fitted model, in the form the query uses.
struct EdgeModel {
  std::vector<double> kappa;  // [A] k_a - 1
  // [P][A] the step s_a at each standard paraboloid, zero beyond 2 band half-widths of
  // the edge (where the query never reads it).
  std::vector<float> step_m;
  // [P][A] the local gaps (gap_radius_edges; empty if off), apart from step_m so that the
  // released branches' fit sees the model's own residual; the interpolator adds them to
  // step_m after that fit and frees them.
  std::vector<float> gap_m;
  // cos of the angle of the node to the axis bounding the query's step band:
  // |angle - theta_rim| <= band half-width <=> band_cos_low <= cos <= band_cos_high.
  double band_cos_low = 0, band_cos_high = 0;
  // The coupling (EdgeModelOptions::coupling_radius_spacings; all empty if off). The jump
  // of actuator b's stroke where its membership changes, in the step form the query
  // uses: J_b(P_i) = (1 + kappa_b) g_b(P_i) + s_b(P_i), g_b the geometric stroke S_G,b
  // continued across the rim (-(rho(c) - R) on both sides) and s_b the pass-one step
  // (sectors and local gaps); [P][A], zero where |angle - theta_rim| exceeds the band.
  std::vector<float> jump_m;
  // Per source b: the actuators a that respond to b's jump and their ratios r_ab,
  // [coupling_begin[b], coupling_begin[b + 1]) of coupled / coupling ([A + 1], [C]).
  std::vector<int> coupling_begin, coupled;
  std::vector<double> coupling;
  // Per triangle: the sources b with couplings whose edge can pass the triangle (every
  // node within the band), [tri_source_begin[t], tri_source_begin[t + 1]) of tri_source.
  std::vector<int> tri_source_begin, tri_source;
  size_t coupling_bytes() const {
    return jump_m.size() * sizeof(float) + (coupling_begin.size() + coupled.size() + tri_source_begin.size() + tri_source.size()) * sizeof(int) +
           coupling.size() * sizeof(double);
  }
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

// The released-node branches of the edge-model method (docs/interpolation.md "Released
// nodes"). Where a node is held at a limit (the minimum down-cable tension) in some of a
// triangle's entries and tracks in others, its stroke is, physically, one of two smooth
// branches: the tracking stroke tr or the limit-held one li, S = li + f(d) with the gap
// d = tr - li and f(x) = max(x, 0) (sign +1: the held stroke is the larger one where it
// holds) or min(x, 0) (sign -1). Each entry knows one branch (its stored S_C); the gap
// d_k at each node of such a triangle is the other branch fitted at open from the entries
// of that branch within released_radius_edges (a local quadratic or plane of the edge
// model's smooth residual S_C - kappa_a S_G - H_a s_a), set to 0 where it has the wrong
// sign for the entry's own branch (or too few points). The query adds, per knot,
//   C(P) = f(sum_k v_k(P) d_k) - sum_k v_k(P) f(d_k)
// with v_k the piecewise-linear hat weights of the triangle's four sub-triangles (>= 0):
// C = 0 at every node (v = e_k), C = 0 wherever the gaps of the nodes that count share a
// sign (f is linear there: a triangle whose six entries agree is untouched), C is
// continuous inside the triangle and across its edges (on an edge only the edge's three
// nodes count, and a record's gaps are per entry; an edge between a triangle with records
// and one without has gaps 0 on all its nodes). Linear in T between the two knots.
struct ReleasedBranches {
  std::vector<int> tri_begin;  // [triangles + 1]: the records of triangle t are [tri_begin[t], tri_begin[t + 1]); empty if off
  std::vector<int> actuator;   // [R]
  std::vector<double> sign;    // [R] +1: S = max(tr, li), -1: min
  std::vector<double> gap_m;   // [R][T][6] d_k = tr - li at the triangle's nodes (0: none fitted)
  int wanted = 0, fitted = 0, zeroed = 0;
  double time_s = 0;
  int records() const { return static_cast<int>(actuator.size()); }
  size_t bytes() const {
    return tri_begin.size() * sizeof(int) + actuator.size() * sizeof(int) + sign.size() * sizeof(double) + gap_m.size() * sizeof(double);
  }
};

struct ReleasedBranchesInput {
  const mesh::Layout* layout = nullptr;
  int num_temperatures = 0, num_points = 0, num_actuators = 0;
  std::function<double(int t, int p, int a)> sc;                  // S_C of entry (t, p) at actuator a
  std::function<bool(int t, int p)> converged;                    // entry (t, p) converged
  std::function<const std::vector<int>&(int t, int p)> released;  // released actuators of entry (t, p), ascending
  const EdgeModel* edge = nullptr;                                // kappa and steps (the smooth residual)
  const double* sg = nullptr;                                     // S_G(P_i) [P][A]
  const std::uint8_t* inside = nullptr;                           // H_a(P_i) [P][A]
};

// Empty (tri_begin empty) if options.released_radius_edges is 0. Throws
// std::invalid_argument for bad options or incomplete input.
ReleasedBranches FitReleasedBranches(const ReleasedBranchesInput& in, const EdgeModelOptions& options, int threads = 1);

// The piecewise-linear hat weights v (>= 0 inside the triangle, sum 1) of the six nodes
// (order of Weights6: vertices, midpoints 1-2, 2-3, 3-1) on the four sub-triangles at
// area coordinates L, and, if dv is not null, their rates for dL.
void PiecewiseLinearWeights(const Eigen::Vector3d& L, const Eigen::Vector3d& dL, std::array<double, 6>* v, std::array<double, 6>* dv);

// C(P) and, if dc is not null, its rate dC for one record's six gaps d (class comment of
// ReleasedBranches and EdgeModelOptions::released_choice): v the hats and w the six-node
// weights at P, dv / dw their rates (read only if dc is not null).
double ReleasedCorrection(const double* d, double sign, const std::array<double, 6>& v, const std::array<double, 6>& w,
                          const std::array<double, 6>* dv, const std::array<double, 6>* dw, int choice, double switch_width, double* dc);

// Fits the model on `threads` worker threads (>= 1; joined before returning). Throws
// std::invalid_argument for bad options or input.
EdgeModel FitEdgeModel(const EdgeModelInput& in, const EdgeModelOptions& options = {}, int threads = 1);

}  // namespace fastcal::interp
