#include "interp/triangle_locator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <utility>

#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"

namespace fastcal::interp {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Vector2d Gnomonic(const Eigen::Vector3d& p) { return Eigen::Vector2d(p.x() / -p.z(), p.y() / -p.z()); }

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

}  // namespace

const char* LocateStatusName(LocateStatus status) {
  switch (status) {
    case LocateStatus::kInside:
      return "inside";
    case LocateStatus::kRimSliver:
      return "rim sliver";
    case LocateStatus::kOutsideCap:
      return "outside the calibrated cap";
    case LocateStatus::kOutsideLayout:
      return "outside the layout's triangles";
    case LocateStatus::kInvalidDirection:
      return "invalid direction";
  }
  return "unknown";
}

bool TriangleLocatorOptions::Check(std::string* why) const {
  if (!(cells_per_triangle >= 0.1 && cells_per_triangle <= 100.0)) {
    if (why) *why = "cells_per_triangle must be in [0.1, 100], got " + std::to_string(cells_per_triangle);
    return false;
  }
  if (!(edge_tolerance >= 0.0) || !std::isfinite(edge_tolerance) || !(cap_tolerance_deg >= 0.0) || !std::isfinite(cap_tolerance_deg)) {
    if (why) *why = "edge_tolerance and cap_tolerance_deg must be finite and >= 0";
    return false;
  }
  return true;
}

TriangleLocator::TriangleLocator(const mesh::Layout& layout, const TriangleLocatorOptions& options)
    : options_(options), cap_zenith_deg_(layout.cap_zenith_deg) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("TriangleLocatorOptions: " + why);
  const int np = static_cast<int>(layout.points.size());
  const int nt = static_cast<int>(layout.triangles.size());
  if (nt == 0) throw std::invalid_argument("TriangleLocator: layout has no triangles");
  normals_.resize(nt);
  rim_edges_of_triangle_.resize(nt);
  std::vector<Eigen::AlignedBox2d> boxes(nt);
  std::map<std::pair<mesh::PointId, mesh::PointId>, int> edge_count;
  for (int t = 0; t < nt; ++t) {
    const mesh::TriangleNodes& tri = layout.triangles[t];
    for (int k = 0; k < 3; ++k) {
      if (tri[k] < 0 || tri[k] >= np)
        throw std::invalid_argument("TriangleLocator: triangle " + std::to_string(t) + " refers to point " + std::to_string(tri[k]) +
                                    " (layout has " + std::to_string(np) + " points)");
      const double zen = geometry::ZenithDeg(layout.points[tri[k]].direction);
      if (!(zen < 80.0))
        throw std::invalid_argument("TriangleLocator: point " + std::to_string(tri[k]) + " at zenith " + std::to_string(zen) +
                                    " deg; the locator needs zenith < 80 deg");
      const mesh::PointId a = tri[k], b = tri[(k + 1) % 3];
      ++edge_count[{std::min(a, b), std::max(a, b)}];
    }
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d& a = layout.NodeDirection(t, k);
      const Eigen::Vector3d& b = layout.NodeDirection(t, (k + 1) % 3);
      const Eigen::Vector3d n = a.cross(b).normalized();
      for (int c = 0; c < 3; ++c) normals_[t].n[k][c] = n[c];
      boxes[t].extend(Gnomonic(a));
    }
  }
  // Rim edges: boundary edges with both vertices on the rim circle.
  const double tan_cap = std::tan(cap_zenith_deg_ * kPi / 180.0);
  auto on_rim = [&](mesh::PointId id) { return std::abs(geometry::ZenithDeg(layout.points[id].direction) - cap_zenith_deg_) <= 1e-9; };
  for (int t = 0; t < nt; ++t) {
    const mesh::TriangleNodes& tri = layout.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const mesh::PointId a = tri[k], b = tri[(k + 1) % 3];
      if (edge_count[{std::min(a, b), std::max(a, b)}] != 1 || !on_rim(a) || !on_rim(b)) continue;
      RimEdge e;
      e.triangle = t;
      e.edge = k;
      e.a = layout.points[a].direction.head<2>();
      e.b = layout.points[b].direction.head<2>();
      rim_edges_of_triangle_[t].push_back(static_cast<int>(rim_edges_.size()));
      rim_edges_.push_back(e);
      // Pad the box by the bulge of the rim circle over the chord.
      const double span = std::atan2(std::abs(Cross2(e.a, e.b)), e.a.dot(e.b));
      const double bulge = tan_cap * (1.0 - std::cos(0.5 * span));
      const Eigen::Vector2d pad = Eigen::Vector2d::Constant(bulge);
      boxes[t].extend(boxes[t].min() - pad);
      boxes[t].extend(boxes[t].max() + pad);
    }
  }
  // Tiny padding against rounding of the projection.
  Eigen::AlignedBox2d all;
  for (auto& b : boxes) {
    const Eigen::Vector2d eps = Eigen::Vector2d::Constant(1e-9 * std::max(1.0, b.diagonal().norm()));
    b.extend(b.min() - eps);
    b.extend(b.max() + eps);
    all.extend(b);
  }
  const Eigen::Vector2d size = all.sizes();
  cell_ = std::sqrt(size.x() * size.y() / (options.cells_per_triangle * nt));
  if (!(cell_ > 0.0)) cell_ = std::max(size.x(), size.y());
  nx_ = std::max(1, static_cast<int>(std::ceil(size.x() / cell_)));
  ny_ = std::max(1, static_cast<int>(std::ceil(size.y() / cell_)));
  x0_ = all.min().x();
  y0_ = all.min().y();
  std::vector<std::vector<mesh::TriangleId>> cells(static_cast<std::size_t>(nx_) * ny_);
  auto clampi = [](int v, int n) { return std::min(std::max(v, 0), n - 1); };
  for (int t = 0; t < nt; ++t) {
    const int i0 = clampi(static_cast<int>(std::floor((boxes[t].min().x() - x0_) / cell_)), nx_);
    const int i1 = clampi(static_cast<int>(std::floor((boxes[t].max().x() - x0_) / cell_)), nx_);
    const int j0 = clampi(static_cast<int>(std::floor((boxes[t].min().y() - y0_) / cell_)), ny_);
    const int j1 = clampi(static_cast<int>(std::floor((boxes[t].max().y() - y0_) / cell_)), ny_);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) cells[static_cast<std::size_t>(j) * nx_ + i].push_back(t);
  }
  cell_start_.assign(cells.size() + 1, 0);
  for (std::size_t c = 0; c < cells.size(); ++c) {
    cell_start_[c + 1] = cell_start_[c] + static_cast<int>(cells[c].size());
    max_candidates_ = std::max(max_candidates_, static_cast<int>(cells[c].size()));
    cell_triangles_.insert(cell_triangles_.end(), cells[c].begin(), cells[c].end());
  }
}

double TriangleLocator::Margin(mesh::TriangleId t, const Eigen::Vector3d& p) const { return normals_[t].Margin(p.data()); }

bool TriangleLocator::InRimSliver(const RimEdge& e, const Eigen::Vector3d& p) const {
  if (!(normals_[e.triangle].Dot(e.edge, p.data()) < 0.0)) return false;
  const Eigen::Vector2d q = p.head<2>();
  const double s = Cross2(e.a, e.b);
  return Cross2(e.a, q) * s >= 0.0 && Cross2(q, e.b) * s >= 0.0;
}

LocateResult TriangleLocator::Prelude(const Eigen::Vector3d& direction, Eigen::Vector3d* p) const {
  LocateResult r;
  const double n = direction.norm();
  if (!std::isfinite(n) || !(n > 0.0)) {
    r.status = LocateStatus::kInvalidDirection;
    r.zenith_deg = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  *p = direction / n;
  r.zenith_deg = geometry::ZenithDeg(*p);
  r.status = r.zenith_deg > cap_zenith_deg_ + options_.cap_tolerance_deg ? LocateStatus::kOutsideCap : LocateStatus::kOutsideLayout;
  return r;
}

LocateResult TriangleLocator::Locate(const Eigen::Vector3d& direction) const {
  Eigen::Vector3d p;
  LocateResult r = Prelude(direction, &p);
  if (r.status != LocateStatus::kOutsideLayout) return r;
  const Eigen::Vector2d g = Gnomonic(p);
  const int i = static_cast<int>(std::floor((g.x() - x0_) / cell_));
  const int j = static_cast<int>(std::floor((g.y() - y0_) / cell_));
  if (i < 0 || i >= nx_ || j < 0 || j >= ny_) return r;
  const std::size_t c = static_cast<std::size_t>(j) * nx_ + i;
  double best = -std::numeric_limits<double>::infinity();
  mesh::TriangleId best_t = -1;
  for (int k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
    const mesh::TriangleId t = cell_triangles_[k];
    const double m = normals_[t].Margin(p.data());
    if (m > best) best = m, best_t = t;  // ascending ids: ties keep the lowest
  }
  if (best_t >= 0 && best >= -options_.edge_tolerance) {
    r.status = LocateStatus::kInside;
    r.triangle = best_t;
    r.margin = best;
    return r;
  }
  for (int k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
    const mesh::TriangleId t = cell_triangles_[k];
    for (int e : rim_edges_of_triangle_[t]) {
      if (InRimSliver(rim_edges_[e], p)) {
        r.status = LocateStatus::kRimSliver;
        r.triangle = t;
        r.margin = Margin(t, p);
        return r;
      }
    }
  }
  return r;
}

LocateResult TriangleLocator::Locate(double azimuth_deg, double zenith_deg) const {
  return Locate(geometry::DirectionFromAzZen(azimuth_deg, zenith_deg));
}

LocateResult TriangleLocator::LocateBruteForce(const Eigen::Vector3d& direction) const {
  Eigen::Vector3d p;
  LocateResult r = Prelude(direction, &p);
  if (r.status != LocateStatus::kOutsideLayout) return r;
  double best = -std::numeric_limits<double>::infinity();
  mesh::TriangleId best_t = -1;
  const double* pp = p.data();
  const int nt = num_triangles();
  for (mesh::TriangleId t = 0; t < nt; ++t) {
    const double m = normals_[t].Margin(pp);
    if (m > best) best = m, best_t = t;
  }
  if (best >= -options_.edge_tolerance) {
    r.status = LocateStatus::kInside;
    r.triangle = best_t;
    r.margin = best;
    return r;
  }
  for (const RimEdge& e : rim_edges_) {
    if (InRimSliver(e, p)) {
      r.status = LocateStatus::kRimSliver;
      r.triangle = e.triangle;
      r.margin = Margin(e.triangle, p);
      return r;
    }
  }
  return r;
}

}  // namespace fastcal::interp
