// The coupled system of a virtual calibration (paper sections 3.5-3.7) with the active
// set fixed: unknowns z = (u, s), the free displacements u [m, rad] (n of them) and the
// actuator strokes s [m] (m of them), and residual F(z) = (R(u, s), c(u, s)) with
//   R  the nodal equilibrium residual [N] of the structure under the strokes s at the
//      temperature (fem::Assembler), and
//   c_i one condition per actuator, by its status in the active set:
//      kTracking        w g_i(x_i)                     (w = shape_weight_n_per_m, g the
//                                                       shape error of the target [m])
//      kMin/MaxTension  T_i - limit_i [N]              (the down cable's tension; a
//                       slack cable takes its taut branch k (L - l0'), k = EA / l0')
//      kMin/MaxStroke   w (s_i - limit_i)
//      kMaxMainStress   holder:   k (L - l0') - (EA / E) sigma_allow   (its main cable,
//                                 taut branch throughout)
//                       follower: w (g_i - g_other)    (equal shape errors of both ends)
// l0' = fem::UnstressedLengthAt (the thermal law). The Jacobian dF/dz is formed on a
// fixed sparse pattern (full, not only a triangle) in compressed columns.
//
// One-sided parts, on purpose: a slack down cable contributes the tangent of its
// taut branch (in the node block too) and its row takes the taut-branch value, so the
// Jacobian is the exact derivative of F only where every down cable is taut (and the
// net's other cables keep their taut/slack state under the perturbation); this is
// what the finite-difference test checks (tests/calib_coupled_system_test.cc).
//
// A CoupledSystem holds one Jacobian's values: use one per thread.
#pragma once

#include "calib/target_surface.h"
#include "fem/assembler.h"
#include "models/reflector_model.h"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace fastcal::calib {

// Stored in databases as int8 (docs/database.md): values are part of the file format.
enum class NodeStatus { kTracking = 0, kMinTension, kMaxTension, kMinStroke, kMaxStroke, kMaxMainStress };
const char* NodeStatusName(NodeStatus s);

// The limit value of a released status [N, m or Pa] (0 for kTracking).
double LimitOf(const models::ModelConfig& config, NodeStatus status);

// The active set: each actuator's condition, its limit value [N, m or Pa], how often
// its status changed, and the main cable that a kMaxMainStress node holds (else -1).
struct ActiveSet {
  std::vector<NodeStatus> status;
  std::vector<double> limit;
  std::vector<int> changes;
  std::vector<int> cable;
  std::vector<char> partner;  // kMaxMainStress: 1 if the node follows the cable's other end (g_i = g_other)
  // Every actuator tracking, no changes yet.
  static ActiveSet AllTracking(int num_actuators);
  void Change(const models::ModelConfig& cfg, int i, NodeStatus next, int main_cable = -1, bool follows = false);
};

class CoupledSystem {
 public:
  // `model` must outlive the system. shape_weight_n_per_m > 0 scales the shape rows.
  // Throws std::logic_error if a net node has a fixed DOF or a main cable does not
  // join two net nodes (not a FAST-like model).
  CoupledSystem(const models::ReflectorModel& model, double shape_weight_n_per_m);

  int num_dofs() const { return n_; }       // n: free DOFs
  int num_actuators() const { return m_; }  // m: strokes and condition rows
  int size() const { return n_ + m_; }
  // The free DOFs (x, y, z) of net node i.
  const std::array<int, 3>& node_dofs(int i) const { return node_dofs_[i]; }

  // The block maxima of an evaluation and the merit |F|^2.
  struct Norms {
    double merit = 0;  // |F|^2 [N^2]
    double eq = 0;     // max |R| [N]
    double shape = 0;  // max |g| over tracking nodes [m]
    double lim = 0;    // max |c_i| over released nodes [N]
  };

  // Evaluates F at (u, s) under `target` at temperature_c with the active set `set`
  // (status, limit, cable, partner of every actuator; sizes m) and, if jacobian, the
  // Jacobian values (values()); without it, values() keep the last Jacobian.
  // f (size n + m) receives F; down_tension_n, if given, each down cable's tension [N].
  // u must have size n and s size m.
  Norms Evaluate(const BlendedTarget& target, double temperature_c, const ActiveSet& set, const Eigen::VectorXd& u,
                 const Eigen::VectorXd& s, bool jacobian, Eigen::VectorXd* f, std::vector<double>* down_tension_n = nullptr);

  // The Jacobian's pattern (compressed columns, sorted rows, size() columns) and the
  // values of the last Evaluate with jacobian = true (zeros before).
  const std::vector<int>& col_ptr() const { return col_ptr_; }
  const std::vector<int>& row_idx() const { return row_idx_; }
  const std::vector<double>& values() const { return values_; }
  // y = J x with those values.
  void Multiply(const Eigen::VectorXd& x, Eigen::VectorXd* y) const;

 private:
  const models::ReflectorModel& model_;
  const fem::Structure& s_;
  fem::Assembler assembler_;
  double wg_ = 0;
  int n_ = 0, m_ = 0;
  std::vector<int> col_ptr_, row_idx_;
  std::vector<std::array<int, 2>> lower_to_full_;  // position of (r,c) and (c,r); second -1 on the diagonal
  std::vector<std::array<int, 3>> ku_pos_;         // (dof(i,k), n+i)
  std::vector<std::array<int, 3>> gu_pos_;         // (n+i, dof(i,k))
  std::vector<int> gs_pos_;                        // (n+i, n+i)
  std::vector<std::array<int, 9>> diag_pos_;       // (dof(i,k), dof(i,l))
  std::vector<std::array<int, 3>> node_dofs_;
  // The main cables at each net node: cable index, the other end, and the positions of
  // (n+i, dof(other,k)) -- where a kMaxMainStress row of node i depends on the other end.
  struct MainNeighbour {
    int cable = 0, other = 0;
    std::array<int, 3> pos{};
  };
  std::vector<std::vector<MainNeighbour>> main_neighbours_;
  std::vector<double> values_;
  // Scratch of Evaluate.
  Eigen::VectorXd r_;
  std::vector<double> k_lower_;
};

}  // namespace fastcal::calib
