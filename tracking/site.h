// The site, the model frame in the local horizon and the actuators' limits, as the
// tracking code needs them (docs/tracking.md "Site and frame"). Read from a model file's
// text (the [site] table and [actuator] speed_*_max / stroke_* keys of
// models/fast/model.toml; a database keeps that text in DatabaseHeader::model_text), so
// tracking links no model code. models/model_config.cc checks the same keys when a model
// is loaded.
//
// Azimuth conventions (both in degrees, of the SOURCE direction):
//   compass (horizon) azimuth A: from north through east, as ERFA and astropy give it;
//   model azimuth alpha: from the model's +x axis toward +y (the database and the query).
// With A_x the compass azimuth of +x:
//   right-handed frame (+y = +z x +x, +z up):  alpha = A_x - A
//   left-handed frame:                          alpha = A - A_x
// (both reduced to [0, 360)). The zenith angle is the same in both frames (+z is the
// local vertical of the sphere centre).
#pragma once

#include <Eigen/Core>

#include <string>

namespace fastcal::tracking {

struct SiteConfig {
  double longitude_deg = 106.856667;               // WGS84 geodetic, east positive
  double latitude_deg = 25.652944;                 // WGS84 geodetic, north positive
  double height_m = 1110.0288;                     // above the WGS84 ellipsoid
  double x_axis_azimuth_deg = 90;                  // compass azimuth of the model's +x axis (ASSUMED: east)
  bool right_handed = true;                        // ASSUMED
  double control_cycle_s = 0.5;                    // command cycle
  double speed_tracking_max_m_s = 0.0008;          // largest actuator speed in tracking
  double speed_slewing_max_m_s = 0.0016;           // ... in slewing
  double stroke_min_m = -0.6, stroke_max_m = 0.6;  // actuator stroke range
  // True if every field is finite and in range; otherwise `why` names the field.
  bool Check(std::string* why = nullptr) const;

  // Model azimuth of a compass azimuth and back [deg, in [0, 360)].
  double ModelAzimuthDeg(double compass_azimuth_deg) const;
  double CompassAzimuthDeg(double model_azimuth_deg) const;
  // The rotation taking a vector in the local east-north-up frame to the model frame.
  Eigen::Matrix3d ModelFromEnu() const;
};

// Reads the site from a model file's text (`origin` names it in messages: a file or
// "database X: stored model text"). Every key must be present with an accepted unit;
// throws std::runtime_error naming origin and key otherwise (a database built before
// the [site] table existed: the message says to pass --model).
SiteConfig SiteFromModelText(const std::string& text, const std::string& origin);

}  // namespace fastcal::tracking
