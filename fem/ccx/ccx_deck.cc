#include "fem/ccx/ccx_deck.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ostream.h>

namespace fastcal::ccx {

using fem::AnchorOfEnd;
using fem::Cable;
using fem::IsAnchorEnd;
using fem::UnstressedLengthAt;

bool CcxDeckOptions::Check(std::string* why) const {
  auto fail = [why](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(residual_tolerance > 0 && residual_tolerance < 1)) return fail("residual_tolerance must be in (0, 1)");
  if (!(correction_tolerance > 0 && correction_tolerance < 1)) return fail("correction_tolerance must be in (0, 1)");
  if (max_increments < 1) return fail("max_increments must be >= 1");
  if (!(initial_increment > 0 && initial_increment <= 1)) return fail("initial_increment must be in (0, 1]");
  return true;
}

std::string CcxReal(double v) {
  if (!std::isfinite(v)) throw std::invalid_argument(fmt::format("ccx export: non-finite number {}", v));
  constexpr size_t kWidth = 20;
  auto with_point = [](std::string s) {
    if (s.find('.') != std::string::npos) return s;
    const size_t e = s.find_first_of("eE");
    if (e == std::string::npos) return s + ".";
    return s.insert(e, ".");
  };
  std::string s = with_point(fmt::format("{}", v));  // shortest round-trip form
  if (s.size() <= kWidth) return s;
  for (int digits = 16; digits >= 1; --digits) {
    s = with_point(fmt::format("{:.{}e}", v, digits - 1));
    if (s.size() <= kWidth) return s;
  }
  return s;  // unreachable for finite doubles
}

void WriteCcxDeck(const Structure& s, const LoadCase& lc, const CcxDeckOptions& o, std::ostream& out) {
  std::string why;
  if (!o.Check(&why)) throw std::invalid_argument("CcxDeckOptions: " + why);
  if (!s.finalized()) throw std::invalid_argument("ccx export: the structure is not finalized");
  if (static_cast<int>(lc.anchors_m.size()) != s.num_anchors)
    throw std::invalid_argument(fmt::format("ccx export: load case has {} anchors, structure {}", lc.anchors_m.size(), s.num_anchors));
  const int nn = static_cast<int>(s.nodes.size());
  auto translations_fixed = [&](int node) { return s.nodes[node].fixed[0] && s.nodes[node].fixed[1] && s.nodes[node].fixed[2]; };
  for (int i = 0; i < nn; ++i)
    if (s.nodes[i].has_rotations && !translations_fixed(i))
      throw std::invalid_argument(
          fmt::format("ccx export: frame node {} has a free translation; frames are not exported (hold the ear plates fixed)", i));
  for (size_t b = 0; b < s.beams.size(); ++b)
    if (!translations_fixed(s.beams[b].node_i) || !translations_fixed(s.beams[b].node_j))
      throw std::invalid_argument(fmt::format("ccx export: beam {} has a node with a free translation", b));
  for (size_t k = 0; k < s.springs.size(); ++k)
    if (!translations_fixed(s.springs[k].node))
      throw std::invalid_argument(fmt::format("ccx export: spring {} is on node {} with a free translation", k, s.springs[k].node));
  for (int i = 0; i < nn && i < static_cast<int>(s.initial_forces.size()); ++i)
    for (int d = 0; d < 6; ++d)
      if (s.Dof(i, d) >= 0 && s.initial_forces[i][d] != 0.0)
        throw std::invalid_argument(fmt::format("ccx export: node {} has an initial force on a free DOF", i));

  auto deck_node = [nn](int end) { return IsAnchorEnd(end) ? nn + AnchorOfEnd(end) + 1 : end + 1; };
  auto position = [&](int end) { return IsAnchorEnd(end) ? lc.anchors_m[AnchorOfEnd(end)] : s.nodes[end].position_m; };
  const auto r = CcxReal;

  fmt::print(out, "** fastcal export: {} nodes, {} anchors, {} cables, T = {} C (T_ref = {} C)\n", nn, s.num_anchors, s.cables.size(),
             lc.temperature_c, s.reference_temperature_c);
  out << "*NODE, NSET=NALL\n";
  for (int i = 0; i < nn; ++i) {
    const Vec3& x = s.nodes[i].position_m;
    fmt::print(out, "{}, {}, {}, {}\n", i + 1, r(x[0]), r(x[1]), r(x[2]));
  }
  for (int k = 0; k < s.num_anchors; ++k) {
    const Vec3& x = lc.anchors_m[k];
    fmt::print(out, "{}, {}, {}, {}\n", nn + k + 1, r(x[0]), r(x[1]), r(x[2]));
  }
  for (size_t c = 0; c < s.cables.size(); ++c) {
    const Cable& e = s.cables[c];
    fmt::print(out, "*ELEMENT, TYPE=SPRINGA, ELSET=C{}\n{}, {}, {}\n", c + 1, c + 1, deck_node(e.end_a), deck_node(e.end_b));
  }
  // The curve: (0, slack - span), (0, slack), (k span, slack + span); ccx holds the end
  // values outside the range, so span must exceed any elongation or shortening.
  for (size_t c = 0; c < s.cables.size(); ++c) {
    const Cable& e = s.cables[c];
    const double l0 = UnstressedLengthAt(e, lc.temperature_c, s.reference_temperature_c);
    if (!(l0 > 0)) throw std::invalid_argument(fmt::format("ccx export: cable {} has unstressed length {} m", c, l0));
    const double lin = (position(e.end_b) - position(e.end_a)).norm();
    const double slack = l0 - lin;  // elongation at which the cable becomes taut
    const double k = e.ea_n / l0;
    const double span = 10.0 + 2.0 * lin;  // [m]
    fmt::print(out, "*SPRING, ELSET=C{}, NONLINEAR\n{}, {}\n{}, {}\n{}, {}\n", c + 1, r(0.0), r(slack - span), r(0.0), r(slack),
               r(k * span), r(slack + span));
  }
  out << "*BOUNDARY\n";
  for (int i = 0; i < nn; ++i)
    for (int d = 0; d < 3; ++d)
      if (s.nodes[i].fixed[d]) fmt::print(out, "{}, {}, {}\n", i + 1, d + 1, d + 1);
  for (int k = 0; k < s.num_anchors; ++k) fmt::print(out, "{}, 1, 3\n", nn + k + 1);
  // *CONTROLS, FIELD: R_n, C_n, q_0, q_u, R_p, eps, C_eps, R_l. R_p applies after the
  // 9th iteration of an increment; keep it as tight as R_n. R_l (a residual so small
  // that the correction check is skipped) is set below R_n.
  fmt::print(out, "*STEP, NLGEOM, INC={}\n*STATIC\n{}, 1., {}, 1.\n", o.max_increments, r(o.initial_increment),
             r(std::min(1e-5, o.initial_increment)));
  fmt::print(out, "*CONTROLS, PARAMETERS=FIELD\n{}, {}, 0., 0., {}, 1.e-5, 1.e-3, {}\n", r(o.residual_tolerance), r(o.correction_tolerance),
             r(o.residual_tolerance), r(0.1 * o.residual_tolerance));
  out << "*CLOAD\n";
  for (int i = 0; i < nn; ++i)
    for (int d = 0; d < 3; ++d)
      if (!s.nodes[i].fixed[d] && s.loads_n[i][d] != 0.0) fmt::print(out, "{}, {}, {}\n", i + 1, d + 1, r(s.loads_n[i][d]));
  out << "*NODE PRINT, NSET=NALL\nU\n*END STEP\n";
}

}  // namespace fastcal::ccx
