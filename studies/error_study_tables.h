// The error study's aggregations and tables (docs/error-study.md): per actuator class
// over a map, per edge length for the convergence study with its observed orders, and
// the CSV files the `fastcal error-study` command writes (columns named in
// util::CsvTable; lengths in the tables in mm with 6 decimals, angles in degrees).
#pragma once

#include "studies/error_study.h"
#include "util/csv_table.h"

#include <array>
#include <string>
#include <vector>

namespace fastcal::studies {

// "inside_far", ..., "released_some" (ActuatorClassName of every class, in order).
const std::vector<std::string>& ActuatorClassNames();
// ActuatorClassNames() and "all" at index kNumActuatorClasses.
std::string ClassOrAllName(int c);

// A length in m written in mm with 6 decimals ("{:.6f}" of 1e3 m).
std::string Mm(double m);

// ---------------------------------------------------------------------------------
// The map (RunErrorMap).

// Per class over the converged rows: every class, and all of them together.
struct MapClassTotals {
  std::array<ClassErrors, kNumActuatorClasses> by_class;
  ClassErrors all;
  int converged_rows = 0;
  std::vector<double> ratios;       // improved / initial RMS of every converged row, ascending
  std::vector<double> ratios_edge;  // edge-model / initial, ascending
  double median_ratio() const;      // ratios[n / 2]; NaN if none
  double median_ratio_edge() const;
};
MapClassTotals AggregateMapByClass(const std::vector<MapRow>& rows);

// map.csv: one row per apex (columns order .. z, 5 per class); a failed FE truth has
// the error columns empty.
util::CsvTable MapTable(const ErrorMapResult& result);
// map_classes.csv: per class (and "all") actuators per apex, RMS, max, share of the
// sum of squares.
util::CsvTable MapClassesTable(const MapClassTotals& totals);
// map_profile.csv: the non-empty bins of the edge-offset profile.
util::CsvTable MapProfileTable(const EdgeProfile& profile);
// map_actuators.csv: the rows of ActuatorErrors (apex label from `truths`, actuator ids
// from `model`), lengths in mm.
util::CsvTable MapActuatorsTable(const models::ReflectorModel& model, const std::vector<MapTruth>& truths,
                                 const std::vector<ActuatorErrorRow>& rows);

// ---------------------------------------------------------------------------------
// The convergence study: one map of a triangle's seven interior apexes per edge length.

struct ConvergenceLevel {
  double edge_nominal_m = 0, edge_mean_m = 0;
  ErrorMapResult result;
};

// Per class and "all" (index kNumActuatorClasses) over the rows of one level.
struct LevelClassTotals {
  std::vector<ClassErrors> classes = std::vector<ClassErrors>(kNumActuatorClasses + 1);
  int total_actuators = 0;  // actuators summed over the apexes
  int apexes = 0;
  // RMS within the class; its contribution to the all-actuator RMS,
  // sqrt(class sum of squares / total_actuators); the largest |difference|.
  // method: 0 initial, 1 improved, 2 edge model.
  double Rms(int c, int method) const;
  double Contribution(int c, int method) const;
  double Max(int c, int method) const;
};
LevelClassTotals AggregateLevelByClass(const ErrorMapResult& result);

// The observed order p of e ~ h^p of one class, quantity ("rms", "contribution",
// "max") and method ("initial", "improved", "edge-model"): the least-squares fit over all levels
// (FitOrder) and one per pair of neighbouring levels.
struct ObservedOrder {
  int class_index = 0;  // 0..kNumActuatorClasses (the last: all)
  std::string quantity, method;
  double order_fit = 0;
  std::vector<double> orders_pairwise;
};
// Every class (and all) x method (initial, improved, edge-model) x quantity (rms, contribution,
// max), in that nesting. h: the levels' mean edge lengths.
std::vector<ObservedOrder> ObservedOrders(const std::vector<double>& h, const std::vector<LevelClassTotals>& totals);

// convergence.csv: per level, apex and class (and "all").
util::CsvTable ConvergenceTable(const std::vector<ConvergenceLevel>& levels);
// convergence_summary.csv: per level and class over the seven apexes.
util::CsvTable ConvergenceSummaryTable(const std::vector<ConvergenceLevel>& levels, const std::vector<LevelClassTotals>& totals);
// convergence_orders.csv.
util::CsvTable ConvergenceOrdersTable(const std::vector<ObservedOrder>& orders);
// The pairwise orders as written in convergence_orders.csv: "{:.2f}" joined by ';'.
std::string PairwiseOrdersText(const std::vector<double>& orders);

// The displaced-S_G experiment of one level, per class over its apexes: standard
// improved method (interpolated), S_G at interpolated / truth directions.
struct DisplacedSgTotals {
  std::array<ClassErrors, kNumActuatorClasses> interpolated, truth;
  ClassErrors all_interpolated, all_truth;
  int apexes = 0;
};
DisplacedSgTotals AggregateDisplacedSg(const std::vector<DisplacedSgRow>& rows);
// convergence_displaced_sg.csv columns; AddDisplacedSgRows adds one level's rows.
util::CsvTable DisplacedSgTable();
void AddDisplacedSgRows(double edge_nominal_m, double edge_mean_m, const DisplacedSgTotals& totals, util::CsvTable* table);

// ---------------------------------------------------------------------------------
// The edge probe and the one-triangle study (Fig. 7).

// edge_probe.csv and edge_probe_kinks.csv (actuator ids from `model`).
util::CsvTable EdgeProbeTable(const models::ReflectorModel& model, const std::vector<EdgeProbeRow>& rows);
util::CsvTable EdgeProbeKinksTable(const models::ReflectorModel& model, const std::vector<EdgeProbeKink>& kinks);

// triangle.csv: the six nodes of the study's triangle (point ids from `point_ids`).
util::CsvTable TriangleTable(const ErrorStudyResult& result, const mesh::TriangleNodes& point_ids);
// fig7.csv: the spatial rows; temperature.csv: the temperature rows, at_knot = 1 for a
// temperature within 1e-9 degC of one of `knots_c`.
util::CsvTable Fig7Table(const std::vector<StudyRow>& spatial);
util::CsvTable TemperatureTable(const std::vector<StudyRow>& temperature, const std::vector<double>& knots_c);

}  // namespace fastcal::studies
