#include "mesh/layout_validation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <utility>

#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"

namespace fastcal::mesh {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadToDeg = 180.0 / kPi;

class Reporter {
 public:
  Reporter(LayoutValidationSummary* s, int max) : s_(s), max_(max) {}
  std::ostringstream& Error() {
    Flush();
    ++s_->num_errors;
    pending_ = true;
    msg_.str("");
    msg_.precision(12);
    return msg_;
  }
  void Flush() {
    if (pending_ && static_cast<int>(s_->messages.size()) < max_) s_->messages.push_back(msg_.str());
    pending_ = false;
  }

 private:
  LayoutValidationSummary* s_;
  int max_;
  bool pending_ = false;
  std::ostringstream msg_;
};

const char* kEdgeName[3] = {"1-2", "2-3", "3-1"};

}  // namespace

bool LayoutValidationOptions::Check(std::string* why) const {
  const std::pair<const char*, double> tols[] = {{"direction_tolerance_rad", direction_tolerance_rad},
                                                 {"midpoint_tolerance_rad", midpoint_tolerance_rad},
                                                 {"duplicate_separation_rad", duplicate_separation_rad},
                                                 {"min_corner_angle_deg", min_corner_angle_deg},
                                                 {"rim_tolerance_deg", rim_tolerance_deg},
                                                 {"area_relative_tolerance", area_relative_tolerance}};
  for (const auto& [name, value] : tols) {
    if (!(value > 0.0) || !std::isfinite(value)) {
      if (why) *why = std::string(name) + " must be finite and > 0, got " + std::to_string(value);
      return false;
    }
  }
  if (max_messages < 1) {
    if (why) *why = "max_messages must be >= 1, got " + std::to_string(max_messages);
    return false;
  }
  return true;
}

std::string LayoutValidationSummary::BriefReport() const {
  if (ok) return "valid layout";
  std::ostringstream m;
  m << "invalid layout: " << num_errors << " error(s)";
  for (const std::string& s : messages) m << "\n  " << s;
  if (num_errors > static_cast<int>(messages.size())) m << "\n  ... (" << num_errors - messages.size() << " more)";
  return m.str();
}

LayoutValidationSummary ValidateLayout(const Layout& layout, const LayoutValidationOptions& opt) {
  std::string why;
  if (!opt.Check(&why)) throw std::invalid_argument("LayoutValidationOptions: " + why);
  LayoutValidationSummary summary;
  Reporter rep(&summary, opt.max_messages);
  const int np = static_cast<int>(layout.points.size());
  const int nt = static_cast<int>(layout.triangles.size());
  auto finish = [&]() {
    rep.Flush();
    summary.ok = summary.num_errors == 0;
    return summary;
  };
  if (np == 0 || nt == 0) {
    rep.Error() << "empty layout: " << np << " points, " << nt << " triangles";
    return finish();
  }
  if (!(layout.trajectory_radius_m > 0.0) || !std::isfinite(layout.trajectory_radius_m)) {
    rep.Error() << "trajectory_radius_m must be finite and > 0, got " << layout.trajectory_radius_m;
  }
  if (!(layout.cap_zenith_deg > 0.0 && layout.cap_zenith_deg < 90.0)) {
    rep.Error() << "cap_zenith_deg must be in (0, 90), got " << layout.cap_zenith_deg;
    return finish();
  }

  // --- points -------------------------------------------------------------
  for (int i = 0; i < np; ++i) {
    const ApexPoint& p = layout.points[i];
    if (!p.direction.allFinite() || !std::isfinite(p.azimuth_deg) || !std::isfinite(p.zenith_deg)) {
      rep.Error() << "point " << i << ": non-finite coordinates";
      continue;
    }
    if (std::abs(p.direction.norm() - 1.0) > opt.direction_tolerance_rad) {
      rep.Error() << "point " << i << ": direction is not a unit vector (norm " << p.direction.norm() << ")";
      continue;
    }
    if (p.azimuth_deg < 0.0 || p.azimuth_deg >= 360.0 || p.zenith_deg < 0.0 || p.zenith_deg > 180.0) {
      rep.Error() << "point " << i << ": azimuth " << p.azimuth_deg << " deg or zenith " << p.zenith_deg << " deg out of [0,360) x [0,180]";
      continue;
    }
    const double off = geometry::CentralAngle(p.direction, geometry::DirectionFromAzZen(p.azimuth_deg, p.zenith_deg));
    if (off > opt.direction_tolerance_rad) {
      rep.Error() << "point " << i << ": direction disagrees with (azimuth " << p.azimuth_deg << ", zenith " << p.zenith_deg << ") deg by "
                  << off << " rad";
    }
  }
  if (summary.num_errors > 0) return finish();
  {  // duplicates: sweep in z
    std::vector<int> order(np);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return layout.points[a].direction.z() < layout.points[b].direction.z(); });
    for (int a = 0; a < np; ++a) {
      const Eigen::Vector3d& da = layout.points[order[a]].direction;
      for (int b = a + 1; b < np; ++b) {
        const Eigen::Vector3d& db = layout.points[order[b]].direction;
        if (db.z() - da.z() > opt.duplicate_separation_rad) break;
        const double ang = geometry::CentralAngle(da, db);
        if (ang < opt.duplicate_separation_rad) {
          rep.Error() << "points " << std::min(order[a], order[b]) << " and " << std::max(order[a], order[b]) << " are duplicates (" << ang
                      << " rad apart)";
        }
      }
    }
  }

  // --- ids ----------------------------------------------------------------
  std::vector<int> vertex_use(np, 0), mid_use(np, 0);
  bool ids_ok = true;
  for (int t = 0; t < nt; ++t) {
    const TriangleNodes& tri = layout.triangles[t];
    for (int k = 0; k < 6; ++k) {
      if (tri[k] < 0 || tri[k] >= np) {
        rep.Error() << "triangle " << t << ": node " << k + 1 << " refers to point id " << tri[k] << ", but ids run 0.." << np - 1;
        ids_ok = false;
      }
    }
    if (!ids_ok) continue;
    for (int k = 0; k < 6; ++k) (k < 3 ? vertex_use : mid_use)[tri[k]]++;
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[2] == tri[0]) {
      rep.Error() << "triangle " << t << ": repeated vertex id (" << tri[0] << ", " << tri[1] << ", " << tri[2] << ")";
      ids_ok = false;
    }
  }
  if (!ids_ok) return finish();
  for (int i = 0; i < np; ++i) {
    if (vertex_use[i] == 0 && mid_use[i] == 0) {
      rep.Error() << "point " << i << " is used by no triangle";
    } else if (vertex_use[i] > 0 && mid_use[i] > 0) {
      rep.Error() << "point " << i << " is both a triangle vertex and an edge "
                  << "midpoint";
    }
  }

  // --- per-triangle geometry ----------------------------------------------
  const auto& P = layout.points;
  for (int t = 0; t < nt; ++t) {
    const TriangleNodes& tri = layout.triangles[t];
    const Eigen::Vector3d& a = P[tri[0]].direction;
    const Eigen::Vector3d& b = P[tri[1]].direction;
    const Eigen::Vector3d& c = P[tri[2]].direction;
    const double area = geometry::SignedSphericalTriangleArea(a, b, c);
    summary.area_sr += std::abs(area);
    if (area <= 0.0) {
      rep.Error() << "triangle " << t << " (" << tri[0] << ", " << tri[1] << ", " << tri[2]
                  << ") is clockwise seen from outside the sphere (signed area " << area << " sr)";
    }
    const Eigen::Vector3d* v[3] = {&a, &b, &c};
    double min_angle = 180.0;
    for (int k = 0; k < 3; ++k)
      min_angle = std::min(min_angle, geometry::SphericalCornerAngle(*v[k], *v[(k + 1) % 3], *v[(k + 2) % 3]) * kRadToDeg);
    if (min_angle < opt.min_corner_angle_deg) {
      rep.Error() << "triangle " << t << " is degenerate: smallest corner angle " << min_angle << " deg < " << opt.min_corner_angle_deg;
    }
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d expect = geometry::ArcMidpoint(*v[k], *v[(k + 1) % 3]);
      const double off = geometry::CentralAngle(P[tri[3 + k]].direction, expect);
      if (off > opt.midpoint_tolerance_rad) {
        rep.Error() << "triangle " << t << ": node " << 4 + k << " (point " << tri[3 + k] << ") is not the arc midpoint of edge "
                    << kEdgeName[k] << " (points " << tri[k] << ", " << tri[(k + 1) % 3] << "): off by " << off << " rad ("
                    << off * layout.trajectory_radius_m << " m)";
      }
    }
  }

  // --- topology -----------------------------------------------------------
  struct EdgeUse {
    int count = 0;
    int forward = 0;  // uses as (low → high)
    std::vector<int> triangles;
    PointId midpoint = -1;
    bool midpoint_conflict = false;
  };
  std::map<std::pair<PointId, PointId>, EdgeUse> edges;
  for (int t = 0; t < nt; ++t) {
    const TriangleNodes& tri = layout.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const PointId a = tri[k], b = tri[(k + 1) % 3];
      EdgeUse& e = edges[{std::min(a, b), std::max(a, b)}];
      ++e.count;
      e.forward += (a < b);
      e.triangles.push_back(t);
      if (e.midpoint < 0) {
        e.midpoint = tri[3 + k];
      } else if (e.midpoint != tri[3 + k]) {
        e.midpoint_conflict = true;
      }
    }
  }
  int num_vertices = 0;
  for (int i = 0; i < np; ++i) num_vertices += vertex_use[i] > 0;
  std::map<PointId, std::vector<PointId>> boundary_nbr;
  for (const auto& [key, e] : edges) {
    if (e.count > 2) {
      auto& m = rep.Error();
      m << "edge (" << key.first << ", " << key.second << ") is used by " << e.count << " triangles:";
      for (int t : e.triangles) m << " " << t;
      m << " (overlapping triangles)";
      continue;
    }
    if (e.count == 2 && e.forward != 1) {
      rep.Error() << "edge (" << key.first << ", " << key.second << ") has the same direction in triangles " << e.triangles[0] << " and "
                  << e.triangles[1] << ": inconsistent orientation or overlap";
    }
    if (e.midpoint_conflict) {
      const TriangleNodes& t0 = layout.triangles[e.triangles[0]];
      const TriangleNodes& t1 = layout.triangles[e.triangles[1]];
      auto mid_of = [&](const TriangleNodes& t) {
        for (int k = 0; k < 3; ++k)
          if (std::minmax(t[k], t[(k + 1) % 3]) == std::minmax(key.first, key.second)) return t[3 + k];
        return PointId{-1};
      };
      rep.Error() << "edge (" << key.first << ", " << key.second << ") has midpoint " << mid_of(t0) << " in triangle " << e.triangles[0]
                  << " but " << mid_of(t1) << " in triangle " << e.triangles[1];
    }
    if (e.count == 1) {
      boundary_nbr[key.first].push_back(key.second);
      boundary_nbr[key.second].push_back(key.first);
    }
  }
  // Midpoint ids belong to one edge only.
  {
    std::map<PointId, std::pair<PointId, PointId>> owner;
    for (const auto& [key, e] : edges) {
      auto [it, inserted] = owner.emplace(e.midpoint, key);
      if (!inserted) {
        rep.Error() << "point " << e.midpoint << " is the midpoint of two edges: (" << it->second.first << ", " << it->second.second
                    << ") and (" << key.first << ", " << key.second << ")";
      }
    }
  }
  const int euler = num_vertices - static_cast<int>(edges.size()) + nt;
  if (euler != 1) {
    rep.Error() << "Euler characteristic V - E + T = " << num_vertices << " - " << edges.size() << " + " << nt << " = " << euler
                << " (expected 1 for a disc: holes or disconnected parts)";
  }
  int loops = 0;
  bool loops_ok = true;
  for (const auto& [v, nb] : boundary_nbr) {
    if (nb.size() != 2) {
      rep.Error() << "boundary vertex " << v << " has " << nb.size() << " boundary edges (expected 2: non-manifold vertex)";
      loops_ok = false;
    }
  }
  if (loops_ok) {
    std::map<PointId, bool> seen;
    for (const auto& [start, nb] : boundary_nbr) {
      if (seen[start]) continue;
      ++loops;
      PointId prev = -1, cur = start;
      while (!seen[cur]) {
        seen[cur] = true;
        const auto& n2 = boundary_nbr[cur];
        const PointId next = (n2[0] != prev) ? n2[0] : n2[1];
        prev = cur;
        cur = next;
      }
    }
    if (loops != 1) {
      rep.Error() << "the boundary has " << loops << " closed loops (expected 1: the layout has holes or "
                  << "several parts)";
    }
  }

  // --- coverage -----------------------------------------------------------
  summary.cap_area_sr = geometry::CapArea(layout.cap_zenith_deg);
  if (opt.require_cap_coverage) {
    const double cap = layout.cap_zenith_deg;
    for (int i = 0; i < np; ++i) {
      if (P[i].zenith_deg > cap + opt.rim_tolerance_deg) {
        rep.Error() << "point " << i << " at zenith " << P[i].zenith_deg << " deg lies outside the cap (rim " << cap << " deg)";
      }
    }
    for (const auto& [v, nb] : boundary_nbr) {
      if (std::abs(P[v].zenith_deg - cap) > opt.rim_tolerance_deg) {
        rep.Error() << "boundary vertex " << v << " at zenith " << P[v].zenith_deg << " deg is not on the rim (" << cap
                    << " deg): hole or uncovered part of the cap next to it";
      }
    }
    for (const auto& [key, e] : edges) {
      if (e.count != 1) continue;
      const Eigen::Vector3d& a = P[key.first].direction;
      const Eigen::Vector3d& b = P[key.second].direction;
      const double span = std::atan2(std::abs(a.x() * b.y() - a.y() * b.x()), a.x() * b.x() + a.y() * b.y());
      summary.rim_sliver_area_sr += geometry::RimSliverArea(cap, span);
    }
    // Corner-angle sums around interior vertices.
    std::vector<double> angle_sum(np, 0.0);
    for (const TriangleNodes& tri : layout.triangles) {
      for (int k = 0; k < 3; ++k) {
        angle_sum[tri[k]] +=
            geometry::SphericalCornerAngle(P[tri[k]].direction, P[tri[(k + 1) % 3]].direction, P[tri[(k + 2) % 3]].direction);
      }
    }
    for (int i = 0; i < np; ++i) {
      if (vertex_use[i] == 0 || boundary_nbr.count(i)) continue;
      if (std::abs(angle_sum[i] - 2.0 * kPi) > opt.area_relative_tolerance * 2.0 * kPi) {
        rep.Error() << "vertex " << i << ": corner angles of its triangles sum to " << angle_sum[i] * kRadToDeg
                    << " deg (expected 360: overlapping or folded triangles)";
      }
    }
    const double covered = summary.area_sr + summary.rim_sliver_area_sr;
    const double rel = (covered - summary.cap_area_sr) / summary.cap_area_sr;
    if (std::abs(rel) > opt.area_relative_tolerance) {
      rep.Error() << "triangle areas " << summary.area_sr << " sr + rim slivers " << summary.rim_sliver_area_sr << " sr = " << covered
                  << " sr differ from the cap area " << summary.cap_area_sr << " sr by " << rel
                  << " (relative): " << (rel > 0 ? "overlaps" : "holes");
    }
  }
  return finish();
}

}  // namespace fastcal::mesh
