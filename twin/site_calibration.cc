#include "twin/site_calibration.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::twin {

bool SiteCalibrationOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(tolerance_m > 0 && tolerance_m < 1)) return fail("tolerance_m must be in (0, 1) m");
  if (max_iterations < 1 || max_iterations > 1000) return fail("max_iterations must be in [1, 1000]");
  if (repeats < 1 || repeats > 100) return fail("repeats must be in [1, 100]");
  if (!(gain > 0 && gain <= 1.5)) return fail("gain must be in (0, 1.5]");
  return true;
}

std::string SiteCalibrationResult::BriefReport() const {
  return fmt::format(
      "site calibration: {} ({}), {} corrections, {} measurements, measured RMS {:.3f} mm, true RMS {:.3f} mm, "
      "{:.2f} s",
      converged ? "converged" : "FAILED", message, iterations, measurements, measured_rms_m.empty() ? NAN : measured_rms_m.back() * 1e3,
      true_rms_m.empty() ? NAN : true_rms_m.back() * 1e3, time_s);
}

Eigen::VectorXd ShapeErrors(const models::ReflectorModel& model, const TargetSurface* target, const std::vector<Vec3>& x) {
  const int n = model.num_nodes();
  if (static_cast<int>(x.size()) != n) throw std::invalid_argument("shape errors: one position per node needed");
  Eigen::VectorXd g(n);
  const double r = model.config().sphere_radius_m;
  for (int i = 0; i < n; ++i) g[i] = target ? target->ShapeError(i, x[i]) : x[i].norm() - r;
  return g;
}

double MaskedRms(const Eigen::VectorXd& e, const std::vector<bool>& mask) {
  double s = 0;
  int k = 0;
  for (Eigen::Index i = 0; i < e.size(); ++i)
    if (mask[static_cast<size_t>(i)]) s += e[i] * e[i], ++k;
  return k ? std::sqrt(s / k) : 0.0;
}

SiteCalibrationResult SiteCalibrate(Twin* twin, const TargetSurface* target, double temperature_c, const Eigen::VectorXd& initial_strokes_m,
                                    const std::vector<bool>& adjust, const std::vector<bool>& scored, const SiteCalibrationOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("SiteCalibrationOptions: " + why);
  const models::ReflectorModel& m = twin->nominal();
  const int n = m.num_nodes();
  if (initial_strokes_m.size() != n || static_cast<int>(adjust.size()) != n || static_cast<int>(scored.size()) != n)
    throw std::invalid_argument("site calibration: strokes, adjust and scored need one entry per actuator");
  const auto& cfg = m.config();
  SiteCalibrationResult res;
  Eigen::VectorXd s = initial_strokes_m;
  std::vector<double> gain_per_node(n);
  for (int i = 0; i < n; ++i) {
    const double ar = m.actuator_axis(i).dot(m.geometry().nodes_m[i].normalized());
    gain_per_node[i] = -o.gain / ar;
  }
  for (int it = 0;; ++it) {
    TwinResponse resp;
    try {
      resp = twin->Apply(s, temperature_c);
    } catch (const std::runtime_error& e) {
      res.message = e.what();
      break;
    }
    res.measured_m = twin->MeasureAveraged(resp.positions_m, o.repeats);
    res.measurements += o.repeats;
    res.true_positions_m = resp.positions_m;
    res.measured_error_m = ShapeErrors(m, target, res.measured_m);
    res.true_error_m = ShapeErrors(m, target, resp.positions_m);
    res.measured_rms_m.push_back(MaskedRms(res.measured_error_m, scored));
    res.true_rms_m.push_back(MaskedRms(res.true_error_m, scored));
    res.strokes_m = s;
    res.min_down_tension_n = resp.down_tension_n.minCoeff();
    if (res.measured_rms_m.back() < o.tolerance_m) {
      res.converged = true;
      res.message = fmt::format("measured RMS below {:.3g} mm", o.tolerance_m * 1e3);
      break;
    }
    if (it == o.max_iterations) {
      res.message = fmt::format("measured RMS {:.3f} mm still above {:.3g} mm after {} corrections", res.measured_rms_m.back() * 1e3,
                                o.tolerance_m * 1e3, o.max_iterations);
      break;
    }
    for (int i = 0; i < n; ++i)
      if (adjust[i]) s[i] = std::clamp(s[i] + gain_per_node[i] * res.measured_error_m[i], cfg.stroke_min_m, cfg.stroke_max_m);
    ++res.iterations;
  }
  res.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

ParaboloidSiteCalibration SiteCalibrateParaboloid(Twin* twin, const geometry::Paraboloid& paraboloid,
                                                  const calib::CalibrationResult& nominal, const Eigen::VectorXd& base_correction_m,
                                                  double temperature_c, const SiteCalibrationOptions& options) {
  const models::ReflectorModel& m = twin->nominal();
  const int n = m.num_nodes();
  if (!nominal.report.converged)
    throw std::invalid_argument("site calibration of a paraboloid: its nominal virtual calibration did not converge");
  if (static_cast<int>(nominal.status.size()) != n || nominal.strokes_m.size() != n || base_correction_m.size() != n)
    throw std::invalid_argument(
        "site calibration of a paraboloid: the nominal calibration and the base correction need one entry per actuator");
  const calib::TargetSurface target(paraboloid, m.geometry().nodes_m);
  ParaboloidSiteCalibration p;
  p.adjust.resize(n);
  p.scored.resize(n);
  for (int i = 0; i < n; ++i) {
    p.adjust[i] = nominal.status[i] == calib::NodeStatus::kTracking;
    p.scored[i] = p.adjust[i] && target.in_aperture(i);
  }
  p.result = SiteCalibrate(twin, &target, temperature_c, nominal.strokes_m + base_correction_m, p.adjust, p.scored, options);
  return p;
}

std::string SiteRoundResult::BriefReport() const {
  return fmt::format(
      "site-calibration round: {} ({}); measured RMS {:.3f} mm over {} scored nodes (epsilon {:.3g} mm), largest |error| {:.3f} mm; {} "
      "nodes measured, {} not measured (held), {} strokes clamped",
      converged ? "converged" : "next strokes", message, measured_rms_m * 1e3, scored, tolerance_m * 1e3, largest_error_m * 1e3, measured,
      not_measured.size(), clamped);
}

SiteRoundResult SiteCalibrationRound(const models::ReflectorModel& m, const TargetSurface* target, const ModelFrameNodes& nodes,
                                     const Eigen::VectorXd& s, const SiteCalibrationOptions& o) {
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("SiteCalibrationOptions: " + why);
  const int n = m.num_nodes();
  if (s.size() != n || static_cast<int>(nodes.measured.size()) != n || static_cast<int>(nodes.position_m.size()) != n)
    throw std::invalid_argument("site-calibration round: strokes and measured nodes need one entry per actuator");
  const auto& cfg = m.config();
  SiteRoundResult r;
  r.tolerance_m = o.tolerance_m;
  r.shape_error_m = Eigen::VectorXd::Constant(n, NAN);
  r.next_strokes_m = s;
  double ss = 0;
  for (int i = 0; i < n; ++i) {
    if (!nodes.measured[i]) {
      r.not_measured.push_back(i);
      continue;
    }
    ++r.measured;
    const double g = target ? target->ShapeError(i, nodes.position_m[i]) : nodes.position_m[i].norm() - cfg.sphere_radius_m;
    r.shape_error_m[i] = g;
    if (target && !target->in_aperture(i)) continue;
    ++r.scored;
    ss += g * g;
    if (std::abs(g) > r.largest_error_m) r.largest_error_m = std::abs(g), r.largest_error_node = i;
  }
  if (r.scored == 0) throw std::invalid_argument("site-calibration round: no measured node to score (none in the aperture?)");
  r.measured_rms_m = std::sqrt(ss / r.scored);
  if (r.measured_rms_m < o.tolerance_m) {
    r.converged = true;
    r.message = fmt::format("measured RMS below {:.3g} mm: record the commanded strokes", o.tolerance_m * 1e3);
    return r;
  }
  for (int i = 0; i < n; ++i) {
    if (!nodes.measured[i]) continue;
    const double ar = m.actuator_axis(i).dot(m.geometry().nodes_m[i].normalized());
    const double v = s[i] - o.gain / ar * r.shape_error_m[i];
    r.next_strokes_m[i] = std::clamp(v, cfg.stroke_min_m, cfg.stroke_max_m);
    r.clamped += r.next_strokes_m[i] != v;
  }
  r.message = fmt::format("measured RMS above {:.3g} mm: command the next strokes and survey again", o.tolerance_m * 1e3);
  return r;
}

double MeasurementSigma(const TwinConfig& twin, int repeats) {
  if (repeats < 1) throw std::invalid_argument(fmt::format("measurement sigma: repeats {} must be >= 1", repeats));
  const double sigma_m = twin.noise_sigma_m / std::sqrt(static_cast<double>(repeats));
  return sigma_m > 0 ? sigma_m : 1e-4;  // a noise-free twin: any positive scale
}

}  // namespace fastcal::twin
