#include "mesh/layout_generator.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <numeric>
#include <set>
#include <stdexcept>
#include <utility>

#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"
#include "mesh/layout_validation.h"

namespace fastcal::mesh {
namespace {
// Relaxation (DistMesh, Persson & Strang 2004): repulsive-only springs of
// rest length kRestScale × the ideal edge, so the vertices spread to fill
// the cap evenly against the fixed rim.
constexpr double kRestScale = 1.2;
// Interior vertices are kept this fraction of an ideal edge inside the rim.
constexpr double kRimClearance = 0.3;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

// Appends triangle (a, b, c) with counterclockwise orientation seen from
// outside the sphere.
void AddOriented(const std::vector<Eigen::Vector3d>& v, PointId a, PointId b, PointId c, std::vector<TriangleNodes>* tris) {
  if (v[a].dot(v[b].cross(v[c])) < 0.0) std::swap(b, c);
  tris->push_back({a, b, c, -1, -1, -1});
}

// Stitches ring A (inner) to ring B (outer); both are lists of vertex ids in
// increasing azimuth. Shortest-diagonal rule; produces |A| + |B| triangles.
void StitchRings(const std::vector<Eigen::Vector3d>& v, const std::vector<PointId>& ring_a, const std::vector<PointId>& ring_b,
                 std::vector<TriangleNodes>* tris) {
  const int na = static_cast<int>(ring_a.size());
  const int nb = static_cast<int>(ring_b.size());
  // Start B at the vertex nearest to A's first vertex.
  int j0 = 0;
  double best = 1e300;
  for (int j = 0; j < nb; ++j) {
    const double d = geometry::CentralAngle(v[ring_a[0]], v[ring_b[j]]);
    if (d < best) best = d, j0 = j;
  }
  int i = 0, j = 0;  // steps taken on A and on B
  while (i < na || j < nb) {
    const PointId a0 = ring_a[i % na], a1 = ring_a[(i + 1) % na];
    const PointId b0 = ring_b[(j0 + j) % nb], b1 = ring_b[(j0 + j + 1) % nb];
    bool advance_a;
    if (i == na) {
      advance_a = false;
    } else if (j == nb) {
      advance_a = true;
    } else {
      advance_a = geometry::CentralAngle(v[a1], v[b0]) <= geometry::CentralAngle(v[a0], v[b1]);
    }
    if (advance_a) {
      AddOriented(v, a0, a1, b0, tris);
      ++i;
    } else {
      AddOriented(v, a0, b1, b0, tris);
      ++j;
    }
  }
}

}  // namespace

bool CapLayoutOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(trajectory_radius_m > 0.0) || !std::isfinite(trajectory_radius_m))
    return fail("trajectory_radius_m must be finite and > 0, got " + std::to_string(trajectory_radius_m));
  if (!(cap_zenith_deg > 0.0 && cap_zenith_deg < 90.0))
    return fail("cap_zenith_deg must be in (0, 90), got " + std::to_string(cap_zenith_deg));
  const double cap_arc_m = cap_zenith_deg * kDegToRad * trajectory_radius_m;
  if ((num_vertices == 0 || num_rim_vertices == 0) && !(edge_length_m > 0.0 && edge_length_m <= 0.5 * cap_arc_m))
    return fail("edge_length_m must be in (0, " + std::to_string(0.5 * cap_arc_m) + "] (half the cap's arc radius), got " +
                std::to_string(edge_length_m));
  if (num_rim_vertices != 0 && (num_rim_vertices < 6 || num_rim_vertices > 1000000))
    return fail("num_rim_vertices must be 0 or in [6, 1e6], got " + std::to_string(num_rim_vertices));
  if (num_vertices < 0 || num_vertices > 1000000) return fail("num_vertices must be in [0, 1e6], got " + std::to_string(num_vertices));
  if (num_vertices != 0 && num_rim_vertices != 0 && num_vertices < num_rim_vertices + 4)
    return fail("num_vertices (" + std::to_string(num_vertices) +
                ") must be >= num_rim_vertices + 4 = " + std::to_string(num_rim_vertices + 4));
  if (relaxation_iterations < 0 || relaxation_iterations > 100000)
    return fail("relaxation_iterations must be in [0, 100000], got " + std::to_string(relaxation_iterations));
  return true;
}

std::string CapLayoutSummary::BriefReport() const {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "cap layout: V = %d (rim %d), %zu initial rings, %d relaxation "
                "sweeps, %d flips (last move %.3g m)\n",
                num_vertices, num_rim_vertices, ring_counts.size(), relaxation_iterations, num_flips, last_relaxation_move_m);
  return buf + stats.Report();
}

void AddEdgeMidpoints(Layout* layout) {
  std::map<std::pair<PointId, PointId>, PointId> mid;
  for (TriangleNodes& t : layout->triangles) {
    for (int k = 0; k < 3; ++k) {
      PointId a = t[k], b = t[(k + 1) % 3];
      if (a > b) std::swap(a, b);
      auto it = mid.find({a, b});
      if (it == mid.end()) {
        const PointId id = static_cast<PointId>(layout->points.size());
        layout->points.push_back(
            Layout::PointFromDirection(geometry::ArcMidpoint(layout->points[a].direction, layout->points[b].direction)));
        it = mid.emplace(std::make_pair(a, b), id).first;
      }
      t[3 + k] = it->second;
    }
  }
}

namespace {

// One pass of spherical Delaunay flips over the interior edges; a triangle
// takes part in at most one flip per pass. Returns the number of flips.
int DelaunayFlipPass(const std::vector<Eigen::Vector3d>& v, std::vector<TriangleNodes>* tris) {
  struct HalfEdge {
    std::uint64_t key;  // (min << 32) | max
    int t, k;
    bool operator<(const HalfEdge& o) const { return key != o.key ? key < o.key : t < o.t; }
  };
  auto key = [](PointId a, PointId b) {
    return (static_cast<std::uint64_t>(std::min(a, b)) << 32) | static_cast<std::uint32_t>(std::max(a, b));
  };
  const int nt = static_cast<int>(tris->size());
  std::vector<HalfEdge> he;
  he.reserve(3 * nt);
  std::vector<std::vector<PointId>> adj(v.size());
  for (int t = 0; t < nt; ++t) {
    for (int k = 0; k < 3; ++k) {
      const PointId a = (*tris)[t][k], b = (*tris)[t][(k + 1) % 3];
      he.push_back({key(a, b), t, k});
      adj[a].push_back(b);
    }
  }
  std::sort(he.begin(), he.end());
  auto connected = [&](PointId c, PointId d) { return std::find(adj[c].begin(), adj[c].end(), d) != adj[c].end(); };
  std::vector<char> touched(nt, 0);
  int flips = 0;
  for (std::size_t i = 0; i + 1 < he.size(); ++i) {
    if (he[i].key != he[i + 1].key) continue;  // boundary edge
    const int t1 = he[i].t, t2 = he[i + 1].t;
    ++i;
    if (touched[t1] || touched[t2]) continue;
    const int k1 = he[i - 1].k, k2 = he[i].k;
    const PointId a = (*tris)[t1][k1], b = (*tris)[t1][(k1 + 1) % 3];
    const PointId c = (*tris)[t1][(k1 + 2) % 3];
    const PointId d = (*tris)[t2][(k2 + 2) % 3];
    if (c == d || connected(c, d) || connected(d, c)) continue;
    // Spherical Delaunay (= convex hull) test: flip when d lies strictly
    // inside the circumcircle of (a, b, c), i.e. beyond its plane.
    const Eigen::Vector3d n = (v[b] - v[a]).cross(v[c] - v[a]);
    const Eigen::Vector3d ad = v[d] - v[a];
    if (!(ad.dot(n) > 1e-12 * n.norm() * ad.norm())) continue;
    // t1 = (a, b, c), t2 = (b, a, d); quad a, d, b, c counterclockwise.
    if (v[a].dot(v[d].cross(v[c])) <= 0.0 || v[d].dot(v[b].cross(v[c])) <= 0.0) continue;
    (*tris)[t1] = {a, d, c, -1, -1, -1};
    (*tris)[t2] = {d, b, c, -1, -1, -1};
    touched[t1] = touched[t2] = 1;
    auto erase = [&](PointId x, PointId y) {
      auto& l = adj[x];
      auto it = std::find(l.begin(), l.end(), y);
      if (it != l.end()) l.erase(it);
    };
    erase(a, b);
    erase(b, a);
    adj[c].push_back(d);
    ++flips;
  }
  return flips;
}

}  // namespace

Layout GenerateCapLayout(const CapLayoutOptions& options, CapLayoutSummary* summary) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("CapLayoutOptions: " + why);
  const double cap_rad = options.cap_zenith_deg * kDegToRad;
  const double cap_area = geometry::CapArea(options.cap_zenith_deg);
  const double h = options.edge_length_m / options.trajectory_radius_m;
  int nb = options.num_rim_vertices;
  if (nb == 0) nb = std::max(6, static_cast<int>(std::lround(2.0 * kPi * std::sin(cap_rad) / h)));
  int nv = options.num_vertices;
  if (nv == 0) {
    const double t = cap_area / (std::sqrt(3.0) / 4.0 * h * h);
    nv = std::max(nb + 4, static_cast<int>(std::lround((t + nb) / 2.0 + 1.0)));
  }
  if (nv < nb + 4) throw std::invalid_argument("CapLayoutOptions: derived num_vertices " + std::to_string(nv) + " < num_rim_vertices + 4");
  const int n_interior = nv - 1 - nb;
  const int n_tri = 2 * nv - 2 - nb;
  // Ideal equilateral edge for this triangle count, and ring spacing.
  const double a_ideal = std::sqrt(cap_area / (std::sqrt(3.0) / 4.0 * n_tri));
  int n = std::max(2, static_cast<int>(std::lround(cap_rad / (a_ideal * std::sqrt(3.0) / 2.0))));
  n = std::min(n, 1 + n_interior / 3);  // at least 3 vertices per interior ring
  n = std::max(n, 2);
  const double delta = cap_rad / n;

  // Interior ring counts ∝ sin(kΔ), largest-remainder rounding, ≥ 3 each;
  // the first ring gets 6 (a hexagon around the apex) when there is room.
  std::vector<int> counts(n - 1, 3);
  {
    std::vector<double> w(n - 1);
    double wsum = 0.0;
    for (int k = 1; k < n; ++k) wsum += (w[k - 1] = std::sin(k * delta));
    if (n > 2 && n_interior - 3 * (n - 1) >= 3) {
      counts[0] = 6;
      wsum -= w[0];
      w[0] = 0.0;
    }
    const int extra = n_interior - std::accumulate(counts.begin(), counts.end(), 0);
    std::vector<std::pair<double, int>> rem;
    int given = 0;
    for (int k = 0; k < n - 1; ++k) {
      const double share = extra * w[k] / wsum;
      const int whole = static_cast<int>(std::floor(share));
      counts[k] += whole;
      given += whole;
      rem.push_back({share - whole, k});
    }
    std::sort(rem.begin(), rem.end(), [](auto& x, auto& y) { return x.first != y.first ? x.first > y.first : x.second < y.second; });
    for (int i = 0; i < extra - given; ++i) ++counts[rem[i].second];
  }
  counts.push_back(nb);

  std::vector<Eigen::Vector3d> v;
  std::vector<std::vector<PointId>> rings;
  v.emplace_back(0.0, 0.0, -1.0);
  rings.push_back({0});
  for (int k = 1; k <= n; ++k) {
    const int nk = counts[k - 1];
    const double phase = (k % 2) * kPi / nk;  // stagger successive rings
    std::vector<PointId> ring;
    for (int i = 0; i < nk; ++i) {
      const double az_deg = (phase + 2.0 * kPi * i / nk) / kDegToRad;
      const double zen_deg = (k == n) ? options.cap_zenith_deg : k * delta / kDegToRad;
      ring.push_back(static_cast<PointId>(v.size()));
      v.push_back(geometry::DirectionFromAzZen(az_deg, zen_deg));
    }
    rings.push_back(ring);
  }
  std::vector<TriangleNodes> tris;
  for (std::size_t i = 0; i < rings[1].size(); ++i) AddOriented(v, 0, rings[1][i], rings[1][(i + 1) % rings[1].size()], &tris);
  for (int k = 1; k < n; ++k) StitchRings(v, rings[k], rings[k + 1], &tris);

  // Relaxation of the interior vertices, alternating with Delaunay flips.
  const double max_interior_zenith_deg = options.cap_zenith_deg - kRimClearance * a_ideal / kDegToRad;
  const PointId first_rim = rings[n][0];
  int flips = 0;
  double last_move = 0.0;
  // Plain arrays in the hot loop (fast in unoptimised builds too).
  const std::size_t nv_all = v.size();
  std::vector<double> pos(3 * nv_all), force(3 * nv_all);
  std::vector<std::pair<PointId, PointId>> edges;
  const double rest = kRestScale * a_ideal;
  const double max_interior_minus_z = std::cos(max_interior_zenith_deg * kDegToRad);
  for (std::size_t p = 0; p < nv_all; ++p)
    for (int c = 0; c < 3; ++c) pos[3 * p + c] = v[p][c];
  for (int it = 0; it < options.relaxation_iterations; ++it) {
    if (it % 10 == 0) {  // flips on the current positions, then edge list
      for (std::size_t p = 0; p < nv_all; ++p) v[p] = Eigen::Vector3d(pos[3 * p], pos[3 * p + 1], pos[3 * p + 2]);
      for (int pass = 0; pass < 50; ++pass) {
        const int f = DelaunayFlipPass(v, &tris);
        flips += f;
        if (f == 0) break;
      }
      edges.clear();
      for (const TriangleNodes& t : tris)
        for (int k = 0; k < 3; ++k)
          if (t[k] < t[(k + 1) % 3]) edges.emplace_back(t[k], t[(k + 1) % 3]);
      // An interior edge appears once in each direction, so (low, high)
      // lists it once; boundary edges (rim to rim) may be missed, but both
      // their ends are fixed anyway.
    }
    std::fill(force.begin(), force.end(), 0.0);
    for (const auto& [p, q] : edges) {
      const double dx = pos[3 * q] - pos[3 * p], dy = pos[3 * q + 1] - pos[3 * p + 1], dz = pos[3 * q + 2] - pos[3 * p + 2];
      const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
      // Repulsive only: an edge shorter than the rest length pushes.
      if (len >= rest) continue;
      const double g = (len - rest) / len;
      force[3 * p] += g * dx, force[3 * p + 1] += g * dy, force[3 * p + 2] += g * dz;
      force[3 * q] -= g * dx, force[3 * q + 1] -= g * dy, force[3 * q + 2] -= g * dz;
    }
    // Step decays linearly from 0.2 to 0.02 so that the vertices settle
    // (repulsive springs alone keep jittering at a fixed step).
    const double step = 0.2 - 0.18 * it / std::max(1, options.relaxation_iterations - 1);
    last_move = 0.0;
    for (PointId p = 1; p < first_rim; ++p) {
      double* x = &pos[3 * p];
      const double* f = &force[3 * p];
      const double radial = f[0] * x[0] + f[1] * x[1] + f[2] * x[2];
      double nx = x[0] + step * (f[0] - radial * x[0]);  // tangential step
      double ny = x[1] + step * (f[1] - radial * x[1]);
      double nz = x[2] + step * (f[2] - radial * x[2]);
      const double norm = std::sqrt(nx * nx + ny * ny + nz * nz);
      nx /= norm, ny /= norm, nz /= norm;
      if (-nz < max_interior_minus_z) {  // too close to the rim: clamp
        const Eigen::Vector3d c =
            geometry::DirectionFromAzZen(geometry::AzZenFromDirection(Eigen::Vector3d(nx, ny, nz)).azimuth_deg, max_interior_zenith_deg);
        nx = c.x(), ny = c.y(), nz = c.z();
      }
      const double mx = nx - x[0], my = ny - x[1], mz = nz - x[2];
      last_move = std::max(last_move, std::sqrt(mx * mx + my * my + mz * mz));
      x[0] = nx, x[1] = ny, x[2] = nz;
    }
  }
  if (options.relaxation_iterations > 0) {
    for (std::size_t p = 0; p < nv_all; ++p) v[p] = Eigen::Vector3d(pos[3 * p], pos[3 * p + 1], pos[3 * p + 2]);
  }
  if (options.relaxation_iterations > 0) {
    for (int pass = 0; pass < 50; ++pass) {
      const int f = DelaunayFlipPass(v, &tris);
      flips += f;
      if (f == 0) break;
    }
  }

  Layout layout;
  layout.trajectory_radius_m = options.trajectory_radius_m;
  layout.cap_zenith_deg = options.cap_zenith_deg;
  for (const Eigen::Vector3d& d : v) layout.points.push_back(Layout::PointFromDirection(d));
  layout.points[0].azimuth_deg = 0.0;
  layout.points[0].zenith_deg = 0.0;
  for (PointId p : rings[n]) layout.points[p].zenith_deg = options.cap_zenith_deg;
  layout.triangles = std::move(tris);
  AddEdgeMidpoints(&layout);

  // Self-check: a generator bug or an unworkable pair of counts (e.g. far
  // too few rim vertices for the interior) must not produce a layout.
  const LayoutValidationSummary check = ValidateLayout(layout);
  if (!check.ok) {
    throw std::runtime_error("GenerateCapLayout: the layout for num_vertices = " + std::to_string(nv) + ", num_rim_vertices = " +
                             std::to_string(nb) + " is not valid (rim and interior densities too different? a rim of about " +
                             std::to_string(static_cast<int>(std::lround(2.0 * kPi * std::sin(cap_rad) / a_ideal))) +
                             " vertices matches these triangles): " + check.BriefReport());
  }
  if (summary) {
    summary->validation = check;
    summary->num_vertices = nv;
    summary->num_rim_vertices = nb;
    summary->ring_counts = counts;
    summary->ring_counts.insert(summary->ring_counts.begin(), 1);
    summary->relaxation_iterations = options.relaxation_iterations;
    summary->num_flips = flips;
    summary->last_relaxation_move_m = last_move * options.trajectory_radius_m;
    summary->stats = ComputeLayoutStats(layout);
  }
  return layout;
}

Layout SmallLayout(double center_azimuth_deg, double center_zenith_deg, double edge_length_m, int n_rings, double trajectory_radius_m) {
  if (!std::isfinite(center_azimuth_deg) || !std::isfinite(center_zenith_deg))
    throw std::invalid_argument("SmallLayout: centre angles must be finite");
  if (n_rings < 1) throw std::invalid_argument("SmallLayout: n_rings must be >= 1, got " + std::to_string(n_rings));
  if (!(trajectory_radius_m > 0.0))
    throw std::invalid_argument("SmallLayout: trajectory_radius_m must be > 0, got " + std::to_string(trajectory_radius_m));
  const double h = edge_length_m / trajectory_radius_m;  // unit-sphere edge
  if (!(h > 0.0) || !(h * n_rings <= 60.0 * kDegToRad))
    throw std::invalid_argument(
        "SmallLayout: edge_length_m must be > 0 and the patch (n_rings * "
        "edge) at most 60 deg wide, got edge_length_m = " +
        std::to_string(edge_length_m));
  const Eigen::Vector3d c = geometry::DirectionFromAzZen(center_azimuth_deg, center_zenith_deg);
  // Tangent basis at c.
  Eigen::Vector3d u = Eigen::Vector3d::UnitZ().cross(c);
  if (u.norm() < 1e-9) u = Eigen::Vector3d::UnitX();
  u.normalize();
  const Eigen::Vector3d w = c.cross(u).normalized();

  Layout layout;
  layout.trajectory_radius_m = trajectory_radius_m;
  std::map<std::pair<int, int>, PointId> id;
  std::vector<Eigen::Vector3d> v;
  const int n = n_rings;
  // Lattice points ring by ring (hex distance 0, 1, …, n): the centre is 0.
  for (int ring = 0; ring <= n; ++ring) {
    for (int j = -n; j <= n; ++j) {
      for (int i = -n; i <= n; ++i) {
        if (std::max({std::abs(i), std::abs(j), std::abs(i + j)}) != ring) continue;
        const double x = (i + 0.5 * j) * h, y = (std::sqrt(3.0) / 2.0) * j * h;
        id[{i, j}] = static_cast<PointId>(v.size());
        v.push_back((c + x * u + y * w).normalized());
      }
    }
  }
  for (const Eigen::Vector3d& d : v) layout.points.push_back(Layout::PointFromDirection(d));
  auto has = [&](int i, int j) { return id.count({i, j}) > 0; };
  for (int j = -n; j <= n; ++j) {
    for (int i = -n; i <= n; ++i) {
      if (has(i, j) && has(i + 1, j) && has(i, j + 1)) AddOriented(v, id[{i, j}], id[{i + 1, j}], id[{i, j + 1}], &layout.triangles);
      if (has(i + 1, j) && has(i + 1, j + 1) && has(i, j + 1))
        AddOriented(v, id[{i + 1, j}], id[{i + 1, j + 1}], id[{i, j + 1}], &layout.triangles);
    }
  }
  AddEdgeMidpoints(&layout);
  return layout;
}

Layout SubLayout(const Layout& layout, const std::vector<TriangleId>& triangles) {
  if (triangles.empty()) throw std::invalid_argument("SubLayout: no triangles");
  Layout out;
  out.trajectory_radius_m = layout.trajectory_radius_m;
  out.cap_zenith_deg = layout.cap_zenith_deg;
  std::map<PointId, PointId> renumber;
  std::set<TriangleId> seen;
  for (const TriangleId t : triangles) {
    if (t < 0 || t >= static_cast<TriangleId>(layout.triangles.size()))
      throw std::out_of_range("SubLayout: triangle " + std::to_string(t) + " is not in the layout (0.." +
                              std::to_string(static_cast<int>(layout.triangles.size()) - 1) + ")");
    if (!seen.insert(t).second) throw std::invalid_argument("SubLayout: triangle " + std::to_string(t) + " is listed twice");
    TriangleNodes row{};
    for (int k = 0; k < 6; ++k) {
      const PointId p = layout.triangles[t][k];
      auto it = renumber.find(p);
      if (it == renumber.end()) {
        it = renumber.emplace(p, static_cast<PointId>(out.points.size())).first;
        out.points.push_back(layout.points[static_cast<std::size_t>(p)]);
      }
      row[k] = it->second;
    }
    out.triangles.push_back(row);
  }
  return out;
}

}  // namespace fastcal::mesh
