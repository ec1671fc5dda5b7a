#include "calib/database_header.h"

#include "util/file.h"

#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::calib {

database::DatabaseHeader MakeDatabaseHeader(const models::ReflectorModel& model, const mesh::Layout& layout,
                                            const std::vector<double>& temps, const Eigen::VectorXd& base_strokes_m) {
  const int na = model.num_nodes();
  if (base_strokes_m.size() != na)
    throw std::invalid_argument(
        fmt::format("MakeDatabaseHeader: base_strokes_m has {} values for the model's {} actuators", base_strokes_m.size(), na));
  database::DatabaseHeader h;
  h.model_name = model.config().name;
  h.model_sha256 = model.hash();
  h.model_text = model.config().text;
  h.layout = layout;
  h.temperatures_c = temps;
  h.layout_sha256 = LayoutHash(layout, temps);
  h.t0_c = model.config().reference_temperature_c;
  h.s0_m.assign(base_strokes_m.data(), base_strokes_m.data() + na);
  h.actuator_ids = model.geometry().ids;
  for (const auto& x : model.geometry().nodes_m) h.node_positions_m.insert(h.node_positions_m.end(), {x.x(), x.y(), x.z()});
  const auto& mc = model.config();
  const geometry::ParaboloidParams para = models::ParaboloidOf(mc);
  h.sphere_radius_m = para.sphere_radius_m;
  h.paraboloid_convention = geometry::ParaboloidConventionName(para.convention);
  h.focal_ratio = para.focal_ratio;
  h.cumcm_focal_fraction = para.cumcm_focal_fraction;
  h.aperture_diameter_m = para.aperture_diameter_m;
  h.stroke_min_m = mc.stroke_min_m;
  h.stroke_max_m = mc.stroke_max_m;
  h.down_min_tension_n = mc.down_min_tension_n;
  h.down_max_tension_n = mc.down_max_tension_n;
  h.main_allowable_stress_pa = mc.main_allowable_stress_pa;
  return h;
}

}  // namespace fastcal::calib
