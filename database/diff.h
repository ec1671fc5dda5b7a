// The difference between two databases of the same layout and temperature list (issue
// 16, `fastcal diff`): per entry, the stroke change over the actuators (RMS, largest and
// where); the entries that became unsafe, failed or gained released nodes; and the
// header differences (model, options).
#pragma once

#include "database/database.h"

#include <string>
#include <vector>

namespace fastcal::database {

struct EntryDiff {
  int t_index = 0, p_index = 0;
  bool both_converged = false;  // the stroke change is defined
  double rms_m = 0, max_m = 0;  // |new - old| over the actuators
  int max_actuator = -1;        // where the largest change is
  bool became_unsafe = false, became_failed = false, became_converged = false;
  int released_change = 0;  // new released_count - old
};

struct DatabaseDiff {
  std::vector<EntryDiff> entries;  // [T*P], index t * P + p
  int became_unsafe = 0, became_failed = 0, became_converged = 0, gained_released = 0, compared = 0;
  double rms_m = 0;                             // over every compared entry and actuator
  double max_m = 0;                             // largest change anywhere
  int max_entry = -1;                           // its entry index
  std::vector<std::string> header_differences;  // "field: old -> new" (model_text: "differs")
};

// Compares `next` with `old` (tables loaded). Throws std::invalid_argument naming both
// values if the layout (layout sha256), the temperature list or the actuators differ.
DatabaseDiff DiffDatabases(const Database& old, const Database& next);

}  // namespace fastcal::database
