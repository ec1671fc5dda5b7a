#include "fem/elements.h"

#include <cmath>

namespace fastcal::fem {

CableResponse EvaluateCable(const Vec3& xa, const Vec3& xb, double ea_n, double l0) { return EvaluateCableChord(xb - xa, ea_n, l0); }

namespace {

// Rotation from global to local (rows are the local axes in global coordinates).
Mat3 BeamFrame(const Beam& beam, const Vec3& xi, const Vec3& xj, double* length) {
  const Vec3 d = xj - xi;
  *length = d.norm();
  const Vec3 ex = d / *length;
  Vec3 ez = beam.up - beam.up.dot(ex) * ex;
  ez.normalize();
  const Vec3 ey = ez.cross(ex);
  Mat3 r;
  r.row(0) = ex.transpose();
  r.row(1) = ey.transpose();
  r.row(2) = ez.transpose();
  return r;
}

}  // namespace

Mat12 BeamStiffness(const Beam& b, const Vec3& xi, const Vec3& xj) {
  double l = 0;
  const Mat3 r = BeamFrame(b, xi, xj, &l);
  Mat12 k = Mat12::Zero();
  const double ea = b.e_pa * b.area_m2 / l;
  const double gj = b.g_pa * b.j_m4 / l;
  // Bending in the local x-y plane (displacement v along y, rotation about z): I_y here
  // is the second moment for that plane (lateral bending, "i_y_m4").
  const double eiy = b.e_pa * b.i_y_m4, eiz = b.e_pa * b.i_z_m4;
  const double l2 = l * l, l3 = l2 * l;
  // axial: 0, 6
  k(0, 0) = k(6, 6) = ea;
  k(0, 6) = k(6, 0) = -ea;
  // torsion: 3, 9
  k(3, 3) = k(9, 9) = gj;
  k(3, 9) = k(9, 3) = -gj;
  // v (1, 7) with rz (5, 11): plane x-y, stiffness eiy
  {
    const double a = 12 * eiy / l3, c = 6 * eiy / l2, d4 = 4 * eiy / l, d2 = 2 * eiy / l;
    const int v1 = 1, t1 = 5, v2 = 7, t2 = 11;
    k(v1, v1) = a;
    k(v1, t1) = c;
    k(v1, v2) = -a;
    k(v1, t2) = c;
    k(t1, t1) = d4;
    k(t1, v2) = -c;
    k(t1, t2) = d2;
    k(v2, v2) = a;
    k(v2, t2) = -c;
    k(t2, t2) = d4;
  }
  // w (2, 8) with ry (4, 10): plane x-z, stiffness eiz; dw/dx = -ry
  {
    const double a = 12 * eiz / l3, c = 6 * eiz / l2, d4 = 4 * eiz / l, d2 = 2 * eiz / l;
    const int w1 = 2, t1 = 4, w2 = 8, t2 = 10;
    k(w1, w1) = a;
    k(w1, t1) = -c;
    k(w1, w2) = -a;
    k(w1, t2) = -c;
    k(t1, t1) = d4;
    k(t1, w2) = c;
    k(t1, t2) = d2;
    k(w2, w2) = a;
    k(w2, t2) = c;
    k(t2, t2) = d4;
  }
  k = k.selfadjointView<Eigen::Upper>();
  Mat12 t = Mat12::Zero();
  for (int blk = 0; blk < 4; ++blk) t.block<3, 3>(3 * blk, 3 * blk) = r;
  return t.transpose() * k * t;
}

Vec12 BeamThermalForce(const Beam& b, const Vec3& xi, const Vec3& xj, double delta_t_k) {
  double l = 0;
  const Mat3 r = BeamFrame(b, xi, xj, &l);
  const double n = b.e_pa * b.area_m2 * b.alpha_per_k * delta_t_k;  // push-apart force
  const Vec3 ex = r.row(0).transpose();
  Vec12 f = Vec12::Zero();
  f.segment<3>(0) = -n * ex;
  f.segment<3>(6) = n * ex;
  return f;
}

}  // namespace fastcal::fem
