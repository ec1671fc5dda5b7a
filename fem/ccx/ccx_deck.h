// Export of a Structure and a load case to a CalculiX (ccx 2.20) input deck, as an
// independent check of the equilibrium solver (docs/calculix.md).
//
// Each cable becomes a SPRINGA element with its own element set and its own
// *SPRING, NONLINEAR curve (lines "force, elongation"; ccx's elongation is the
// current length minus the length in the deck's geometry, L_in). The curve is zero
// up to the elongation L0' - L_in and has slope EA/L0' beyond: exactly this
// project's tension-only cable law at the load case's temperature, with
// L0' = L0 (1 + alpha (T - T_ref)) evaluated here. The deck therefore carries no
// temperature at all (no temperature-dependent curve, no *TEMPERATURE card).
// Anchors become fixed nodes at their load-case positions; fixed translations of
// structure nodes become *BOUNDARY entries; the nodal loads of free DOFs are *CLOAD
// (ramped over the single static NLGEOM step). Results: *NODE PRINT of U for all
// nodes, in the .dat file (see fem/ccx_results.h).
//
// Not exported, so Export throws std::invalid_argument if they would matter: frames
// (every node of a beam and every frame node must have its translations fixed;
// hold the ear plates fixed in both programs for the comparison), springs on nodes
// with a free translation, and non-zero initial forces on free DOFs.
//
// Numbers are written with at most 20 characters (ccx reads real fields as f20.0
// and silently truncates longer ones) and always with a decimal point (ccx takes a
// first *SPRING field without one for a degree of freedom).
#pragma once

#include "fem/structure.h"

#include <ostream>
#include <string>

namespace fastcal::ccx {

using fem::LoadCase;
using fem::Structure;
using fem::Vec3;

struct CcxDeckOptions {
  // ccx's residual criterion (*CONTROLS, PARAMETERS=FIELD: R_alpha_n and R_alpha_p):
  // the largest residual force must be at most this times ccx's time-averaged mean
  // nodal force. ccx's default 0.005 leaves residuals of newtons; 1e-9 on the FAST
  // model (mean force ~1e5 N) means ~1e-4 N.
  double residual_tolerance = 1e-9;
  // ccx's solution-correction criterion (C_alpha_n): the last Newton correction must be
  // at most this times the largest displacement change in the increment (ccx also
  // accepts a correction below 1e-8 m outright). ccx's default is 0.01.
  double correction_tolerance = 1e-7;
  // Maximum number of increments of the step (*STEP, INC=).
  int max_increments = 100;
  // Initial increment as a fraction of the step (1 = the full load at once; ccx
  // cuts it back on divergence).
  double initial_increment = 1.0;
  bool Check(std::string* why) const;
};

// Writes the deck. Deck node k+1 is structure node k; deck node N+k+1 is anchor k
// (N = s.nodes.size()). Deck element c+1 (element set C<c+1>) is cable c.
// `s` must be finalized; lc.anchors_m must have s.num_anchors entries.
void WriteCcxDeck(const Structure& s, const LoadCase& lc, const CcxDeckOptions& options, std::ostream& out);

// A real number as ccx reads it: at most 20 characters, with a decimal point, as
// precise as fits (round-trip exact where 20 characters suffice, else 14 significant
// digits, 13 with a three-digit exponent). Exposed for tests.
std::string CcxReal(double v);

}  // namespace fastcal::ccx
