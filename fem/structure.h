// The discrete structure the FE solver works on: nodes with translational (and,
// for frame nodes, rotational) degrees of freedom, tension-only cable elements,
// linear 3-D frame (beam) elements, translational springs and constant nodal loads.
//
// Frame and units: a right-handed Cartesian frame, metres, newtons, kelvin-free
// temperatures in degrees Celsius (only differences T - T_ref enter). Nothing here
// knows about files, the FAST model or the command line.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <string>
#include <vector>

namespace fastcal::fem {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// Cable families, used for reporting and for per-family limits; the element law
// does not depend on the kind.
enum class CableKind : std::uint8_t { kMain = 0, kBoundary = 1, kDown = 2 };
const char* CableKindName(CableKind kind);

// A cable end is either a structure node (index >= 0) or an anchor: a point
// whose position is prescribed by the load case (index = AnchorEnd(k) < 0).
// Down-tied cables end on anchors (the actuator tops, moved by the stroke).
inline int AnchorEnd(int anchor) { return -1 - anchor; }
inline bool IsAnchorEnd(int end) { return end < 0; }
inline int AnchorOfEnd(int end) { return -1 - end; }

struct Cable {
  int end_a = 0;                   // node index (always a node)
  int end_b = 0;                   // node index, or AnchorEnd(k)
  double ea_n = 0.0;               // axial stiffness E*A [N]
  double unstressed_length_m = 0;  // L0 at the reference temperature [m]
  double alpha_per_k = 0.0;        // thermal expansion coefficient [1/K]
  CableKind kind = CableKind::kMain;
};

// Linear 3-D frame element (Euler-Bernoulli, 12 DOFs) between two frame nodes.
// Local x runs from node_i to node_j; local z is `up` made orthogonal to x.
struct Beam {
  int node_i = 0, node_j = 0;
  double e_pa = 0.0, g_pa = 0.0;  // Young's and shear modulus [Pa]
  double area_m2 = 0.0;           // axial area [m^2]
  double i_z_m4 = 0.0;            // second moment for bending in the local x-z plane (about local y) [m^4]
  double i_y_m4 = 0.0;            // second moment for bending in the local x-y plane (about local z) [m^4]
  double j_m4 = 0.0;              // torsion constant [m^4]
  double alpha_per_k = 0.0;       // thermal expansion [1/K]
  Vec3 up = Vec3::UnitZ();        // reference direction for local z (not parallel to the axis)
};

// A translational spring tying a node to the ground: force = -k * u.
struct Spring {
  int node = 0;
  Mat3 k_n_per_m = Mat3::Zero();  // symmetric positive semi-definite [N/m]
};

struct Node {
  Vec3 position_m = Vec3::Zero();                              // reference (undeformed) position
  bool has_rotations = false;                                  // frame nodes carry 3 rotational DOFs
  bool fixed[6] = {false, false, false, false, false, false};  // ux uy uz rx ry rz
};

// The structure. Build it, then call Finalize() once before handing it to a solver.
class Structure {
 public:
  std::vector<Node> nodes;
  std::vector<Cable> cables;
  std::vector<Beam> beams;
  std::vector<Spring> springs;
  // Constant external nodal forces (gravity), one per node [N].
  std::vector<Vec3> loads_n;
  // Constant internal forces of the frame in its reference state, per node and
  // DOF (6 per node; zero except on frame nodes) [N, N*m]: the self-stress the
  // linear frame carries when its nodes are at the reference positions (set by
  // form-finding so that the erected frame sits at its design geometry).
  std::vector<Eigen::Matrix<double, 6, 1>> initial_forces;
  // Temperature at which the unstressed lengths (and the frame) are defined [deg C].
  double reference_temperature_c = 20.0;
  int num_anchors = 0;

  // Numbers the free DOFs and checks indices; throws std::invalid_argument with a
  // message naming the element on an inconsistent structure.
  void Finalize();

  int num_free_dofs() const { return num_free_; }
  // Global free-DOF index of (node, component 0..5), or -1 if fixed / absent.
  int Dof(int node, int component) const { return dof_[6 * node + component]; }
  bool finalized() const { return finalized_; }

 private:
  std::vector<int> dof_;
  int num_free_ = 0;
  bool finalized_ = false;
};

// The variable part of a problem: temperature and anchor positions.
struct LoadCase {
  double temperature_c = 20.0;
  std::vector<Vec3> anchors_m;  // one per anchor
};

// A solution: displacements of the free DOFs (translations [m], rotations [rad]).
struct State {
  Eigen::VectorXd u;
  // Current position of a node (reference + translation).
  Vec3 Position(const Structure& s, int node) const;
};

// Unstressed length of a cable at temperature T: L0 (1 + alpha (T - T_ref)).
inline double UnstressedLengthAt(const Cable& c, double temperature_c, double reference_c) {
  return c.unstressed_length_m * (1.0 + c.alpha_per_k * (temperature_c - reference_c));
}

}  // namespace fastcal::fem
