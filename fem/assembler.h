// Assembly of the total potential energy, the residual R(u) = f_int(u) - f_ext and
// the consistent tangent dR/du of a Structure, on a sparsity pattern built once.
//
// Energy Pi(u) = sum of cable energies + 1/2 u^T K_lin u - u.(f_thermal_frame)
//              + u.f_initial - u.f_ext, with K_lin the frames and springs.
// R = dPi/du and the tangent is d2Pi/du2 (symmetric; positive definite whenever
// every node is held by taut cables, springs or frames).
#pragma once

#include "fem/elements.h"
#include "fem/structure.h"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace fastcal::fem {

class Assembler {
 public:
  // `structure` must be finalized and outlive the assembler.
  explicit Assembler(const Structure& structure);

  int num_dofs() const { return structure_.num_free_dofs(); }
  // Lower-triangular CSC pattern of the tangent.
  const std::vector<int>& col_ptr() const { return col_ptr_; }
  const std::vector<int>& row_idx() const { return row_idx_; }

  // Evaluates at displacement u under load case lc. Returns the energy [J]; fills
  // the residual [N] (size num_dofs) and, if tangent != nullptr, the tangent values
  // on the pattern. slack_cables, if given, receives the number of slack cables;
  // cable_slack, if given, one flag per cable (1 = slack).
  double Evaluate(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, std::vector<double>* tangent,
                  int* slack_cables = nullptr, std::vector<std::uint8_t>* cable_slack = nullptr) const;

  // The tangent in element form: each cable's 3x3 block k_bb (xx xy xz yy yz zz; the
  // cable's 6x6 tangent is [k -k; -k k]; zero when slack). With the constant frame and
  // spring part it is the tangent: it costs less to form than the assembled values and
  // multiplies a vector as fast; Assemble forms the values where a factorisation needs them.
  struct ElementTangent {
    std::vector<std::array<double, 6>> cable_k;
  };
  // As above, with the tangent in element form.
  double Evaluate(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, ElementTangent* tangent,
                  int* slack_cables = nullptr, std::vector<std::uint8_t>* cable_slack = nullptr) const;
  // Energy and residual only.
  double Evaluate(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, std::nullptr_t, int* slack_cables = nullptr,
                  std::vector<std::uint8_t>* cable_slack = nullptr) const {
    return EvaluateImpl(lc, u, residual, nullptr, nullptr, slack_cables, cable_slack);
  }
  // The values of an element-form tangent on the pattern (as Evaluate's `tangent`).
  void Assemble(const ElementTangent& tangent, std::vector<double>* values) const;
  // y = K x with K an element-form tangent.
  void TangentTimes(const ElementTangent& tangent, const Eigen::VectorXd& x, Eigen::VectorXd* y) const;

  // Global DOFs of a cable's ends (a then b, x y z each; -1 for a fixed DOF or an anchor).
  const std::array<int, 6>& CableDofs(int cable) const { return cable_dofs_[cable]; }

  // Cable ends' current positions.
  Vec3 EndPosition(const LoadCase& lc, const Eigen::VectorXd& u, int end) const;
  // A cable's current chord x_b - x_a [m], formed as (X_b - X_a) + (u_b - u_a) with the
  // reference difference X_b - X_a (an anchor's position for X_b) taken first, so that
  // its round-off is eps |chord| rather than eps |x| (|x| ~ 300 m for FAST): the
  // residual's round-off floor is then far below the force tolerance.
  Vec3 CableChord(const LoadCase& lc, const Eigen::VectorXd& u, int cable) const;

 private:
  const Structure& structure_;
  std::vector<int> col_ptr_, row_idx_;
  // Per cable: 6 global DOFs (-1 fixed or anchor), per beam: 12, per spring: 3.
  std::vector<std::array<int, 6>> cable_dofs_;
  std::vector<std::array<int, 6>> cable_dofs_padded_;  // -1 replaced by num_dofs() (TangentTimes)
  // Per cable: value index of each of the 21 local pairs p <= q of kCablePairs (the
  // stored one of (p,q), (q,p)), -1 if not stored (a fixed DOF or an anchor).
  std::vector<std::array<int, 21>> cable_pos_;
  std::vector<Vec3> cable_chord_ref_;   // X_b - X_a (node b), or -X_a (anchor b)
  std::vector<int> cable_anchor_;       // anchor of end b, or -1
  std::vector<double> linear_tangent_;  // frames and springs, on the pattern
  // Its nonzero entries, lower triangle by column (TangentTimes).
  std::vector<int> linear_col_ptr_, linear_row_idx_;
  std::vector<double> linear_values_;
  // Adds a cable's [k -k; -k k] (k6 as in ElementTangent) to tangent values on the pattern.
  void ScatterCable(int cable, const std::array<double, 6>& k6, double* values) const;
  double EvaluateImpl(const LoadCase& lc, const Eigen::VectorXd& u, Eigen::VectorXd* residual, std::vector<double>* tangent,
                      ElementTangent* element_tangent, int* slack_cables, std::vector<std::uint8_t>* cable_slack) const;
  std::vector<std::array<int, 12>> beam_dofs_;
  std::vector<Mat12> beam_k_;
  std::vector<Vec12> beam_thermal_unit_;  // thermal force per kelvin
  std::vector<std::array<int, 3>> spring_dofs_;
  Eigen::VectorXd constant_force_;  // f_initial - f_ext on the free DOFs
};

}  // namespace fastcal::fem
