// The query's strokes and rates (QueryAxisInto, QueryRateInto) of all three methods,
// bit for bit against a straightforward scalar reference of the same formulas
// (interp/interpolator.h, docs/interpolation.md): the spline moments recomputed from
// CorrectedStrokes by the Thomas algorithm, S_G and the membership of every node at the
// apex and at the six nodes, the edge model's gain, steps (every actuator, no list) and
// released branches, summed in the order the query documents. At standard paraboloids
// (vertices and midpoints) at knots and between them, on triangle edges, inside
// triangles, with and without rates. The database has a known edge model (gains, steps)
// and released branches, so that every term of the edge-model method is exercised.
#include "interp/edge_model.h"
#include "interp/interpolator.h"
#include "interp/shape_functions.h"

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "tests/synthetic_database.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>
#include <vector>

namespace fastcal::interp {
namespace {

namespace fs = std::filesystem;

// Strokes S0 + (1 + kappa) S_G + H (step varying along the edge) + a smooth rest, and for
// 30 actuators a released branch max(d, 0) of a gap linear in the apex (held where d < 0).
SyntheticDb MakeEdgeDb(const std::string& name) {
  SyntheticDb s = MakeSynthetic(name);
  database::DatabaseHeader& h = s.header;
  h.layout = mesh::SmallLayout(30.0, 15.0, 12.4, 4);
  h.layout_sha256 = database::LayoutHash(h.layout, h.temperatures_c);
  const int na = 2226, np = static_cast<int>(h.layout.points.size());
  geometry::ParaboloidParams pp;
  std::vector<Eigen::Vector3d> base(na);
  for (int a = 0; a < na; ++a)
    base[a] = Eigen::Vector3d(h.node_positions_m[3 * a], h.node_positions_m[3 * a + 1], h.node_positions_m[3 * a + 2]);
  const Eigen::Vector3d centre = geometry::AxisFromPointing(30.0, 15.0);
  std::vector<Eigen::Vector3d> grad(na, Eigen::Vector3d::Zero());
  for (int i = 0; i < 30; ++i) {
    const double ang = 0.9 * i;
    grad[1100 + 23 * i] = 0.4 * (std::cos(ang) * centre.unitOrthogonal() + std::sin(ang) * centre.cross(centre.unitOrthogonal()));
  }
  s.entries.clear();
  for (int t = 0; t < 4; ++t)
    for (int p = 0; p < np; ++p) {
      database::EntryRecord e;
      e.t_index = t, e.p_index = p, e.status = database::EntryStatus::kConverged;
      e.actuator_status.assign(na, 0);
      const Eigen::Vector3d& axis = h.layout.points[p].direction;
      const double t_c = h.temperatures_c[t];
      const geometry::Paraboloid para(pp, axis);
      std::vector<double> sg(na);
      geometry::GeometricStrokes(para, base, sg.data());
      e.strokes_m.resize(na);
      for (int a = 0; a < na; ++a) {
        const double kappa = 0.02 + 0.5 * (0.5 + 0.5 * std::sin(0.7 * a));
        const bool in = para.InAperture(base[a]);
        double v = h.s0_m[a] + (1 + kappa) * sg[a] + (in ? -1e-3 * (1 + std::cos(0.3 * a)) + 2e-3 * std::sin(1.3 * a) * axis.x() : 0.0) +
                   1e-3 * (std::sin(0.01 * a) * axis.x() + 3 * axis.y() * axis.y() + 0.1 * t_c * axis.z());
        if (grad[a] != Eigen::Vector3d::Zero()) {
          const double d = grad[a].dot(axis - centre) + 1e-5 * t_c;
          v += std::max(d, 0.0);
          if (d < 0) e.actuator_status[a] = 1;  // held at the minimum tension
        }
        e.strokes_m[a] = v;
      }
      s.entries.push_back(e);
    }
  database::WriteDatabase(s.path, h, s.entries);
  return s;
}

// The reference: the query's formulas written out per actuator, from the public state.
class Reference {
 public:
  explicit Reference(const Interpolator& ip) : ip_(ip), h_(ip.header()) {
    na_ = ip.num_actuators();
    nt_ = static_cast<int>(h_.temperatures_c.size());
    np_ = static_cast<int>(h_.layout.points.size());
    para_.sphere_radius_m = h_.sphere_radius_m;
    para_.convention = h_.paraboloid_convention == "cumcm" ? geometry::ParaboloidConvention::kCumcm : geometry::ParaboloidConvention::kFast;
    para_.focal_ratio = h_.focal_ratio;
    para_.cumcm_focal_fraction = h_.cumcm_focal_fraction;
    para_.aperture_diameter_m = h_.aperture_diameter_m;
    rim_cos_ = geometry::Paraboloid(para_, Eigen::Vector3d(0, 0, -1)).rim_cos();
    for (int a = 0; a < na_; ++a)
      dirs_.push_back(
          Eigen::Vector3d(h_.node_positions_m[3 * a], h_.node_positions_m[3 * a + 1], h_.node_positions_m[3 * a + 2]).normalized());
    sc_.resize(static_cast<size_t>(nt_) * np_ * na_);
    sg_.resize(static_cast<size_t>(np_) * na_);
    in_.resize(static_cast<size_t>(np_) * na_);
    for (int p = 0; p < np_; ++p) {
      ip.GeometricStrokes(h_.layout.points[p].direction, &sg_[static_cast<size_t>(p) * na_]);
      const geometry::Paraboloid pk(para_, h_.layout.points[p].direction);
      for (int a = 0; a < na_; ++a) in_[static_cast<size_t>(p) * na_ + a] = Cos(pk.axis(), a) >= pk.rim_cos();
      for (int t = 0; t < nt_; ++t) ip.CorrectedStrokes(t, p, &sc_[(static_cast<size_t>(t) * np_ + p) * na_]);
    }
    // Natural-spline moments (Thomas algorithm, the open's operations), in float.
    m_.assign(sc_.size(), 0.0f);
    const auto& tk = h_.temperatures_c;
    const int n = nt_ - 2;
    std::vector<double> cp(std::max(n, 0)), den(std::max(n, 0));
    for (int k = 0; k < n; ++k) {
      const double hl = tk[k + 1] - tk[k], hr = tk[k + 2] - tk[k + 1];
      den[k] = 2 * (hl + hr) - (k > 0 ? hl * cp[k - 1] : 0.0);
      cp[k] = hr / den[k];
    }
    for (int p = 0; p < np_; ++p)
      for (int a = 0; a < na_; ++a) {
        std::vector<double> m(std::max(n, 0));
        for (int k = 0; k < n; ++k) {
          const int j = k + 1;
          const double hl = tk[j] - tk[j - 1], hr = tk[j + 1] - tk[j];
          const double inv = 1.0 / den[k], six_hr = 6.0 / hr, six_hl = 6.0 / hl;
          const double yl = Sc(j - 1, p, a), yc = Sc(j, p, a), yr = Sc(j + 1, p, a);
          m[k] = k == 0 ? ((yr - yc) * six_hr - (yc - yl) * six_hl) * inv : ((yr - yc) * six_hr - (yc - yl) * six_hl - hl * m[k - 1]) * inv;
        }
        for (int k = n - 2; k >= 0; --k) m[k] -= cp[k] * m[k + 1];
        for (int k = 0; k < n; ++k) m_[(static_cast<size_t>(k + 1) * np_ + p) * na_ + a] = static_cast<float>(m[k]);
      }
  }

  // The strokes s and (if v) rates of `method` at `axis`, T, with the triangle and
  // weights of the query's result r. Returns the number of actuators given a non-zero
  // step term plus the released records visited (edge model; 0 for the others).
  int Query(const Eigen::Vector3d& axis, const Eigen::Vector3d& axis_rate, double t_c, double t_rate, Method method, const QueryResult& r,
            bool rate, std::vector<double>* s, std::vector<double>* v) const {
    s->assign(na_, 0.0);
    v->assign(na_, 0.0);
    int terms = 0;
    const double len = axis.norm();
    const Eigen::Vector3d n = rate ? Eigen::Vector3d(axis / len) : axis.normalized();
    const Eigen::Vector3d dn = rate ? Eigen::Vector3d((axis_rate - n * n.dot(axis_rate)) / len) : Eigen::Vector3d::Zero();
    std::array<double, 6> dw{};
    Eigen::Vector3d dlam = Eigen::Vector3d::Zero();
    if (rate) {
      const auto& L = h_.layout;
      const Eigen::Vector3d &v1 = L.NodeDirection(r.triangle, 0), &v2 = L.NodeDirection(r.triangle, 1),
                            &v3 = L.NodeDirection(r.triangle, 2);
      const Eigen::Vector3d c[3] = {v2.cross(v3), v3.cross(v1), v1.cross(v2)};
      const Eigen::Vector3d vol(n.dot(c[0]), n.dot(c[1]), n.dot(c[2])), dvol(dn.dot(c[0]), dn.dot(c[1]), dn.dot(c[2]));
      const double sum = vol.sum(), dsum = dvol.sum();
      const Eigen::Vector3d lam = vol / sum;
      dlam = (dvol - lam * dsum) / sum;
      dw = {(4 * lam[0] - 1) * dlam[0],
            (4 * lam[1] - 1) * dlam[1],
            (4 * lam[2] - 1) * dlam[2],
            4 * (lam[0] * dlam[1] + lam[1] * dlam[0]),
            4 * (lam[1] * dlam[2] + lam[2] * dlam[1]),
            4 * (lam[2] * dlam[0] + lam[0] * dlam[2])};
    }
    const std::array<double, 6>& w = r.spatial_weights;
    const std::vector<double>& s0 = h_.s0_m;
    const geometry::Paraboloid para(para_, n);
    const EdgeModel* em = method == Method::kEdgeModel ? &ip_.edge_model() : nullptr;
    for (int a = 0; a < na_; ++a) {
      const double c = Cos(para.axis(), a), dc = dirs_[a].x() * dn.x() + dirs_[a].y() * dn.y() + dirs_[a].z() * dn.z();
      const bool in = c >= para.rim_cos();
      double& sa = (*s)[a];
      double& va = (*v)[a];
      if (method == Method::kImproved) {
        sa = (in ? para.sphere_radius_m() - para.Rho(c) : 0.0) + s0[a];
        va = in ? -para.RhoPrime(c) * dc : 0.0;
      } else if (method == Method::kInitial) {
        sa = s0[a];
        for (int k = 0; k < 6; ++k) sa += w[k] * Sg(r.point_ids[k], a), va += dw[k] * Sg(r.point_ids[k], a);
      } else {
        const double g = in ? -para.Deviation(c) : 0.0;
        sa = s0[a] + g + static_cast<double>(static_cast<float>(em->kappa[a] * g));
        va = in ? -(1.0 + em->kappa[a]) * para.RhoPrime(c) * dc : 0.0;
        // The steps, for every actuator whose membership at the apex is not that of all six nodes.
        const int hp = c >= rim_cos_;
        int n_in = 0;
        for (int k = 0; k < 6; ++k) n_in += In(r.point_ids[k], a);
        const int tm = n_in == 0 ? 0 : n_in == 6 ? 1 : 2;
        if (hp != tm) {
          double acc = 0, dacc = 0;
          for (int k = 0; k < 6; ++k) {
            const double st = em->step_m[static_cast<size_t>(r.point_ids[k]) * na_ + a];
            acc += w[k] * (hp - In(r.point_ids[k], a)) * st;
            dacc += dw[k] * (hp - In(r.point_ids[k], a)) * st;
          }
          sa += acc;
          va += dacc;
          terms += acc != 0;
        }
      }
    }
    // The spline factors and their rates.
    const auto& tk = h_.temperatures_c;
    int j = 0;
    while (j + 2 < nt_ && t_c > tk[j + 1]) ++j;
    const int j1 = std::min(j + 1, nt_ - 1);
    double hh = 1, fa = 1;
    if (nt_ >= 2) hh = tk[j1] - tk[j], fa = (tk[j1] - t_c) / hh;
    const double fb = 1.0 - fa, ca = (fa * fa * fa - fa) * hh * hh / 6, cb = (fb * fb * fb - fb) * hh * hh / 6;
    const double tr = rate && nt_ >= 2 ? t_rate : 0.0;
    const double dfa = -tr / hh, dfb = tr / hh, dca = -(3 * fa * fa - 1) * hh / 6 * tr, dcb = (3 * fb * fb - 1) * hh / 6 * tr;
    for (int k = 0; k < 6; ++k) {
      const int p = r.point_ids[k];
      const double wa = w[k] * fa, wb = w[k] * fb, wca = w[k] * ca, wcb = w[k] * cb;
      const double a0 = dw[k] * fa + w[k] * dfa, a1 = dw[k] * fb + w[k] * dfb, b0 = dw[k] * ca + w[k] * dca, b1 = dw[k] * cb + w[k] * dcb;
      for (int a = 0; a < na_; ++a) {
        const double p0 = Sc(j, p, a), p1 = Sc(j1, p, a), q0 = M(j, p, a), q1 = M(j1, p, a);
        if (method == Method::kEdgeModel) {
          const double e = static_cast<float>(ip_.edge_model().kappa[a] * Sg(p, a));
          if (w[k] != 0.0) (*s)[a] += wa * p0 + wb * p1 + wca * q0 + wcb * q1 - w[k] * e;
          if (rate) (*v)[a] += a0 * p0 + a1 * p1 + b0 * q0 + b1 * q1 - dw[k] * e;
        } else {
          if (w[k] != 0.0) (*s)[a] += wa * p0 + wb * p1 + wca * q0 + wcb * q1;
          if (rate) (*v)[a] += a0 * p0 + a1 * p1 + b0 * q0 + b1 * q1;
        }
      }
    }
    if (method != Method::kEdgeModel) return terms;
    // The released branches, linear in T between the knots.
    const ReleasedBranches& rb = ip_.released_branches();
    if (rb.tri_begin.empty() || rb.tri_begin[r.triangle] == rb.tri_begin[r.triangle + 1]) return terms;
    const Eigen::Vector3d L = TriangleAreaCoordinates(h_.layout, r.triangle, axis);
    const Eigen::Vector3d dL = rate ? dlam : Eigen::Vector3d::Zero();
    std::array<double, 6> pw, dpw;
    PiecewiseLinearWeights(L, dL, &pw, rate ? &dpw : nullptr);
    const std::array<double, 6> dqw = {(4 * L[0] - 1) * dL[0],
                                       (4 * L[1] - 1) * dL[1],
                                       (4 * L[2] - 1) * dL[2],
                                       4 * (L[0] * dL[1] + L[1] * dL[0]),
                                       4 * (L[1] * dL[2] + L[2] * dL[1]),
                                       4 * (L[2] * dL[0] + L[0] * dL[2])};
    const EdgeModelOptions o;
    for (int rec = rb.tri_begin[r.triangle]; rec < rb.tri_begin[r.triangle + 1]; ++rec) {
      const int a = rb.actuator[rec];
      const double* g = rb.gap_m.data() + static_cast<size_t>(rec) * nt_ * 6;
      double dc0 = 0, dc1 = 0;
      const double c0 =
          ReleasedCorrection(g + j * 6, rb.sign[rec], pw, w, &dpw, &dqw, o.released_choice, o.released_switch_width, rate ? &dc0 : nullptr);
      const double c1 = j1 == j ? c0
                                : ReleasedCorrection(g + j1 * 6, rb.sign[rec], pw, w, &dpw, &dqw, o.released_choice,
                                                     o.released_switch_width, rate ? &dc1 : nullptr);
      if (j1 == j) dc1 = dc0;
      (*s)[a] += fa * c0 + fb * c1;
      if (rate) (*v)[a] += fa * dc0 + fb * dc1 + dfa * c0 + dfb * c1;
      ++terms;
    }
    return terms;
  }

 private:
  double Cos(const Eigen::Vector3d& n, int a) const { return dirs_[a].x() * n.x() + dirs_[a].y() * n.y() + dirs_[a].z() * n.z(); }
  double Sc(int t, int p, int a) const { return sc_[(static_cast<size_t>(t) * np_ + p) * na_ + a]; }
  double M(int t, int p, int a) const { return m_[(static_cast<size_t>(t) * np_ + p) * na_ + a]; }
  double Sg(int p, int a) const { return sg_[static_cast<size_t>(p) * na_ + a]; }
  int In(int p, int a) const { return in_[static_cast<size_t>(p) * na_ + a]; }

  const Interpolator& ip_;
  const database::DatabaseHeader& h_;
  int na_ = 0, nt_ = 0, np_ = 0;
  geometry::ParaboloidParams para_;
  double rim_cos_ = 0;
  std::vector<Eigen::Vector3d> dirs_;
  std::vector<double> sc_, sg_;
  std::vector<float> m_;
  std::vector<std::uint8_t> in_;
};

bool SameBits(const double* x, const std::vector<double>& y) { return std::memcmp(x, y.data(), y.size() * sizeof(double)) == 0; }

TEST(InterpQueryReference, StrokesAndRatesAreTheFormulasBitForBit) {
  const SyntheticDb db = MakeEdgeDb("qref");
  const auto ip = Interpolator::Open(db.path);
  const EdgeModelSummary& es = ip->edge_model().summary;
  std::printf("%s\n", es.BriefReport().c_str());
  ASSERT_GT(es.fitted, 300);
  ASSERT_GT(es.released_records, 10);
  const Reference ref(*ip);
  const auto& L = db.header.layout;
  const auto& tk = db.header.temperatures_c;
  struct Apex {
    Eigen::Vector3d axis;
    double t_c;
    const char* kind;
  };
  std::vector<Apex> apexes;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(0, 1);
  for (size_t p = 0; p < L.points.size(); p += 3) {
    apexes.push_back({L.points[p].direction, tk[p % tk.size()], "standard paraboloid at a knot"});
    apexes.push_back({L.points[p].direction, tk[0] + (tk.back() - tk[0]) * u(rng), "standard paraboloid between knots"});
  }
  for (size_t t = 0; t < L.triangles.size(); t += 2)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = L.points[L.triangles[t][k]].direction, b = L.points[L.triangles[t][(k + 1) % 3]].direction;
      apexes.push_back({(a + u(rng) * (b - a)).normalized(), tk[0] + (tk.back() - tk[0]) * u(rng), "triangle edge"});
    }
  for (int k = 0; k < 300; ++k) {
    double l1 = u(rng), l2 = u(rng);
    if (l1 + l2 > 1) l1 = 1 - l1, l2 = 1 - l2;
    const int t = static_cast<int>(u(rng) * L.triangles.size()) % static_cast<int>(L.triangles.size());
    const Eigen::Vector3d x = l1 * L.NodeDirection(t, 0) + l2 * L.NodeDirection(t, 1) + (1 - l1 - l2) * L.NodeDirection(t, 2);
    apexes.push_back(
        {2.5 * x, k % 4 == 0 ? tk[k % tk.size()] : tk[0] + (tk.back() - tk[0]) * u(rng), "inside a triangle (axis of length != 1)"});
  }
  int compared = 0, differ_s = 0, differ_rs = 0, differ_v = 0, steps_seen = 0;
  QueryResult r, rr;
  Eigen::VectorXd rate;
  std::vector<double> s, v, sr, vr;
  for (const Method m : {Method::kInitial, Method::kImproved, Method::kEdgeModel})
    for (size_t i = 0; i < apexes.size(); ++i) {
      const Apex& x = apexes[i];
      ip->QueryAxisInto(x.axis, x.t_c, m, &r);
      if (!r.ok()) continue;
      // Rates: none (a zero axis rate and temperature rate), and a motion with a drift.
      const Eigen::Vector3d dp = i % 3 == 0
                                     ? Eigen::Vector3d::Zero()
                                     : Eigen::Vector3d(1e-4 * x.axis.unitOrthogonal() + 0.5e-4 * x.axis.cross(x.axis.unitOrthogonal()));
      const double dt = i % 3 == 0 ? 0.0 : 1e-3;
      ip->QueryRateInto(x.axis, dp, x.t_c, dt, m, &rr, &rate);
      ASSERT_TRUE(rr.ok());
      steps_seen += ref.Query(x.axis, dp, x.t_c, dt, m, r, false, &s, &v);
      ref.Query(x.axis, dp, x.t_c, dt, m, rr, true, &sr, &vr);
      ++compared;
      if (!SameBits(r.strokes_m.data(), s) && ++differ_s <= 5)
        ADD_FAILURE() << MethodName(m) << " strokes differ at " << x.kind << " " << i;
      if (!SameBits(rr.strokes_m.data(), sr) && ++differ_rs <= 5)
        ADD_FAILURE() << MethodName(m) << " QueryRateInto strokes differ at " << x.kind << " " << i;
      if (!SameBits(rate.data(), vr) && ++differ_v <= 5) ADD_FAILURE() << MethodName(m) << " rates differ at " << x.kind << " " << i;
    }
  std::printf(
      "%d (apex, method) pairs compared bit for bit (edge model: %d step terms and released records): strokes %d, "
      "QueryRateInto strokes %d, rates %d differ\n",
      compared, steps_seen, differ_s, differ_rs, differ_v);
  EXPECT_GT(compared, 1500);
  EXPECT_EQ(differ_s + differ_rs + differ_v, 0);
  EXPECT_GT(steps_seen, 1000);
  fs::remove(db.path);
}

}  // namespace
}  // namespace fastcal::interp
