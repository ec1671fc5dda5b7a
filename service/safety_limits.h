// The actuator limits the service checks every answer against (docs/service.md,
// "Safety"): the stroke range and the tracking and slewing speed limits (paper section
// 1: 0.8 mm/s tracking, 1.6 mm/s slewing). The service has no model: they come from the
// database's stored model text (DatabaseHeader::model_text, TOML) when it has them,
// otherwise from the operator's defaults; every limit says where it came from.
#pragma once

#include <string>

namespace fastcal::service {

// The operator's values, used for each limit the database's model text lacks.
struct LimitDefaults {
  double stroke_min_m = -0.6;                  // lowest allowed stroke [m] (FAST: -0.6 m, published)
  double stroke_max_m = 0.6;                   // highest allowed stroke [m] (+0.6 m)
  double speed_tracking_max_m_per_s = 0.0008;  // largest actuator speed while tracking [m/s]
  double speed_slewing_max_m_per_s = 0.0016;   // largest actuator speed while slewing [m/s]
  // True if every value is finite, stroke_min_m < stroke_max_m and
  // 0 < tracking <= slewing; otherwise `why` names the field and its value.
  bool Check(std::string* why) const;
};

struct SafetyLimits {
  double stroke_min_m = 0, stroke_max_m = 0;
  double speed_tracking_max_m_per_s = 0, speed_slewing_max_m_per_s = 0;
  // Where each pair came from: "model" (the database's model text: [actuator]
  // stroke_min/stroke_max, speed_tracking_max/speed_slewing_max) or "options".
  std::string stroke_source, speed_source;
};

// Reads [actuator] stroke_min, stroke_max, speed_tracking_max and speed_slewing_max
// from `model_text` (TOML; each a number in SI units or a table { value, unit } with
// unit m, cm or mm for strokes and m/s or mm/s for speeds). A pair missing from the
// text (or an empty text) takes `defaults`; a pair is taken whole from one source.
// Throws std::runtime_error naming the key and value on a text that is not TOML, a
// value of the wrong type or unit, or limits that fail LimitDefaults::Check's rules.
SafetyLimits ResolveLimits(const std::string& model_text, const LimitDefaults& defaults);

}  // namespace fastcal::service
