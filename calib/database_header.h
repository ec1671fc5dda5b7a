// The database header made from a model, a layout and a temperature list: the one place
// that says which model facts a database carries (database/database.h).
#pragma once

#include "database/database.h"
#include "mesh/layout.h"
#include "models/reflector_model.h"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace fastcal::calib {

// sha256 of the layout tables and temperatures (identity of a layout).
using database::LayoutHash;

// The header of a database of `model` on `layout` x `temperatures_c`: model name, hash
// and text, layout and its hash, T0, the base strokes (`base_strokes_m`, one per
// actuator: the model's S0 for a build, another S0 for a twin's site-calibrated table),
// the actuator ids, the base node positions and the paraboloid parameters. Build-only
// fields (software version, shard, host, options, times) are left empty.
database::DatabaseHeader MakeDatabaseHeader(const models::ReflectorModel& model, const mesh::Layout& layout,
                                            const std::vector<double>& temperatures_c, const Eigen::VectorXd& base_strokes_m);

}  // namespace fastcal::calib
