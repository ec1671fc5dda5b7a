#include "twin/measurements.h"

#include "twin/model_update.h"

#include "models/csv.h"
#include "twin/site_calibration.h"
#include "util/file.h"
#include "util/csv_table.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::twin {

namespace {

const char* const kColumns = "kind,target,x_m,y_m,z_m,sigma_m,epoch_utc,ambient_temperature_c,station";

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

[[noreturn]] void Fail(const std::string& path, int line, const std::string& what) {
  throw std::runtime_error(line > 0 ? fmt::format("{}: line {}: {}", path, line, what) : fmt::format("{}: {}", path, what));
}

double Number(const std::string& path, int line, const std::string& name, const std::string& text) {
  const std::string t = Trim(text);
  char* end = nullptr;
  const double v = t.empty() ? NAN : std::strtod(t.c_str(), &end);
  if (t.empty() || end != t.c_str() + t.size()) Fail(path, line, fmt::format("{} '{}' is not a number", name, text));
  if (!std::isfinite(v)) Fail(path, line, fmt::format("{} '{}' is not a finite number", name, text));
  return v;
}

}  // namespace

const char* SurveyFrameName(SurveyFrame f) {
  switch (f) {
    case SurveyFrame::kIdentity:
      return "identity";
    case SurveyFrame::kRigid:
      return "rigid";
    case SurveyFrame::kSimilarity:
      return "similarity";
  }
  return "?";
}

int Survey::num_nodes() const {
  int k = 0;
  for (const auto& r : rows) k += !r.reference;
  return k;
}

int Survey::num_references() const { return static_cast<int>(rows.size()) - num_nodes(); }

std::string FileSha256(const std::string& path) { return util::Sha256FileHex(path); }

Survey ReadSurvey(const std::string& path, const models::ReflectorModel& model, const std::string& strokes_path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open survey file", path));
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  Survey s;
  s.path = path;
  s.sha256 = util::Sha256Hex(bytes);
  const auto& cfg = model.config();
  const auto& index = model.geometry().index;
  std::istringstream lines(bytes);
  std::string text;
  int line = 0, hash_line = 0, temperature_line = 0;
  bool columns_seen = false;
  std::map<std::string, std::string> header;
  std::map<std::string, int> header_line;
  std::map<std::pair<bool, int>, int> seen;  // (reference, index) -> line
  static const std::regex kEpoch(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z)");
  while (std::getline(lines, text)) {
    ++line;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (Trim(text).empty()) continue;
    if (line == 1) {
      if (Trim(text) != fmt::format("# fastcal-measurements,{}", kSurveyFormatVersion))
        Fail(path, line,
             fmt::format("the first line must be '# fastcal-measurements,{}' (format version {}), found '{}'", kSurveyFormatVersion,
                         kSurveyFormatVersion, text));
      continue;
    }
    if (text[0] == '#') {
      if (columns_seen) Fail(path, line, "a header line after the column names");
      const std::vector<std::string> kv = util::SplitCsvLine(text.substr(1));
      if (kv.size() != 2) Fail(path, line, fmt::format("a header line must be '# key,value', found '{}'", text));
      const std::string key = Trim(kv[0]), value = Trim(kv[1]);
      static const std::vector<std::string> kKeys = {
          "state", "apex_azimuth_deg", "apex_zenith_deg", "temperature_c", "strokes_file", "strokes_sha256", "frame"};
      if (std::find(kKeys.begin(), kKeys.end(), key) == kKeys.end()) Fail(path, line, fmt::format("unknown header key '{}'", key));
      if (header.count(key)) Fail(path, line, fmt::format("header key '{}' given twice (first on line {})", key, header_line[key]));
      header[key] = value;
      header_line[key] = line;
      continue;
    }
    if (!columns_seen) {
      if (Trim(text) != kColumns) Fail(path, line, fmt::format("the column names must be '{}', found '{}'", kColumns, text));
      columns_seen = true;
      continue;
    }
    const std::vector<std::string> c = util::SplitCsvLine(text);
    if (c.size() != 9) Fail(path, line, fmt::format("{} cells, the format has 9 ({})", c.size(), kColumns));
    SurveyRow r;
    r.line = line;
    const std::string kind = Trim(c[0]), id = Trim(c[1]);
    if (kind != "node" && kind != "reference") Fail(path, line, fmt::format("kind '{}' is neither 'node' nor 'reference'", c[0]));
    r.reference = kind == "reference";
    const auto it = index.find(id);
    if (it == index.end())
      Fail(path, line,
           fmt::format("unknown {} id '{}' (not in the model's {})", r.reference ? "reference (actuator)" : "node", id,
                       r.reference ? "actuators" : "nodes"));
    r.index = it->second;
    if (const auto d = seen.find({r.reference, r.index}); d != seen.end())
      Fail(path, line, fmt::format("{} target '{}' measured twice (first on line {})", kind, id, d->second));
    seen[{r.reference, r.index}] = line;
    r.position_m = Vec3(Number(path, line, "x_m", c[2]), Number(path, line, "y_m", c[3]), Number(path, line, "z_m", c[4]));
    r.sigma_m = Number(path, line, "sigma_m", c[5]);
    if (!(r.sigma_m > 0)) Fail(path, line, fmt::format("sigma_m {} must be positive", r.sigma_m));
    r.epoch_utc = Trim(c[6]);
    if (!std::regex_match(r.epoch_utc, kEpoch))
      Fail(path, line, fmt::format("epoch_utc '{}' is not ISO 8601 UTC (YYYY-MM-DDTHH:MM:SS[.fff]Z)", c[6]));
    r.ambient_temperature_c = Number(path, line, "ambient_temperature_c", c[7]);
    r.station = Trim(c[8]);
    if (r.station.empty()) Fail(path, line, "empty station id");
    s.rows.push_back(r);
  }
  if (line == 0) Fail(path, 0, "empty file");
  if (!columns_seen) Fail(path, 0, fmt::format("no column names '{}'", kColumns));
  for (const char* key : {"state", "temperature_c", "strokes_file", "strokes_sha256", "frame"})
    if (!header.count(key)) Fail(path, 0, fmt::format("header key '{}' is missing", key));
  SurveyState& st = s.state;
  if (header["state"] == "paraboloid") {
    st.paraboloid = true;
    for (const char* key : {"apex_azimuth_deg", "apex_zenith_deg"})
      if (!header.count(key)) Fail(path, 0, fmt::format("header key '{}' is missing (state paraboloid)", key));
    st.apex_azimuth_deg = Number(path, header_line["apex_azimuth_deg"], "apex_azimuth_deg", header["apex_azimuth_deg"]);
    st.apex_zenith_deg = Number(path, header_line["apex_zenith_deg"], "apex_zenith_deg", header["apex_zenith_deg"]);
    if (st.apex_zenith_deg < 0 || st.apex_zenith_deg > cfg.max_zenith_deg)
      Fail(path, header_line["apex_zenith_deg"],
           fmt::format("apex_zenith_deg {} is outside the model's [0, {}] deg", st.apex_zenith_deg, cfg.max_zenith_deg));
  } else if (header["state"] == "base_sphere") {
    for (const char* key : {"apex_azimuth_deg", "apex_zenith_deg"})
      if (header.count(key)) Fail(path, header_line[key], fmt::format("header key '{}' given for state base_sphere", key));
  } else {
    Fail(path, header_line["state"], fmt::format("state '{}' is neither 'base_sphere' nor 'paraboloid'", header["state"]));
  }
  temperature_line = header_line["temperature_c"];
  st.temperature_c = Number(path, temperature_line, "temperature_c", header["temperature_c"]);
  if (std::string why; !models::CheckTemperature(cfg, st.temperature_c, &why)) Fail(path, temperature_line, "temperature_c " + why);
  st.strokes_file = header["strokes_file"];
  if (st.strokes_file.empty()) Fail(path, header_line["strokes_file"], "empty strokes_file");
  st.strokes_sha256 = header["strokes_sha256"];
  hash_line = header_line["strokes_sha256"];
  if (!std::regex_match(st.strokes_sha256, std::regex("[0-9a-f]{64}")))
    Fail(path, hash_line, fmt::format("strokes_sha256 '{}' is not 64 lower-case hex digits", st.strokes_sha256));
  const std::string frame = header["frame"];
  if (frame == "identity")
    st.frame = SurveyFrame::kIdentity;
  else if (frame == "rigid")
    st.frame = SurveyFrame::kRigid;
  else if (frame == "similarity")
    st.frame = SurveyFrame::kSimilarity;
  else
    Fail(path, header_line["frame"], fmt::format("frame '{}' is not identity, rigid or similarity", frame));
  if (s.num_nodes() == 0) Fail(path, 0, "no node targets");
  if (st.frame != SurveyFrame::kIdentity && s.num_references() < 3)
    Fail(path, header_line["frame"],
         fmt::format("frame {} needs at least 3 reference targets for its {} parameters, the file has {}", frame,
                     st.frame == SurveyFrame::kRigid ? 6 : 7, s.num_references()));
  if (!strokes_path.empty()) {
    const std::string h = FileSha256(strokes_path);
    if (h != st.strokes_sha256)
      Fail(path, hash_line,
           fmt::format("strokes_sha256 {} does not match the commanded strokes file {} (sha256 {})", st.strokes_sha256, strokes_path, h));
  }
  return s;
}

std::string SurveyCsv(const Survey& s, const models::ReflectorModel& model) {
  using models::ExactDouble;
  const SurveyState& st = s.state;
  std::string out = fmt::format("# fastcal-measurements,{}\n", kSurveyFormatVersion);
  out += fmt::format("# state,{}\n", st.paraboloid ? "paraboloid" : "base_sphere");
  if (st.paraboloid) {
    out += "# apex_azimuth_deg," + ExactDouble(st.apex_azimuth_deg) + "\n";
    out += "# apex_zenith_deg," + ExactDouble(st.apex_zenith_deg) + "\n";
  }
  out += "# temperature_c," + ExactDouble(st.temperature_c) + "\n";
  out += "# strokes_file," + st.strokes_file + "\n";
  out += "# strokes_sha256," + st.strokes_sha256 + "\n";
  out += fmt::format("# frame,{}\n", SurveyFrameName(st.frame));
  out += std::string(kColumns) + "\n";
  const auto& ids = model.geometry().ids;
  for (const SurveyRow& r : s.rows) {
    if (r.index < 0 || r.index >= model.num_nodes()) throw std::invalid_argument(fmt::format("survey row: index {} out of range", r.index));
    out += fmt::format("{},{},{},{},{},{},{},{},{}\n", r.reference ? "reference" : "node", ids[r.index], ExactDouble(r.position_m.x()),
                       ExactDouble(r.position_m.y()), ExactDouble(r.position_m.z()), ExactDouble(r.sigma_m), r.epoch_utc,
                       ExactDouble(r.ambient_temperature_c), r.station);
  }
  return out;
}

std::string SurveyFrameFit::BriefReport() const {
  const Eigen::AngleAxisd aa(rotation);
  return fmt::format(
      "survey frame {}: {} reference targets, rotation {:.3f} mrad, translation ({:.2f}, {:.2f}, {:.2f}) mm, scale {:.3f} ppm off 1, "
      "residual RMS {:.3f} mm, largest {:.3f} mm (line {})",
      SurveyFrameName(frame), references, aa.angle() * 1e3, translation_m.x() * 1e3, translation_m.y() * 1e3, translation_m.z() * 1e3,
      (scale - 1) * 1e6, rms_m * 1e3, max_m * 1e3, worst_line);
}

SurveyFrameFit FitSurveyFrame(const Survey& s, const models::ReflectorModel& model) {
  const auto& lower = model.geometry().actuator_lower_m;
  SurveyFrameFit f;
  f.frame = s.state.frame;
  std::vector<const SurveyRow*> refs;
  for (const auto& r : s.rows)
    if (r.reference) refs.push_back(&r);
  f.references = static_cast<int>(refs.size());
  if (f.frame != SurveyFrame::kIdentity) {
    if (refs.size() < 3)
      throw std::runtime_error(
          fmt::format("{}: frame {} needs at least 3 reference targets, has {}", s.path, SurveyFrameName(f.frame), refs.size()));
    Eigen::Matrix3Xd y(3, refs.size()), x(3, refs.size());
    for (size_t k = 0; k < refs.size(); ++k) {
      y.col(k) = refs[k]->position_m;
      x.col(k) = lower[refs[k]->index];
    }
    const Eigen::Matrix3Xd yc = y.colwise() - y.rowwise().mean();
    const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(yc);
    const Eigen::Vector3d sv = svd.singularValues();
    if (!(sv[1] > 1e-6 * sv[0]))
      throw std::runtime_error(
          fmt::format("{}: the {} reference targets are (nearly) collinear: the frame is not determined", s.path, refs.size()));
    const Eigen::Matrix4d t = Eigen::umeyama(y, x, f.frame == SurveyFrame::kSimilarity);
    f.scale = f.frame == SurveyFrame::kSimilarity ? std::cbrt(t.topLeftCorner<3, 3>().determinant()) : 1.0;
    f.rotation = t.topLeftCorner<3, 3>() / f.scale;
    f.translation_m = t.topRightCorner<3, 1>();
  }
  double ss = 0;
  for (const SurveyRow* r : refs) {
    const double e = (lower[r->index] - f.Apply(r->position_m)).norm();
    f.residuals_m.push_back(e);
    ss += e * e;
    if (e > f.max_m) f.max_m = e, f.worst_line = r->line;
  }
  f.rms_m = refs.empty() ? 0 : std::sqrt(ss / refs.size());
  return f;
}

ModelFrameNodes NodesInModelFrame(const Survey& s, const SurveyFrameFit& fit, const models::ReflectorModel& model) {
  const int n = model.num_nodes();
  ModelFrameNodes out;
  out.position_m.assign(n, Vec3::Zero());
  out.sigma_m.assign(n, 0.0);
  out.measured.assign(n, false);
  for (const SurveyRow& r : s.rows) {
    if (r.reference) continue;
    out.position_m[r.index] = fit.Apply(r.position_m);
    out.sigma_m[r.index] = r.sigma_m * fit.scale;
    out.measured[r.index] = true;
  }
  for (int i = 0; i < n; ++i)
    if (out.measured[i]) out.nodes.push_back(i);
  return out;
}

Survey TwinSurvey(Twin* twin, const std::vector<Vec3>& x, const SurveyState& state, int repeats, int reference_stride,
                  const std::string& epoch_utc, const std::string& station) {
  const models::ReflectorModel& m = twin->nominal();
  const int n = m.num_nodes();
  if (static_cast<int>(x.size()) != n) throw std::invalid_argument(fmt::format("twin survey: {} positions for {} nodes", x.size(), n));
  if (repeats < 1) throw std::invalid_argument("twin survey: repeats must be >= 1");
  if (reference_stride < 0) throw std::invalid_argument("twin survey: reference_stride must be >= 0");
  std::vector<Vec3> targets = x;
  std::vector<int> refs;
  if (reference_stride > 0)
    for (int i = 0; i < n; i += reference_stride) {
      refs.push_back(i);
      targets.push_back(m.geometry().actuator_lower_m[i]);
    }
  const std::vector<Vec3> y = twin->MeasureAveraged(targets, repeats);
  const double sigma = MeasurementSigma(twin->config(), repeats);
  Survey s;
  s.state = state;
  auto row = [&](bool reference, int index, const Vec3& p) {
    SurveyRow r;
    r.reference = reference;
    r.index = index;
    r.position_m = p;
    r.sigma_m = sigma;
    r.epoch_utc = epoch_utc;
    r.ambient_temperature_c = state.temperature_c;
    r.station = station;
    s.rows.push_back(r);
  };
  for (int i = 0; i < n; ++i) row(false, i, y[i]);
  for (size_t k = 0; k < refs.size(); ++k) row(true, refs[k], y[n + k]);
  return s;
}

Survey SurveyOfObservation(const ObservedState& obs, const models::ReflectorModel& m, SurveyState state, const std::string& epoch_utc,
                           const std::string& station) {
  const int n = m.num_nodes();
  if (static_cast<int>(obs.measured_m.size()) != n)
    throw std::invalid_argument(fmt::format("survey of '{}': {} positions for {} nodes", obs.label, obs.measured_m.size(), n));
  state.frame = SurveyFrame::kIdentity;
  state.temperature_c = obs.temperature_c;
  Survey s;
  s.state = state;
  auto row = [&](int i) {
    if (i < 0 || i >= n) throw std::invalid_argument(fmt::format("survey of '{}': node index {} out of range", obs.label, i));
    SurveyRow r;
    r.index = i;
    r.position_m = obs.measured_m[static_cast<size_t>(i)];
    r.sigma_m = obs.sigma_m;
    r.epoch_utc = epoch_utc;
    r.ambient_temperature_c = obs.temperature_c;
    r.station = station;
    s.rows.push_back(r);
  };
  if (obs.nodes.empty())
    for (int i = 0; i < n; ++i) row(i);
  else
    for (const int i : obs.nodes) row(i);
  return s;
}

}  // namespace fastcal::twin
