// Subcommand of the interpolation error study (paper Fig. 7, docs/error-study.md): error-study.
#pragma once

#include "interp/edge_model.h"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdint>
#include <string>

namespace fastcal::app {

struct ErrorStudyArgs {
  std::string db, work_dir, out_dir = "error-study", model, between = "auto";
  std::string python = "/usr/bin/python3", plot_script;  // plot_script default: the installed scripts/plot_error_study.py
  int triangle = -1, temperature_apexes = 3, threads = 0, small_rings = 1;
  double azimuth_deg = NAN, zenith_deg = NAN, temperature_c = 10, small_edge_m = 12.4;
  std::string small_temperatures = "5,10,15";
  bool no_plot = false;
  // --map
  bool map = false;
  std::string map_apexes = "centroids";
  int map_count = 300, map_max_apexes = 0;
  std::uint64_t map_seed = 1;
  std::string map_triangles;  // comma list: only these triangles' centroids
  std::string map_truths_out, map_truths_in;  // the FE truths of the map (studies/map_truths.h)
  bool map_actuators = false;                 // also map_actuators.csv (per apex and actuator near the edge)
  double near_edge_deg = 2.0;
  // The edge-model method's fit (interp::EdgeModelOptions; experiments of docs/error-study.md).
  double edge_fit_halfwidth_edges = interp::EdgeModelOptions{}.fit_halfwidth_edges;
  double edge_sector_arc_edges = interp::EdgeModelOptions{}.sector_arc_edges;
  double edge_released_radius_edges = interp::EdgeModelOptions{}.released_radius_edges;
  int edge_released_choice = interp::EdgeModelOptions{}.released_choice;
  double edge_released_switch_width = interp::EdgeModelOptions{}.released_switch_width;
  double edge_gap_radius_edges = interp::EdgeModelOptions{}.gap_radius_edges;
  int edge_gap_quadratic_min_points = interp::EdgeModelOptions{}.gap_quadratic_min_points;
  double edge_coupling_radius_spacings = interp::EdgeModelOptions{}.coupling_radius_spacings;
  double edge_max_abs_coupling = interp::EdgeModelOptions{}.max_abs_coupling;
  double edge_coupling_min_separation_edges = interp::EdgeModelOptions{}.coupling_min_separation_edges;
  // --convergence
  bool convergence = false;
  std::string convergence_edges = "24.8,12.4,6.2,3.1";
  int convergence_triangle = 4;
  int convergence_rings = 0;       // 0: the triangle alone (six paraboloids); N: the whole N-ring SmallLayout around it
  double shape_tolerance_m = 0;    // 0: the calibration's default
  bool continuous_target = false;  // experiment: aperture membership from the current direction
  bool displaced_sg = false;       // experiment: S_G at the nodes' displaced directions
  // --edge-probe
  bool edge_probe = false;
  int edge_probes = 8;
  std::string edge_epsilons = "0.001,0.0001";
  std::string edge_actuators;  // comma list of actuator indices (default: spread around the edge)
};

void AddErrorStudyOptions(CLI::App* cmd, ErrorStudyArgs* a);
void RunErrorStudyCommand(const ErrorStudyArgs& a);

}  // namespace fastcal::app
