// The start of the next entry of a database build's temperature chain (the same apex at
// increasing temperatures, calib/build.h) extrapolated from the entries of that chain
// already solved (issue 18). Away from the aperture edge and the limits, an entry's
// strokes and displacements are smooth in temperature, so the polynomial through the
// last two (linear) or three (quadratic) entries, evaluated at the new temperature, is
// a closer start than the last entry alone; the calibrator's Newton then needs fewer
// iterations (docs/calibration.md, "Time").
#pragma once

#include "calib/calibration.h"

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

}  // namespace fastcal::calib
