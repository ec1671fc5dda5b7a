// The start of the next entry of a database build's temperature chain (the same apex at
// increasing temperatures, calib/build.h) extrapolated from the entries of that chain
// already solved (issue 18). Away from the aperture edge and the limits, an entry's
// strokes and displacements are smooth in temperature, so the polynomial through the
// last two (linear) or three (quadratic) entries, evaluated at the new temperature, is
// a closer start than the last entry alone; the calibrator's Newton then needs fewer
// iterations (docs/calibration.md, "Time").
#pragma once

#include "calib/calibration.h"

#include <cstdint>
#include <vector>

namespace fastcal::calib {

// previous: solved entries of one apex (the same axis, converged, same model sizes),
// oldest first, at distinct temperatures; at least one. Returns a warm start for
// Calibrate(axis, temperature_c, &start): the latest entry with its strokes and free
// displacements replaced by the Lagrange polynomial through all of `previous`
// (degree previous.size() - 1) at temperature_c. A node whose status is not the same
// in every given entry (the extrapolation would cross a kink of its response), or that
// the latest entry holds at a stroke limit, keeps the latest entry's stroke and
// displacements. The status, the stress-held cables, the axis are the latest entry's;
// temperature_c becomes the start's temperature (the calibrator's continuation then
// has nothing left to blend); the report is cleared. `structure` numbers the nodes'
// displacement dofs. Throws std::invalid_argument on empty `previous`, mismatched sizes
// or repeated temperatures.
CalibrationResult ExtrapolateAlongTemperature(const fem::Structure& structure, const std::vector<const CalibrationResult*>& previous,
                                              double temperature_c);

// The start of a warm-started build's entry (issue 16, `fastcal build --warm-start`): the
// new chain's extrapolation in temperature (ExtrapolateAlongTemperature of `previous`)
// corrected by the old database's extrapolation error at temperature_c. With s the new
// strokes, o the old ones (the same apex, the same temperatures T_a of `previous`, and
// T = temperature_c) and w_a the Lagrange weights,
//     s(T) ~ sum_a w_a s(T_a) + [o(T) - sum_a w_a o(T_a)],
// i.e. the model's change s - o extrapolated in temperature and added to the old entry:
// what is left is the difference of two extrapolation errors. A tracking node keeps the
// new extrapolation's displacements (it stays on the target, which does not change with
// the temperature: moving it with the stroke correction made the start's shape error
// 3.4e-6 m instead of 2.3e-9 m at (30, 5) deg); a released node is moved along its
// radial direction by minus its stroke correction (it follows its actuator). Where the old
// statuses of a node differ among the T_a and T, or where ExtrapolateAlongTemperature
// keeps the latest entry's values (a status change in the new chain, or a stroke limit),
// the correction is the old change since the latest entry, o(T) - o(T_last) (none for
// a node held at a stroke limit), added to the latest entry's values. A node whose old
// status at T differs from its old status at T_last takes the old status at T (a
// stress-held one stays as the new chain has it: the active set finds its cable); the
// others keep the latest new status. old_strokes_m / old_status: previous.size() + 1
// pointers to the old entry's `structure`-many actuator values, at the T_a in order,
// then at T. Throws std::invalid_argument as ExtrapolateAlongTemperature does, or for a
// pointer count that does not match.
CalibrationResult ExtrapolateWithOldChain(const fem::Structure& structure, const std::vector<const CalibrationResult*>& previous,
                                          const std::vector<const double*>& old_strokes_m, const std::vector<const std::int8_t*>& old_status,
                                          double temperature_c);

}  // namespace fastcal::calib
