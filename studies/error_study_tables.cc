#include "studies/error_study_tables.h"

#include "models/csv.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace fastcal::studies {

using util::CsvTable;

namespace {

std::string Exact(double x) { return models::ExactDouble(x); }

// The error-against-truth cells of one apex (StrokeErrors), in map.csv, fig7.csv and
// temperature.csv alike.
const std::vector<std::string> kErrorColumns = {"rms_initial_mm",
                                                "rms_improved_mm",
                                                "rms_aperture_initial_mm",
                                                "rms_aperture_improved_mm",
                                                "ratio",
                                                "max_initial_mm",
                                                "max_improved_mm",
                                                "rms_edge_mm",
                                                "rms_aperture_edge_mm",
                                                "ratio_edge",
                                                "max_edge_mm"};

void SetErrors(const StrokeErrors& e, CsvTable* t) {
  t->Set("rms_initial_mm", Mm(e.rms_initial_m))
      .Set("rms_improved_mm", Mm(e.rms_improved_m))
      .Set("rms_aperture_initial_mm", Mm(e.rms_aperture_initial_m))
      .Set("rms_aperture_improved_mm", Mm(e.rms_aperture_improved_m))
      .Set("ratio", fmt::format("{:.6f}", e.ratio()))
      .Set("max_initial_mm", Mm(e.max_initial_m))
      .Set("max_improved_mm", Mm(e.max_improved_m))
      .Set("rms_edge_mm", Mm(e.rms_edge_m))
      .Set("rms_aperture_edge_mm", Mm(e.rms_aperture_edge_m))
      .Set("ratio_edge", fmt::format("{:.6f}", e.ratio_edge()))
      .Set("max_edge_mm", Mm(e.max_edge_m));
}

void SetStudyErrors(const StudyRow& r, CsvTable* t) {
  const auto& e = r.errors;
  SetErrors(e, t);
  t->Set("actuators", e.actuators).Set("aperture_actuators", e.aperture_actuators).Set("truth_released", r.truth_released);
}

std::vector<std::string> Concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// The columns of the error-against-truth part of fig7.csv and temperature.csv.
const std::vector<std::string> kStudyErrorColumns = Concat(kErrorColumns, {"actuators", "aperture_actuators", "truth_released"});

}  // namespace

const std::vector<std::string>& ActuatorClassNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (int c = 0; c < kNumActuatorClasses; ++c) v.push_back(ActuatorClassName(static_cast<ActuatorClass>(c)));
    return v;
  }();
  return names;
}

std::string ClassOrAllName(int c) { return c < kNumActuatorClasses ? ActuatorClassNames()[static_cast<size_t>(c)] : std::string("all"); }

std::string Mm(double m) { return fmt::format("{:.6f}", 1e3 * m); }

// ---------------------------------------------------------------------------------

double MapClassTotals::median_ratio() const { return ratios.empty() ? NAN : ratios[ratios.size() / 2]; }
double MapClassTotals::median_ratio_edge() const { return ratios_edge.empty() ? NAN : ratios_edge[ratios_edge.size() / 2]; }

MapClassTotals AggregateMapByClass(const std::vector<MapRow>& rows) {
  MapClassTotals t;
  for (const auto& r : rows) {
    if (!r.converged) continue;
    for (int c = 0; c < kNumActuatorClasses; ++c) {
      t.by_class[c].Merge(r.detail.by_class[c]);
      t.all.Merge(r.detail.by_class[c]);
    }
    t.ratios.push_back(r.detail.errors.ratio());
    t.ratios_edge.push_back(r.detail.errors.ratio_edge());
    ++t.converged_rows;
  }
  std::sort(t.ratios.begin(), t.ratios.end());
  std::sort(t.ratios_edge.begin(), t.ratios_edge.end());
  return t;
}

CsvTable MapTable(const ErrorMapResult& res) {
  std::vector<std::string> cols = {"order",     "chain",      "label",      "azimuth_deg",      "zenith_deg",    "triangle",
                                   "converged", "cold_start", "rim_sliver", "entries_released", "truth_released"};
  cols = Concat(cols, kErrorColumns);
  for (const auto& c : ActuatorClassNames())
    for (const char* q :
         {"n_{}", "rms_initial_{}_mm", "rms_improved_{}_mm", "max_initial_{}_mm", "max_improved_{}_mm", "rms_edge_{}_mm", "max_edge_{}_mm"})
      cols.push_back(fmt::format(q, c));
  cols = Concat(cols, {"worst_initial_actuator", "worst_initial_class", "worst_initial_offset_deg", "worst_initial_node_zenith_deg",
                       "worst_improved_actuator", "worst_improved_class", "worst_improved_offset_deg", "worst_improved_node_zenith_deg",
                       "worst_edge_actuator", "worst_edge_class", "worst_edge_offset_deg", "worst_edge_node_zenith_deg", "truth_time_s",
                       "x", "y", "z"});
  CsvTable t(cols);
  for (const auto& r : res.rows) {
    const auto& d = r.detail;
    const auto& e = d.errors;
    t.NewRow()
        .Set("order", r.index)
        .Set("chain", r.chain)
        .Set("label", r.apex.label)
        .Set("azimuth_deg", Exact(r.apex.azimuth_deg))
        .Set("zenith_deg", Exact(r.apex.zenith_deg))
        .Set("triangle", d.triangle)
        .Set("converged", r.converged ? 1 : 0)
        .Set("cold_start", r.cold_start ? 1 : 0)
        .Set("rim_sliver", d.rim_sliver ? 1 : 0)
        .Set("entries_released", d.entries_released ? 1 : 0)
        .Set("truth_released", r.truth_released)
        .Set("x", Exact(r.apex.axis.x()))
        .Set("y", Exact(r.apex.axis.y()))
        .Set("z", Exact(r.apex.axis.z()));
    if (!r.converged) {
      t.Set("truth_time_s", fmt::format("{}", r.truth_time_s));
      continue;
    }
    SetErrors(e, &t);
    for (int c = 0; c < kNumActuatorClasses; ++c) {
      const auto& ce = d.by_class[c];
      const std::string& n = ActuatorClassNames()[static_cast<size_t>(c)];
      t.Set("n_" + n, ce.count)
          .Set("rms_initial_" + n + "_mm", Mm(ce.rms_initial_m()))
          .Set("rms_improved_" + n + "_mm", Mm(ce.rms_improved_m()))
          .Set("max_initial_" + n + "_mm", Mm(ce.max_initial_m))
          .Set("max_improved_" + n + "_mm", Mm(ce.max_improved_m))
          .Set("rms_edge_" + n + "_mm", Mm(ce.rms_edge_m()))
          .Set("max_edge_" + n + "_mm", Mm(ce.max_edge_m));
    }
    t.Set("worst_initial_actuator", d.worst_initial)
        .Set("worst_initial_class", ActuatorClassName(d.worst_initial_class))
        .Set("worst_initial_offset_deg", fmt::format("{:.4f}", d.worst_initial_offset_deg))
        .Set("worst_initial_node_zenith_deg", fmt::format("{:.4f}", d.worst_initial_node_zenith_deg))
        .Set("worst_improved_actuator", d.worst_improved)
        .Set("worst_improved_class", ActuatorClassName(d.worst_improved_class))
        .Set("worst_improved_offset_deg", fmt::format("{:.4f}", d.worst_improved_offset_deg))
        .Set("worst_improved_node_zenith_deg", fmt::format("{:.4f}", d.worst_improved_node_zenith_deg))
        .Set("worst_edge_actuator", d.worst_edge)
        .Set("worst_edge_class", ActuatorClassName(d.worst_edge_class))
        .Set("worst_edge_offset_deg", fmt::format("{:.4f}", d.worst_edge_offset_deg))
        .Set("worst_edge_node_zenith_deg", fmt::format("{:.4f}", d.worst_edge_node_zenith_deg))
        .Set("truth_time_s", fmt::format("{:.4f}", r.truth_time_s));
  }
  return t;
}

CsvTable MapClassesTable(const MapClassTotals& totals) {
  CsvTable t({"class", "actuators_per_apex", "rms_initial_mm", "rms_improved_mm", "max_initial_mm", "max_improved_mm",
              "share_sumsq_initial", "share_sumsq_improved", "rms_edge_mm", "max_edge_mm", "share_sumsq_edge"});
  const int n = totals.converged_rows;
  const ClassErrors& all = totals.all;
  for (int c = 0; c <= kNumActuatorClasses; ++c) {
    const bool is_all = c == kNumActuatorClasses;
    const ClassErrors& g = is_all ? all : totals.by_class[c];
    t.NewRow()
        .Set("class", ClassOrAllName(c))
        .Set("actuators_per_apex", fmt::format("{:.3f}", n > 0 ? double(g.count) / n : 0.0))
        .Set("rms_initial_mm", Mm(g.rms_initial_m()))
        .Set("rms_improved_mm", Mm(g.rms_improved_m()))
        .Set("max_initial_mm", Mm(g.max_initial_m))
        .Set("max_improved_mm", Mm(g.max_improved_m))
        .Set("rms_edge_mm", Mm(g.rms_edge_m()))
        .Set("max_edge_mm", Mm(g.max_edge_m));
    if (is_all) {
      t.Set("share_sumsq_initial", "1").Set("share_sumsq_improved", "1").Set("share_sumsq_edge", "1");
    } else {
      t.Set("share_sumsq_edge", fmt::format("{:.6f}", all.sumsq_edge_m2 > 0 ? g.sumsq_edge_m2 / all.sumsq_edge_m2 : 0.0));
      t.Set("share_sumsq_initial", fmt::format("{:.6f}", all.sumsq_initial_m2 > 0 ? g.sumsq_initial_m2 / all.sumsq_initial_m2 : 0.0))
          .Set("share_sumsq_improved",
               fmt::format("{:.6f}", all.sumsq_improved_m2 > 0 ? g.sumsq_improved_m2 / all.sumsq_improved_m2 : 0.0));
    }
  }
  return t;
}

CsvTable MapProfileTable(const EdgeProfile& p) {
  CsvTable t({"offset_lo_deg", "offset_hi_deg", "offset_deg", "count", "rms_initial_mm", "rms_improved_mm", "max_initial_mm",
              "max_improved_mm", "share_sumsq_initial", "share_sumsq_improved", "rms_edge_mm", "max_edge_mm", "share_sumsq_edge"});
  double si = 0, sm = 0, se = 0;
  for (const auto& b : p.bins) {
    si += b.sumsq_initial_m2;
    sm += b.sumsq_improved_m2;
    se += b.sumsq_edge_m2;
  }
  for (int k = 0; k < p.num_bins(); ++k) {
    const auto& b = p.bins[static_cast<size_t>(k)];
    if (b.count == 0) continue;
    const double lo = p.min_deg + k * p.bin_deg;
    t.NewRow()
        .Set("offset_lo_deg", fmt::format("{:g}", lo))
        .Set("offset_hi_deg", fmt::format("{:g}", lo + p.bin_deg))
        .Set("offset_deg", fmt::format("{:g}", p.BinCentreDeg(k)))
        .Set("count", b.count)
        .Set("rms_initial_mm", Mm(b.rms_initial_m()))
        .Set("rms_improved_mm", Mm(b.rms_improved_m()))
        .Set("max_initial_mm", Mm(b.max_initial_m))
        .Set("max_improved_mm", Mm(b.max_improved_m))
        .Set("share_sumsq_initial", fmt::format("{:.6f}", si > 0 ? b.sumsq_initial_m2 / si : 0.0))
        .Set("share_sumsq_improved", fmt::format("{:.6f}", sm > 0 ? b.sumsq_improved_m2 / sm : 0.0))
        .Set("rms_edge_mm", Mm(b.rms_edge_m()))
        .Set("max_edge_mm", Mm(b.max_edge_m))
        .Set("share_sumsq_edge", fmt::format("{:.6f}", se > 0 ? b.sumsq_edge_m2 / se : 0.0));
  }
  return t;
}

// ---------------------------------------------------------------------------------

namespace {
double SumSq(const ClassErrors& g, int method) {
  return method == 2 ? g.sumsq_edge_m2 : method == 1 ? g.sumsq_improved_m2 : g.sumsq_initial_m2;
}
}  // namespace

double LevelClassTotals::Rms(int c, int method) const {
  const ClassErrors& g = classes[static_cast<size_t>(c)];
  return g.count > 0 ? std::sqrt(SumSq(g, method) / g.count) : 0.0;
}

double LevelClassTotals::Contribution(int c, int method) const {
  const ClassErrors& g = classes[static_cast<size_t>(c)];
  return std::sqrt(SumSq(g, method) / total_actuators);
}

double LevelClassTotals::Max(int c, int method) const {
  const ClassErrors& g = classes[static_cast<size_t>(c)];
  return method == 2 ? g.max_edge_m : method == 1 ? g.max_improved_m : g.max_initial_m;
}

LevelClassTotals AggregateLevelByClass(const ErrorMapResult& result) {
  LevelClassTotals t;
  t.apexes = static_cast<int>(result.rows.size());
  for (const auto& r : result.rows)
    for (int c = 0; c < kNumActuatorClasses; ++c) {
      t.classes[static_cast<size_t>(c)].Merge(r.detail.by_class[c]);
      t.classes[kNumActuatorClasses].Merge(r.detail.by_class[c]);
      t.total_actuators += r.detail.by_class[c].count;
    }
  return t;
}

std::vector<ObservedOrder> ObservedOrders(const std::vector<double>& h, const std::vector<LevelClassTotals>& totals) {
  std::vector<ObservedOrder> out;
  for (int c = 0; c <= kNumActuatorClasses; ++c)
    for (const char* method : {"initial", "improved", "edge-model"}) {
      const int imp = std::string(method) == "edge-model" ? 2 : std::string(method) == "improved" ? 1 : 0;
      for (const char* q : {"rms", "contribution", "max"}) {
        std::vector<double> e;
        for (const auto& t : totals) {
          const std::string quantity = q;
          e.push_back(quantity == "rms" ? t.Rms(c, imp) : quantity == "contribution" ? t.Contribution(c, imp) : t.Max(c, imp));
        }
        ObservedOrder o;
        o.class_index = c;
        o.quantity = q;
        o.method = method;
        for (size_t l = 0; l + 1 < totals.size(); ++l) o.orders_pairwise.push_back(FitOrder({h[l], h[l + 1]}, {e[l], e[l + 1]}));
        o.order_fit = FitOrder(h, e);
        out.push_back(std::move(o));
      }
    }
  return out;
}

CsvTable ConvergenceTable(const std::vector<ConvergenceLevel>& levels) {
  CsvTable t({"edge_nominal_m", "edge_mean_m", "label", "azimuth_deg", "zenith_deg", "class", "count", "rms_initial_mm", "rms_improved_mm",
              "max_initial_mm", "max_improved_mm", "truth_released", "rms_edge_mm", "max_edge_mm"});
  for (const auto& lv : levels)
    for (const auto& r : lv.result.rows) {
      auto line = [&](const std::string& cname, const ClassErrors& ce) {
        t.NewRow()
            .Set("edge_nominal_m", fmt::format("{:g}", lv.edge_nominal_m))
            .Set("edge_mean_m", fmt::format("{:.6f}", lv.edge_mean_m))
            .Set("label", r.apex.label)
            .Set("azimuth_deg", Exact(r.apex.azimuth_deg))
            .Set("zenith_deg", Exact(r.apex.zenith_deg))
            .Set("class", cname)
            .Set("count", ce.count)
            .Set("rms_initial_mm", Mm(ce.rms_initial_m()))
            .Set("rms_improved_mm", Mm(ce.rms_improved_m()))
            .Set("max_initial_mm", Mm(ce.max_initial_m))
            .Set("max_improved_mm", Mm(ce.max_improved_m))
            .Set("truth_released", r.truth_released)
            .Set("rms_edge_mm", Mm(ce.rms_edge_m()))
            .Set("max_edge_mm", Mm(ce.max_edge_m));
      };
      ClassErrors all;
      for (int c = 0; c < kNumActuatorClasses; ++c) {
        line(ActuatorClassNames()[static_cast<size_t>(c)], r.detail.by_class[c]);
        all.Merge(r.detail.by_class[c]);
      }
      line("all", all);
    }
  return t;
}

CsvTable ConvergenceSummaryTable(const std::vector<ConvergenceLevel>& levels, const std::vector<LevelClassTotals>& totals) {
  CsvTable t({"edge_nominal_m", "edge_mean_m", "class", "actuators_per_apex", "rms_initial_mm", "rms_improved_mm",
              "contribution_initial_mm", "contribution_improved_mm", "max_initial_mm", "max_improved_mm", "rms_edge_mm",
              "contribution_edge_mm", "max_edge_mm"});
  for (size_t l = 0; l < levels.size(); ++l)
    for (int c = 0; c <= kNumActuatorClasses; ++c) {
      const LevelClassTotals& a = totals[l];
      const ClassErrors& g = a.classes[static_cast<size_t>(c)];
      t.NewRow()
          .Set("edge_nominal_m", fmt::format("{:g}", levels[l].edge_nominal_m))
          .Set("edge_mean_m", fmt::format("{:.6f}", levels[l].edge_mean_m))
          .Set("class", ClassOrAllName(c))
          .Set("actuators_per_apex", fmt::format("{:.3f}", double(g.count) / a.apexes))
          .Set("rms_initial_mm", Mm(g.rms_initial_m()))
          .Set("rms_improved_mm", Mm(g.rms_improved_m()))
          .Set("contribution_initial_mm", Mm(a.Contribution(c, false)))
          .Set("contribution_improved_mm", Mm(a.Contribution(c, true)))
          .Set("max_initial_mm", Mm(g.max_initial_m))
          .Set("max_improved_mm", Mm(g.max_improved_m))
          .Set("rms_edge_mm", Mm(g.rms_edge_m()))
          .Set("contribution_edge_mm", Mm(a.Contribution(c, 2)))
          .Set("max_edge_mm", Mm(g.max_edge_m));
    }
  return t;
}

std::string PairwiseOrdersText(const std::vector<double>& orders) {
  std::string s;
  for (size_t l = 0; l < orders.size(); ++l) s += fmt::format("{}{:.2f}", l ? ";" : "", orders[l]);
  return s;
}

CsvTable ConvergenceOrdersTable(const std::vector<ObservedOrder>& orders) {
  CsvTable t({"class", "quantity", "method", "order_fit", "orders_pairwise"});
  for (const auto& o : orders)
    t.NewRow()
        .Set("class", ClassOrAllName(o.class_index))
        .Set("quantity", o.quantity)
        .Set("method", o.method)
        .Set("order_fit", fmt::format("{:.4f}", o.order_fit))
        .Set("orders_pairwise", PairwiseOrdersText(o.orders_pairwise));
  return t;
}

DisplacedSgTotals AggregateDisplacedSg(const std::vector<DisplacedSgRow>& rows) {
  DisplacedSgTotals t;
  t.apexes = static_cast<int>(rows.size());
  for (const auto& r : rows)
    for (int c = 0; c < kNumActuatorClasses; ++c) {
      t.interpolated[c].Merge(r.interpolated[c]);
      t.truth[c].Merge(r.truth[c]);
    }
  for (int c = 0; c < kNumActuatorClasses; ++c) {
    t.all_interpolated.Merge(t.interpolated[c]);
    t.all_truth.Merge(t.truth[c]);
  }
  return t;
}

CsvTable DisplacedSgTable() {
  return CsvTable({"edge_nominal_m", "edge_mean_m", "class", "actuators_per_apex", "rms_improved_standard_mm",
                   "rms_improved_sg_interpolated_dirs_mm", "rms_improved_sg_truth_dirs_mm"});
}

void AddDisplacedSgRows(double edge_nominal_m, double edge_mean_m, const DisplacedSgTotals& totals, CsvTable* t) {
  for (int c = 0; c <= kNumActuatorClasses; ++c) {
    const bool is_all = c == kNumActuatorClasses;
    const ClassErrors& gi = is_all ? totals.all_interpolated : totals.interpolated[c];
    const ClassErrors& gt = is_all ? totals.all_truth : totals.truth[c];
    t->NewRow()
        .Set("edge_nominal_m", fmt::format("{:g}", edge_nominal_m))
        .Set("edge_mean_m", fmt::format("{:.6f}", edge_mean_m))
        .Set("class", ClassOrAllName(c))
        .Set("actuators_per_apex", fmt::format("{:.3f}", double(gi.count) / totals.apexes))
        .Set("rms_improved_standard_mm", Mm(gi.rms_initial_m()))
        .Set("rms_improved_sg_interpolated_dirs_mm", Mm(gi.rms_improved_m()))
        .Set("rms_improved_sg_truth_dirs_mm", Mm(gt.rms_improved_m()));
  }
}

// ---------------------------------------------------------------------------------

CsvTable EdgeProbeTable(const models::ReflectorModel& model, const std::vector<EdgeProbeRow>& rows) {
  CsvTable t({"actuator", "actuator_id", "azimuth_about_axis_deg", "node_zenith_deg", "epsilon_deg", "converged", "stroke_inside_mm",
              "stroke_outside_mm", "jump_mm", "max_other_jump_mm", "max_other_actuator", "geometric_inside_mm", "target_jump_mm",
              "lateral_offset_mm"});
  for (const auto& r : rows)
    t.NewRow()
        .Set("actuator", r.actuator)
        .Set("actuator_id", model.geometry().ids[static_cast<size_t>(r.actuator)])
        .Set("azimuth_about_axis_deg", fmt::format("{:.4f}", r.azimuth_about_axis_deg))
        .Set("node_zenith_deg", fmt::format("{:.4f}", r.node_zenith_deg))
        .Set("epsilon_deg", fmt::format("{:g}", r.epsilon_deg))
        .Set("converged", r.converged ? 1 : 0)
        .Set("stroke_inside_mm", Mm(r.stroke_inside_m))
        .Set("stroke_outside_mm", Mm(r.stroke_outside_m))
        .Set("jump_mm", Mm(r.jump_m))
        .Set("max_other_jump_mm", Mm(r.max_other_jump_m))
        .Set("max_other_actuator", r.max_other_actuator)
        .Set("geometric_inside_mm", Mm(r.geometric_inside_m))
        .Set("target_jump_mm", Mm(r.target_jump_m))
        .Set("lateral_offset_mm", Mm(r.lateral_offset_m));
  return t;
}

CsvTable EdgeProbeKinksTable(const models::ReflectorModel& model, const std::vector<EdgeProbeKink>& kinks) {
  CsvTable t({"actuator", "actuator_id", "node_zenith_deg", "lateral_offset_mm", "jump0_mm", "kink_mm_per_deg", "geometric_kink_mm_per_deg",
              "kink_ratio"});
  for (const auto& k : kinks)
    t.NewRow()
        .Set("actuator", k.actuator)
        .Set("actuator_id", model.geometry().ids[static_cast<size_t>(k.actuator)])
        .Set("node_zenith_deg", fmt::format("{:.4f}", k.node_zenith_deg))
        .Set("lateral_offset_mm", Mm(k.lateral_offset_m))
        .Set("jump0_mm", Mm(k.jump0_m))
        .Set("kink_mm_per_deg", Mm(k.kink_m_per_deg))
        .Set("geometric_kink_mm_per_deg", Mm(k.geometric_kink_m_per_deg))
        .Set("kink_ratio", fmt::format("{:.4f}", k.ratio()));
  return t;
}

CsvTable TriangleTable(const ErrorStudyResult& result, const mesh::TriangleNodes& point_ids) {
  CsvTable t({"label", "point_id", "azimuth_deg", "zenith_deg", "x", "y", "z"});
  for (size_t k = 0; k < 6; ++k) {
    const auto& n = result.nodes[k];
    t.NewRow()
        .Set("label", n.label)
        .Set("point_id", point_ids[k])
        .Set("azimuth_deg", Exact(n.azimuth_deg))
        .Set("zenith_deg", Exact(n.zenith_deg))
        .Set("x", Exact(n.axis.x()))
        .Set("y", Exact(n.axis.y()))
        .Set("z", Exact(n.axis.z()));
  }
  return t;
}

CsvTable Fig7Table(const std::vector<StudyRow>& spatial) {
  CsvTable t(Concat(Concat({"label", "azimuth_deg", "zenith_deg"}, kStudyErrorColumns), {"x", "y", "z"}));
  for (const auto& r : spatial) {
    t.NewRow()
        .Set("label", r.apex.label)
        .Set("azimuth_deg", Exact(r.apex.azimuth_deg))
        .Set("zenith_deg", Exact(r.apex.zenith_deg))
        .Set("x", Exact(r.apex.axis.x()))
        .Set("y", Exact(r.apex.axis.y()))
        .Set("z", Exact(r.apex.axis.z()));
    SetStudyErrors(r, &t);
  }
  return t;
}

CsvTable TemperatureTable(const std::vector<StudyRow>& temperature, const std::vector<double>& knots_c) {
  CsvTable t(Concat({"label", "azimuth_deg", "zenith_deg", "temperature_c", "at_knot"}, kStudyErrorColumns));
  for (const auto& r : temperature) {
    const bool at_knot = std::any_of(knots_c.begin(), knots_c.end(), [&](double k) { return std::abs(k - r.temperature_c) < 1e-9; });
    t.NewRow()
        .Set("label", r.apex.label)
        .Set("azimuth_deg", Exact(r.apex.azimuth_deg))
        .Set("zenith_deg", Exact(r.apex.zenith_deg))
        .Set("temperature_c", Exact(r.temperature_c))
        .Set("at_knot", at_knot ? 1 : 0);
    SetStudyErrors(r, &t);
  }
  return t;
}

util::CsvTable MapActuatorsTable(const models::ReflectorModel& model, const std::vector<MapTruth>& truths,
                                 const std::vector<ActuatorErrorRow>& rows) {
  util::CsvTable t({"row", "label", "apex_zenith_deg", "triangle", "actuator", "actuator_id", "class", "edge_offset_deg", "node_zenith_deg",
                    "truth_status", "vertices_released", "nodes_released", "nodes_inside", "query_inside", "truth_mm", "err_initial_mm",
                    "err_improved_mm", "err_edge_mm"});
  for (const ActuatorErrorRow& r : rows) {
    t.NewRow()
        .Set("row", r.row)
        .Set("label", truths.at(static_cast<size_t>(r.row)).apex.label)
        .Set("apex_zenith_deg", fmt::format("{:.4f}", r.apex_zenith_deg))
        .Set("triangle", r.triangle)
        .Set("actuator", r.actuator)
        .Set("actuator_id", model.geometry().ids.at(static_cast<size_t>(r.actuator)))
        .Set("class", ActuatorClassName(r.cls))
        .Set("edge_offset_deg", fmt::format("{:.4f}", r.edge_offset_deg))
        .Set("node_zenith_deg", fmt::format("{:.4f}", r.node_zenith_deg))
        .Set("truth_status", calib::NodeStatusName(r.truth_status))
        .Set("vertices_released", r.vertices_released)
        .Set("nodes_released", r.nodes_released)
        .Set("nodes_inside", r.nodes_inside)
        .Set("query_inside", r.query_inside ? 1 : 0)
        .Set("truth_mm", Mm(r.truth_m))
        .Set("err_initial_mm", Mm(r.err_initial_m))
        .Set("err_improved_mm", Mm(r.err_improved_m))
        .Set("err_edge_mm", Mm(r.err_edge_m));
  }
  return t;
}

}  // namespace fastcal::studies
