#include "trimlab/calib/trim_convert.h"

#include "json_text.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <sstream>
#include <tuple>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "trimlab/calib/trim_export.h"
#include "trimlab/estimators/types.h"

namespace trimlab::calib {
namespace {

using nlohmann::json;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

constexpr double kStandardGravity = 9.80665;  // m/s^2 per g
using trimlab::kPi;
constexpr double kRadToDeg = 180.0 / kPi;
// A representation error below this (relative, in the operator norm) counts as exact: it is
// far below float precision (6e-8), so converted values are the same floats on the device.
constexpr double kExact = 1e-9;
// Range of ArduPilot's COMPASS_SCALE that the firmware applies (COMPASS_MAX_SCALE_FACTOR 1.5).
constexpr double kArduPilotMaxScale = 1.5;

enum Sensor { kMag = 0, kAccel = 1, kGyro = 2 };
constexpr const char* kSensorKey[] = {"magnetometer", "accelerometer", "gyroscope"};

Status Bad(const std::string& where, const std::string& what) {
  return Status::InvalidInput(where + ": " + what);
}

// The shortest decimal that reads back as exactly `v` (so conversions lose nothing in print).
std::string Num(double v) {
  char buf[40];
  for (int p = 1; p <= 17; ++p) {
    std::snprintf(buf, sizeof(buf), "%.*g", p, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}
// The same as a C float literal (always with a '.' or exponent, then 'f').
std::string CNum(double v) {
  std::string s = Num(v);
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s + "f";
}

double OpNorm(const Mat3& m) { return Eigen::JacobiSVD<Mat3>(m).singularValues()(0); }
double RelErr(const Mat3& approx, const Mat3& m) { return OpNorm(approx - m) / OpNorm(m); }

std::string Percent(double x) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g%%", 100.0 * x);
  return buf;
}

bool Supports(Convention c, Sensor s) {
  switch (c) {
    case Convention::kNxp:
    case Convention::kMatlab:
      return s == kMag;
    default:
      return true;
  }
}

const char* Pretty(Convention c) {
  switch (c) {
    case Convention::kNxp: return "NXP Sensor Fusion";
    case Convention::kArduPilot: return "ArduPilot";
    case Convention::kPx4: return "PX4";
    case Convention::kFusion: return "x-io Fusion";
    case Convention::kMatlab: return "MATLAB magcal";
  }
  return "?";
}

// One sensor section of the trim being converted.
struct Input {
  bool present = false;
  SensorTrim<double> trim;
  double field_strength = NAN;  // magnetometer, in calibrated units
  double gravity = NAN;         // accelerometer: the g the calibration was scaled to, if recorded
  std::string raw_units;        // units of raw readings and offset ("" when not recorded)
  std::string cal_units;        // units of calibrated readings ("" when not recorded)
};

// The factor from magnetometer `units` to uT; false for units without a physical scale.
bool UnitsToMicroTesla(const std::string& units, double* factor) {
  static const std::map<std::string, double> kUnits = {
      {"uT", 1.0},     {"\xC2\xB5T", 1.0}, {"microtesla", 1.0}, {"nT", 1e-3},   {"mT", 1e3},
      {"T", 1e6},      {"gauss", 100.0},   {"G", 100.0},        {"Ga", 100.0},  {"mG", 0.1},
      {"mGauss", 0.1}, {"milligauss", 0.1}};
  const auto it = kUnits.find(units);
  if (it == kUnits.end()) return false;
  *factor = it->second;
  return true;
}

// Factors from the magnetometer's raw units (`raw`) and calibrated units (`cal`) to uT, for
// conventions that need physical units. Unrecorded units are taken as uT, with a note.
Status MagUnitFactors(const Input& in, Convention c, double* raw, double* cal,
                      std::vector<std::string>* notes) {
  std::string ru = in.raw_units.empty() ? in.cal_units : in.raw_units;
  std::string cu = in.cal_units.empty() ? ru : in.cal_units;
  if (ru.empty()) {
    notes->push_back("magnetometer units are not recorded in the trim: taken as uT");
    ru = cu = "uT";
  }
  for (const auto& [u, f, what] : {std::make_tuple(ru, raw, "raw readings"),
                                   std::make_tuple(cu, cal, "calibrated readings")}) {
    if (!UnitsToMicroTesla(u, f)) {
      return Status::InvalidInput(std::string("magnetometer: ") + Pretty(c) +
                                  " needs the field in physical units, but this trim's " + what +
                                  " are in '" + u + "'; calibrate a capture in uT or gauss");
    }
  }
  return Status::Ok();
}

// The offset the device should subtract: with temperature terms, evaluated at --at-temp, or
// (lossy) at the reference temperature; otherwise refused, since no target carries them.
Status EffectiveOffset(const Input& in, Sensor s, Convention c, const ConvertToOptions& o,
                       std::vector<std::string>* notes, Vec3* offset) {
  const SensorTrim<double>& t = in.trim;
  if (t.temp_order == 0) {
    *offset = t.offset;
    return Status::Ok();
  }
  if (std::isfinite(o.at_temp_c)) {
    *offset = t.OffsetAt(o.at_temp_c);
    notes->push_back(std::string(kSensorKey[s]) + ": temperature terms evaluated at " +
                     Num(o.at_temp_c) + " degC (" + Pretty(c) + " has no temperature model)");
    return Status::Ok();
  }
  if (o.lossy) {
    *offset = t.offset;
    notes->push_back(std::string(kSensorKey[s]) + ": temperature terms dropped, offset taken at " +
                     Num(t.temp_ref) + " degC (" + Pretty(c) + " has no temperature model)");
    return Status::Ok();
  }
  return Status::InvalidInput(std::string(kSensorKey[s]) + ": the offset depends on temperature (order " +
                              std::to_string(t.temp_order) + ") and " + Pretty(c) +
                              " has no place for it; give --at-temp C to evaluate it at one "
                              "temperature, or --lossy to use the reference temperature");
}

// Nearest symmetric matrix in the sense that matters here: the soft-iron factor W of the polar
// decomposition M = R W, dropping the rotation R (the magnetometer-to-accelerometer alignment).
Status SymmetricPart(const Mat3& m, Sensor s, Convention c, bool lossy,
                     std::vector<std::string>* notes, Mat3* out) {
  const Mat3 sym = 0.5 * (m + m.transpose());
  if (RelErr(sym, m) <= kExact) {
    *out = sym;
    return Status::Ok();
  }
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 r = svd.matrixU() * svd.matrixV().transpose();
  const Mat3 w = svd.matrixV() * svd.singularValues().asDiagonal() * svd.matrixV().transpose();
  const double angle_deg =
      std::acos(std::max(-1.0, std::min(1.0, 0.5 * (r.trace() - 1.0)))) * kRadToDeg;
  char detail[160];
  std::snprintf(detail, sizeof(detail),
                "its matrix includes a rotation of %.3g deg (magnetometer-to-accelerometer "
                "alignment) that %s's symmetric soft-iron matrix cannot hold",
                angle_deg, Pretty(c));
  if (!lossy) {
    return Status::InvalidInput(std::string(kSensorKey[s]) + ": " + detail +
                                "; --lossy keeps the soft-iron part in the magnetometer frame");
  }
  notes->push_back(std::string(kSensorKey[s]) + ": " + detail + "; dropped (calibrated " +
                   "directions turn by up to that angle)");
  *out = w;
  return Status::Ok();
}

Status DiagonalPart(const Mat3& m, Sensor s, Convention c, bool lossy,
                    std::vector<std::string>* notes, Mat3* out) {
  const Mat3 d = m.diagonal().asDiagonal();
  const double err = RelErr(d, m);
  if (err <= kExact) {
    *out = d;
    return Status::Ok();
  }
  const std::string what = std::string(kSensorKey[s]) + ": " + Pretty(c) +
                           " holds a per-axis scale only, and this matrix has misalignment terms "
                           "(off-diagonal share " + Percent(err) + ")";
  if (!lossy) return Status::InvalidInput(what + "; --lossy drops them");
  notes->push_back(what + "; dropped, changing calibrated readings by up to " + Percent(err));
  *out = d;
  return Status::Ok();
}

Status IdentityPart(const Mat3& m, Sensor s, Convention c, bool lossy,
                    std::vector<std::string>* notes) {
  const double err = RelErr(Mat3::Identity(), m);
  if (err <= kExact) return Status::Ok();
  const std::string what = std::string(kSensorKey[s]) + ": " + Pretty(c) +
                           " holds an offset only, and this trim has scale/misalignment (" +
                           Percent(err) + " of a reading)";
  if (!lossy) return Status::InvalidInput(what + "; --lossy drops them");
  notes->push_back(what + "; dropped, changing calibrated readings by up to " + Percent(err));
  return Status::Ok();
}

Status CheckRange(double v, double lo, double hi, const std::string& param, Convention c,
                  const char* why) {
  if (v >= lo && v <= hi) return Status::Ok();
  return Status::InvalidInput(param + " = " + Num(v) + " is outside " + Pretty(c) + "'s range " +
                              Num(lo) + ".." + Num(hi) + ": " + why);
}

// ArduPilot and PX4 apply offsets and scales to readings their drivers already converted to SI.
Status CheckSiRaw(const Input& in, Sensor s, Convention c) {
  const char* si = s == kAccel ? "m/s^2" : "rad/s";
  if (in.raw_units.empty() || in.raw_units == si) return Status::Ok();
  return Status::InvalidInput(std::string(kSensorKey[s]) + ": this trim maps raw readings in '" +
                              PrintableForMessage(in.raw_units) + "', but " + Pretty(c) +
                              " applies its offsets and scales to readings already in " + si +
                              "; calibrate a capture recorded in " + si);
}

// Fusion's sensitivities carry the conversion from trimlab's SI output to degrees/s and g.
Status CheckCalUnits(const Input& in, Sensor s, std::vector<std::string>* notes) {
  const char* si = s == kAccel ? "m/s^2" : "rad/s";
  if (in.cal_units.empty()) {
    notes->push_back(std::string(kSensorKey[s]) + ": calibrated units not recorded: taken as " + si);
    return Status::Ok();
  }
  if (in.cal_units == si) return Status::Ok();
  return Status::InvalidInput(std::string(kSensorKey[s]) + ": calibrated units '" +
                              PrintableForMessage(in.cal_units) + "' are not " + si +
                              "; Fusion's sensitivity would be wrong");
}

// ---- writers ---------------------------------------------------------------------------------

struct Prepared {
  bool present[3] = {false, false, false};
  Mat3 matrix[3];
  Vec3 offset[3];
  double field_strength_ut = NAN;
  double gravity = kStandardGravity;
};

std::string HeaderLine(const json& trim, const std::string& name, const char* comment) {
  std::string canonical;
  const bool ok = CanonicalTrimJson(trim, name, &canonical).ok();
  char id[16];
  std::snprintf(id, sizeof(id), "0x%08X", ok ? TrimIdOf(canonical) : 0u);
  std::string s = std::string(comment) + " trimlab " + TrimToolVersion() + ": device " +
                  trim["device_id"].get<std::string>();
  if (trim.contains("serial")) s += " (serial " + trim["serial"].get<std::string>() + ")";
  s += ", trim created " + trim["created"].get<std::string>() + ", trim id " + id + "\n";
  return s;
}

std::string WriteNxp(const Prepared& p, const std::string& head) {
  std::ostringstream o;
  o << head
    << "/* NXP Sensor Fusion magnetic calibration (magnetic.c, fInvertMagCal):\n"
       " *   fBc = finvW * (fBs - fV), in uT; fB is the geomagnetic field strength in uT. */\n";
  const Vec3& v = p.offset[kMag];
  for (int i = 0; i < 3; ++i) o << "fV[" << i << "] = " << CNum(v(i)) << ";\n";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      o << "finvW[" << r << "][" << c << "] = " << CNum(p.matrix[kMag](r, c)) << ";\n";
  if (std::isfinite(p.field_strength_ut)) {
    o << "fB = " << CNum(p.field_strength_ut) << ";\n";
    o << "fBSq = " << CNum(p.field_strength_ut * p.field_strength_ut) << ";\n";
  }
  return o.str();
}

std::string WriteArduPilot(const Prepared& p, const std::string& head) {
  std::ostringstream o;
  o << head << "# ArduPilot parameters (Mission Planner .param format: NAME,VALUE).\n";
  const char* axes = "XYZ";
  if (p.present[kMag]) {
    // corrected = [[DIA,ODI..]] * COMPASS_SCALE * (raw + COMPASS_OFS), milligauss.
    const Vec3 ofs = -p.offset[kMag] * 10.0;  // uT -> mGauss
    const Mat3& m = p.matrix[kMag];
    o << "# compass: field = [[DIA_X,ODI_X,ODI_Y],[ODI_X,DIA_Y,ODI_Z],[ODI_Y,ODI_Z,DIA_Z]]"
         " * COMPASS_SCALE * (raw + COMPASS_OFS), mGauss\n";
    for (int i = 0; i < 3; ++i) o << "COMPASS_OFS_" << axes[i] << "," << Num(ofs(i)) << "\n";
    for (int i = 0; i < 3; ++i) o << "COMPASS_DIA_" << axes[i] << "," << Num(m(i, i)) << "\n";
    o << "COMPASS_ODI_X," << Num(m(0, 1)) << "\nCOMPASS_ODI_Y," << Num(m(0, 2))
      << "\nCOMPASS_ODI_Z," << Num(m(1, 2)) << "\nCOMPASS_SCALE,1\n";
  }
  if (p.present[kAccel]) {
    o << "# accelerometer: accel = (raw - INS_ACCOFFS) .* INS_ACCSCAL, m/s^2\n";
    for (int i = 0; i < 3; ++i) o << "INS_ACCOFFS_" << axes[i] << "," << Num(p.offset[kAccel](i)) << "\n";
    for (int i = 0; i < 3; ++i) o << "INS_ACCSCAL_" << axes[i] << "," << Num(p.matrix[kAccel](i, i)) << "\n";
  }
  if (p.present[kGyro]) {
    o << "# gyroscope: gyro = raw - INS_GYROFFS, rad/s\n";
    for (int i = 0; i < 3; ++i) o << "INS_GYROFFS_" << axes[i] << "," << Num(p.offset[kGyro](i)) << "\n";
  }
  return o.str();
}

std::string WritePx4(const Prepared& p, const std::string& head) {
  std::ostringstream o;
  o << head << "# PX4 parameters (QGroundControl parameter file; type 9 = REAL32).\n";
  const char* axes = "XYZ";
  auto line = [&](const std::string& n, double v) { o << "1\t1\t" << n << "\t" << Num(v) << "\t9\n"; };
  o << "# Vehicle-Id\tComponent-Id\tName\tValue\tType\n";
  if (p.present[kMag]) {
    o << "# mag = S * (raw - CAL_MAG0_OFF), gauss; S = [[XSCALE,XODIAG,YODIAG],[XODIAG,YSCALE,"
         "ZODIAG],[YODIAG,ZODIAG,ZSCALE]]\n";
    const Vec3 off = p.offset[kMag] / 100.0;  // uT -> gauss
    const Mat3& m = p.matrix[kMag];
    for (int i = 0; i < 3; ++i) line(std::string("CAL_MAG0_") + axes[i] + "OFF", off(i));
    for (int i = 0; i < 3; ++i) line(std::string("CAL_MAG0_") + axes[i] + "SCALE", m(i, i));
    line("CAL_MAG0_XODIAG", m(0, 1));
    line("CAL_MAG0_YODIAG", m(0, 2));
    line("CAL_MAG0_ZODIAG", m(1, 2));
  }
  if (p.present[kAccel]) {
    o << "# accel = (raw - CAL_ACC0_OFF) .* CAL_ACC0_SCALE, m/s^2\n";
    for (int i = 0; i < 3; ++i) line(std::string("CAL_ACC0_") + axes[i] + "OFF", p.offset[kAccel](i));
    for (int i = 0; i < 3; ++i) line(std::string("CAL_ACC0_") + axes[i] + "SCALE", p.matrix[kAccel](i, i));
  }
  if (p.present[kGyro]) {
    o << "# gyro = raw - CAL_GYRO0_OFF, rad/s\n";
    for (int i = 0; i < 3; ++i) line(std::string("CAL_GYRO0_") + axes[i] + "OFF", p.offset[kGyro](i));
  }
  return o.str();
}

std::string FusionMatrixText(const Mat3& m) {
  std::string s = "{";
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) s += (r || c ? ", " : "") + CNum(m(r, c));
  return s + "}";
}
std::string FusionVectorText(const Vec3& v) {
  return "{" + CNum(v(0)) + ", " + CNum(v(1)) + ", " + CNum(v(2)) + "}";
}

std::string WriteFusion(const Prepared& p, const std::string& head) {
  std::ostringstream o;
  o << head
    << "/* x-io Fusion calibration (FusionCalibration.h / FusionModel.h):\n"
       " *   gyroscope, accelerometer: calibrated = misalignment * ((uncalibrated - offset) .* "
       "sensitivity)\n"
       " *   magnetometer: calibrated = softIronMatrix * (uncalibrated - hardIronOffset)\n"
       " * Fusion takes degrees/s and g: the sensitivities include 180/pi and 1/"
    << Num(p.gravity) << " m/s^2. */\n";
  const char* names[3][3] = {{"", "softIronMatrix", "hardIronOffset"},
                             {"accelerometerMisalignment", "accelerometerSensitivity",
                              "accelerometerOffset"},
                             {"gyroscopeMisalignment", "gyroscopeSensitivity", "gyroscopeOffset"}};
  for (int s : {kGyro, kAccel}) {
    if (!p.present[s]) continue;
    const double k = s == kGyro ? kRadToDeg : 1.0 / p.gravity;
    const Mat3& m = p.matrix[s];
    const Vec3 sens = k * m.diagonal();
    Mat3 mis = m * m.diagonal().cwiseInverse().asDiagonal();
    mis.diagonal().setOnes();  // exactly, not 1 - 1 ulp
    o << "const FusionMatrix " << names[s][0] << " = " << FusionMatrixText(mis) << ";\n"
      << "const FusionVector " << names[s][1] << " = " << FusionVectorText(sens) << ";\n"
      << "const FusionVector " << names[s][2] << " = " << FusionVectorText(p.offset[s]) << ";\n";
  }
  if (p.present[kMag]) {
    o << "const FusionMatrix softIronMatrix = " << FusionMatrixText(p.matrix[kMag]) << ";\n"
      << "const FusionVector hardIronOffset = " << FusionVectorText(p.offset[kMag]) << ";\n";
  }
  return o.str();
}

std::string WriteMatlab(const Prepared& p, const std::string& head) {
  // magcal: C = (D - b) * A with samples as rows, so A = matrix' and b = offset'.
  const Mat3 a = p.matrix[kMag].transpose();
  const Vec3& b = p.offset[kMag];
  std::ostringstream o;
  o << head
    << "% MATLAB magcal convention: C = (D - b) * A, one sample per row of D and C.\n"
    << "A = [";
  for (int r = 0; r < 3; ++r) {
    o << (r ? "; " : "") << Num(a(r, 0)) << " " << Num(a(r, 1)) << " " << Num(a(r, 2));
  }
  o << "];\nb = [" << Num(b(0)) << " " << Num(b(1)) << " " << Num(b(2)) << "];\n";
  if (std::isfinite(p.field_strength_ut)) o << "expmfs = " << Num(p.field_strength_ut) << ";\n";
  return o.str();
}

Status ResolveSensors(const std::vector<std::string>& names, bool* wanted) {
  for (int s = 0; s < 3; ++s) wanted[s] = names.empty();
  for (const std::string& n : names) {
    if (n == "magnetometer" || n == "mag") {
      wanted[kMag] = true;
    } else if (n == "accelerometer" || n == "accel") {
      wanted[kAccel] = true;
    } else if (n == "gyroscope" || n == "gyro") {
      wanted[kGyro] = true;
    } else {
      return Status::InvalidInput("unknown sensor '" + n +
                                  "' (magnetometer, accelerometer, gyroscope)");
    }
  }
  return Status::Ok();
}

// ---- readers ---------------------------------------------------------------------------------

struct Param {
  double value;
  int line;
};
using ParamMap = std::map<std::string, Param>;

bool ParseNumber(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(*v);
}

std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ',' || c == ' ' || c == '\t' || c == '\r') {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// Parameter files: "NAME,VALUE" (Mission Planner), "NAME VALUE" (MAVProxy), "param set NAME
// VALUE" (NuttX shell), "VEHICLE COMPONENT NAME VALUE TYPE" (QGroundControl). '#' starts a comment.
Status ParseParams(const std::string& text, const std::string& name, ParamMap* out) {
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    std::vector<std::string> f = SplitFields(line);
    if (f.empty()) continue;
    std::string key, value;
    if (f.size() == 4 && f[0] == "param" && f[1] == "set") {
      key = f[2];
      value = f[3];
    } else if (f.size() == 2) {
      key = f[0];
      value = f[1];
    } else if (f.size() == 5) {
      key = f[2];
      value = f[3];
    } else {
      return Status::InvalidInput(name + ":" + std::to_string(n) +
                                  ": expected NAME,VALUE (or a QGroundControl / param set line)");
    }
    double v;
    if (!ParseNumber(value, &v)) {
      return Status::InvalidInput(name + ":" + std::to_string(n) + ": value '" +
                                  PrintableForMessage(value) + "' of " + PrintableForMessage(key) +
                                  " is not a finite number");
    }
    if (out->count(key)) {
      return Status::InvalidInput(name + ":" + std::to_string(n) + ": " +
                                  PrintableForMessage(key) + " appears twice (first on line " +
                                  std::to_string((*out)[key].line) + ")");
    }
    (*out)[key] = Param{v, n};
  }
  return Status::Ok();
}

// Reads the X, Y, Z parameters named by `make` (COMPASS_OFS_X, CAL_MAG0_XOFF, ...). `found` says
// whether any is present; only some of the three is an error. Missing ones take `fallback`.
Status ReadTriple(const ParamMap& params, const std::string& name,
                  const std::function<std::string(char)>& make, bool* found, Vec3* v,
                  double fallback) {
  int count = 0;
  const char* axes = "XYZ";
  for (int i = 0; i < 3; ++i) {
    const auto it = params.find(make(axes[i]));
    if (it != params.end()) {
      (*v)(i) = it->second.value;
      ++count;
    } else {
      (*v)(i) = fallback;
    }
  }
  *found = count > 0;
  if (count > 0 && count < 3) {
    return Status::InvalidInput(name + ": only " + std::to_string(count) + " of " + make('X') +
                                ", " + make('Y') + ", " + make('Z') + " are given");
  }
  return Status::Ok();
}

json SectionJson(const Mat3& m, const Vec3& o) {
  SensorTrim<double> t;
  t.present = true;
  t.matrix = m;
  t.offset = o;
  return SensorTrimToJson(t);
}

// An accelerometer or gyroscope section with its calibrated unit (and raw unit when the source
// convention fixes it), in the unit fields every sensor section uses.
json SiSection(const Mat3& m, const Vec3& o, const char* unit, bool raw_is_si) {
  json s = SectionJson(m, o);
  s[kCalibratedUnitKey] = unit;
  if (raw_is_si) s[kRawUnitKey] = unit;
  return s;
}

struct Imported {
  json sections = json::object();
  std::vector<std::string> notes;
};

Status FromArduPilot(const ParamMap& p, const std::string& name, Imported* out) {
  auto suffix = [](const std::string& base) {
    return std::function<std::string(char)>([base](char a) { return base + "_" + a; });
  };
  bool found = false;
  Vec3 ofs, dia, odi;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("COMPASS_OFS"), &found, &ofs, 0.0));
  if (found) {
    bool any;
    TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("COMPASS_DIA"), &any, &dia, 0.0));
    TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("COMPASS_ODI"), &any, &odi, 0.0));
    // All-zero diagonals mean "no soft-iron correction" (AP_Compass_Backend::correct_field).
    if (dia.isZero(0.0)) dia = Vec3::Ones();
    Mat3 m;
    m << dia(0), odi(0), odi(1), odi(0), dia(1), odi(2), odi(1), odi(2), dia(2);
    double scale = 1.0;
    const auto it = p.find("COMPASS_SCALE");
    if (it != p.end()) {
      if (it->second.value >= 1.0 / kArduPilotMaxScale && it->second.value <= kArduPilotMaxScale) {
        scale = it->second.value;
      } else {
        out->notes.push_back("COMPASS_SCALE = " + Num(it->second.value) +
                             " is outside 1/1.5..1.5, where ArduPilot ignores it; ignored");
      }
    }
    // field = m * scale * (raw + ofs) in mGauss; in uT raw_uT = raw / 10.
    json s = SectionJson(scale * m, -ofs / 10.0);
    s[kRawUnitKey] = s[kCalibratedUnitKey] = "uT";
    out->sections["magnetometer"] = s;
    for (const char* mot : {"COMPASS_MOT_X", "COMPASS_MOT_Y", "COMPASS_MOT_Z"}) {
      const auto m_it = p.find(mot);
      if (m_it != p.end() && m_it->second.value != 0.0) {
        out->notes.push_back("COMPASS_MOT (throttle/current compensation) is not part of a "
                             "static trim; ignored");
        break;
      }
    }
  }
  Vec3 accoffs, accscal;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("INS_ACCOFFS"), &found, &accoffs, 0.0));
  bool have_scale;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("INS_ACCSCAL"), &have_scale, &accscal, 1.0));
  if (found || have_scale) {
    if (!(accscal.minCoeff() > 0.0)) {
      return Status::InvalidInput(name + ": INS_ACCSCAL must be positive");
    }
    out->sections["accelerometer"] = SiSection(accscal.asDiagonal(), accoffs, "m/s^2", true);
  }
  Vec3 gyroffs;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, suffix("INS_GYROFFS"), &found, &gyroffs, 0.0));
  if (found) {
    out->sections["gyroscope"] = SiSection(Mat3::Identity(), gyroffs, "rad/s", true);
    out->notes.push_back("INS_GYROFFS is re-estimated by ArduPilot at every boot; the imported "
                         "gyroscope offset is the one at the time the parameters were saved");
  }
  return Status::Ok();
}

Status FromPx4(const ParamMap& p, const std::string& name, Imported* out) {
  auto mid = [](const std::string& base, const std::string& tail) {
    return std::function<std::string(char)>([base, tail](char a) { return base + a + tail; });
  };
  bool found;
  Vec3 off, scale, odiag;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_MAG0_", "OFF"), &found, &off, 0.0));
  if (found) {
    bool any;
    TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_MAG0_", "SCALE"), &any, &scale, 1.0));
    TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_MAG0_", "ODIAG"), &any, &odiag, 0.0));
    const auto rot = p.find("CAL_MAG0_ROT");
    if (rot != p.end() && rot->second.value > 0.0) {
      return Status::InvalidInput(name + ":" + std::to_string(rot->second.line) +
                                  ": CAL_MAG0_ROT = " + Num(rot->second.value) +
                                  " rotates the calibrated field by one of PX4's rotation "
                                  "presets, which trimlab does not import; set it to 0 or -1 "
                                  "and apply the mounting rotation separately");
    }
    Mat3 m;
    m << scale(0), odiag(0), odiag(1), odiag(0), scale(1), odiag(2), odiag(1), odiag(2), scale(2);
    json s = SectionJson(m, off * 100.0);  // gauss -> uT
    s[kRawUnitKey] = s[kCalibratedUnitKey] = "uT";
    out->sections["magnetometer"] = s;
    Vec3 comp;
    TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_MAG0_", "COMP"), &any, &comp, 0.0));
    if (any && !comp.isZero(0.0)) {
      out->notes.push_back("CAL_MAG0_COMP (power compensation) is not part of a static trim; "
                           "ignored");
    }
  }
  Vec3 aoff, ascale;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_ACC0_", "OFF"), &found, &aoff, 0.0));
  bool have_scale;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_ACC0_", "SCALE"), &have_scale, &ascale, 1.0));
  if (found || have_scale) {
    if (!(ascale.minCoeff() > 0.0)) return Status::InvalidInput(name + ": CAL_ACC0_SCALE must be positive");
    out->sections["accelerometer"] = SiSection(ascale.asDiagonal(), aoff, "m/s^2", true);
  }
  Vec3 goff;
  TRIMLAB_RETURN_IF_ERROR(ReadTriple(p, name, mid("CAL_GYRO0_", "OFF"), &found, &goff, 0.0));
  if (found) out->sections["gyroscope"] = SiSection(Mat3::Identity(), goff, "rad/s", true);
  if (p.count("CAL_MAG0_ID") == 0 && p.count("CAL_ACC0_ID") == 0 && p.count("CAL_GYRO0_ID") == 0 &&
      !out->sections.empty()) {
    out->notes.push_back("no CAL_*0_ID in the file: make sure these values belong to the "
                         "intended sensor");
  }
  return Status::Ok();
}

// Removes /* */ and // comments (C) or % comments (MATLAB), keeping newlines for line numbers.
std::string StripComments(const std::string& text, bool matlab) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    if (matlab && text[i] == '%') {
      while (i < text.size() && text[i] != '\n') ++i;
      if (i < text.size()) out += '\n';
    } else if (!matlab && text.compare(i, 2, "//") == 0) {
      while (i < text.size() && text[i] != '\n') ++i;
      if (i < text.size()) out += '\n';
    } else if (!matlab && text.compare(i, 2, "/*") == 0) {
      i += 2;
      while (i < text.size() && text.compare(i, 2, "*/") != 0) {
        if (text[i] == '\n') out += '\n';
        ++i;
      }
      ++i;
    } else {
      out += text[i];
    }
  }
  return out;
}

int LineAt(const std::string& text, size_t pos) {
  int line = 1;
  for (size_t i = 0; i < pos && i < text.size(); ++i) line += text[i] == '\n';
  return line;
}

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

// A C number literal: decimal with an optional f/F suffix.
bool ParseCNumber(std::string s, double* v) {
  s = Trim(s);
  if (!s.empty() && (s.back() == 'f' || s.back() == 'F')) s.pop_back();
  return ParseNumber(s, v);
}

struct Statement {
  std::string lhs, rhs;
  int line;
};

// Splits C or MATLAB text into "lhs = rhs" statements at ';' (or newline for MATLAB) outside
// brackets and braces.
Status SplitStatements(const std::string& raw, const std::string& name, bool matlab,
                       std::vector<Statement>* out) {
  const std::string text = StripComments(raw, matlab);
  size_t start = 0;
  int depth = 0;
  for (size_t i = 0; i <= text.size(); ++i) {
    const char c = i < text.size() ? text[i] : ';';
    if (c == '[' || c == '{') ++depth;
    if (c == ']' || c == '}') --depth;
    if (depth < 0) {
      return Status::InvalidInput(name + ":" + std::to_string(LineAt(text, i)) +
                                  ": unbalanced bracket");
    }
    const bool end = depth == 0 && (c == ';' || (matlab && c == '\n'));
    if (!end) continue;
    const std::string piece = text.substr(start, i - start);
    const std::string st = Trim(piece);
    const size_t first = piece.find_first_not_of(" \t\r\n");
    const int line = LineAt(text, start + (first == std::string::npos ? 0 : first));
    start = i + 1;
    if (st.empty()) continue;
    const auto eq = st.find('=');
    if (eq == std::string::npos) {
      return Status::InvalidInput(name + ":" + std::to_string(line) + ": expected NAME = VALUE, got '" +
                                  PrintableForMessage(st, 40) + "'");
    }
    out->push_back({Trim(st.substr(0, eq)), Trim(st.substr(eq + 1)), line});
  }
  if (depth != 0) return Status::InvalidInput(name + ": unbalanced bracket at end of file");
  return Status::Ok();
}

// The numbers of a brace/bracket initializer, flattened.
Status NumbersOf(const std::string& rhs, const std::string& where, bool c_syntax,
                 std::vector<double>* out) {
  std::string cur;
  auto flush = [&]() -> Status {
    const std::string t = Trim(cur);
    cur.clear();
    if (t.empty()) return Status::Ok();
    double v;
    if (!(c_syntax ? ParseCNumber(t, &v) : ParseNumber(t, &v))) {
      return Status::InvalidInput(where + ": '" + PrintableForMessage(t) +
                                  "' is not a finite number");
    }
    out->push_back(v);
    return Status::Ok();
  };
  for (char c : rhs) {
    if (c == '{' || c == '}' || c == '[' || c == ']' || c == ',' || c == ';' || c == '\n' ||
        (!c_syntax && (c == ' ' || c == '\t'))) {
      TRIMLAB_RETURN_IF_ERROR(flush());
    } else {
      cur += c;
    }
  }
  return flush();
}

Status FromNxp(const std::string& text, const std::string& name, Imported* out) {
  std::vector<Statement> sts;
  TRIMLAB_RETURN_IF_ERROR(SplitStatements(text, name, false, &sts));
  Vec3 v = Vec3::Zero();
  Mat3 w = Mat3::Zero();
  int v_set = 0, w_set = 0;
  double b = NAN;
  std::vector<std::string> ignored;
  for (const Statement& s : sts) {
    std::string lhs = s.lhs;
    // Drop a struct prefix ("thisMagCal.", "pthisMagCal->") and a type ("float").
    for (const char* sep : {"->", "."}) {
      const auto at = lhs.rfind(sep);
      if (at != std::string::npos) lhs = lhs.substr(at + std::string(sep).size());
    }
    const auto sp = lhs.rfind(' ');
    if (sp != std::string::npos) lhs = lhs.substr(sp + 1);
    const std::string where = name + ":" + std::to_string(s.line);
    double value;
    if (!ParseCNumber(s.rhs, &value)) {
      return Status::InvalidInput(where + ": '" + PrintableForMessage(s.rhs) +
                                  "' is not a finite number");
    }
    int i = -1, j = -1;
    if (std::sscanf(lhs.c_str(), "fV[%d]", &i) == 1 && lhs.find("][") == std::string::npos) {
      if (i < 0 || i > 2) return Status::InvalidInput(where + ": fV index out of range");
      v(i) = value;
      v_set |= 1 << i;
    } else if (std::sscanf(lhs.c_str(), "finvW[%d][%d]", &i, &j) == 2) {
      if (i < 0 || i > 2 || j < 0 || j > 2) return Status::InvalidInput(where + ": finvW index out of range");
      w(i, j) = value;
      w_set |= 1 << (3 * i + j);
    } else if (lhs == "fB") {
      b = value;
    } else {
      ignored.push_back(lhs);
    }
  }
  if (v_set != 7 || w_set != 511) {
    return Status::InvalidInput(name + ": needs all of fV[0..2] and finvW[0..2][0..2] (has " +
                                std::to_string(__builtin_popcount(v_set)) + " of 3 and " +
                                std::to_string(__builtin_popcount(w_set)) + " of 9)");
  }
  json s = SectionJson(w, v);
  s[kRawUnitKey] = s[kCalibratedUnitKey] = "uT";
  if (std::isfinite(b)) s["field_strength"] = b;
  out->sections["magnetometer"] = s;
  if (!ignored.empty()) {
    std::string list;
    for (const auto& n : ignored) list += (list.empty() ? "" : ", ") + n;
    out->notes.push_back("ignored (no trim field): " + list);
  }
  return Status::Ok();
}

Status FromFusion(const std::string& text, const std::string& name, Imported* out) {
  std::vector<Statement> sts;
  TRIMLAB_RETURN_IF_ERROR(SplitStatements(text, name, false, &sts));
  std::map<std::string, std::vector<double>> values;
  std::map<std::string, int> lines;
  for (const Statement& s : sts) {
    std::string lhs = s.lhs;
    const auto sp = lhs.rfind(' ');
    if (sp != std::string::npos) lhs = lhs.substr(sp + 1);
    std::vector<double> nums;
    TRIMLAB_RETURN_IF_ERROR(NumbersOf(s.rhs, name + ":" + std::to_string(s.line), true, &nums));
    values[lhs] = nums;
    lines[lhs] = s.line;
  }
  auto get = [&](const std::string& key, size_t n, bool* found, std::vector<double>* v) -> Status {
    const auto it = values.find(key);
    *found = it != values.end();
    if (!*found) return Status::Ok();
    if (it->second.size() != n) {
      return Status::InvalidInput(name + ":" + std::to_string(lines[key]) + ": " + key + " needs " +
                                  std::to_string(n) + " numbers, has " +
                                  std::to_string(it->second.size()));
    }
    *v = it->second;
    return Status::Ok();
  };
  auto mat = [](const std::vector<double>& v) {
    Mat3 m;
    m << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    return m;
  };
  auto vec = [](const std::vector<double>& v) { return Vec3(v[0], v[1], v[2]); };
  const char* prefixes[2] = {"gyroscope", "accelerometer"};
  for (int k = 0; k < 2; ++k) {
    const std::string p = prefixes[k];
    bool fm, fs, fo;
    std::vector<double> m, s, o;
    TRIMLAB_RETURN_IF_ERROR(get(p + "Misalignment", 9, &fm, &m));
    TRIMLAB_RETURN_IF_ERROR(get(p + "Sensitivity", 3, &fs, &s));
    TRIMLAB_RETURN_IF_ERROR(get(p + "Offset", 3, &fo, &o));
    if (!fm && !fs && !fo) continue;
    if (!(fm && fs && fo)) {
      return Status::InvalidInput(name + ": " + p + " needs " + p + "Misalignment, " + p +
                                  "Sensitivity and " + p + "Offset");
    }
    // calibrated_fusion = mis * diag(sens) * (raw - offset) in deg/s or g.
    const double k_si = k == 0 ? 1.0 / kRadToDeg : kStandardGravity;
    const Mat3 m_si = k_si * mat(m) * vec(s).asDiagonal();
    out->sections[k == 0 ? "gyroscope" : "accelerometer"] =
        SiSection(m_si, vec(o), k == 0 ? "rad/s" : "m/s^2", false);
  }
  bool fm, fo;
  std::vector<double> m, o;
  TRIMLAB_RETURN_IF_ERROR(get("softIronMatrix", 9, &fm, &m));
  TRIMLAB_RETURN_IF_ERROR(get("hardIronOffset", 3, &fo, &o));
  if (fm != fo) return Status::InvalidInput(name + ": needs both softIronMatrix and hardIronOffset");
  if (fm) out->sections["magnetometer"] = SectionJson(mat(m), vec(o));
  out->notes.push_back("Fusion's calibrated degrees/s and g were converted to rad/s and m/s^2 "
                       "(g = 9.80665 m/s^2); the magnetometer keeps the units it was given in");
  return Status::Ok();
}

Status FromMatlab(const std::string& text, const std::string& name, Imported* out) {
  std::vector<Statement> sts;
  TRIMLAB_RETURN_IF_ERROR(SplitStatements(text, name, true, &sts));
  std::vector<double> a, b;
  std::vector<int> a_row_lengths;
  double expmfs = NAN;
  for (const Statement& s : sts) {
    const std::string where = name + ":" + std::to_string(s.line);
    if (s.lhs == "A") {
      // Rows end at ';' or newline inside the brackets.
      std::string body = s.rhs;
      if (body.size() < 2 || body.front() != '[' || body.back() != ']') {
        return Status::InvalidInput(where + ": A must be a bracketed 3-by-3 matrix");
      }
      body = body.substr(1, body.size() - 2);
      std::string row;
      std::istringstream rows(body);
      while (std::getline(rows, row, ';')) {
        std::istringstream lines(row);
        std::string l;
        while (std::getline(lines, l)) {
          std::vector<double> nums;
          TRIMLAB_RETURN_IF_ERROR(NumbersOf(l, where, false, &nums));
          if (nums.empty()) continue;
          a_row_lengths.push_back(static_cast<int>(nums.size()));
          a.insert(a.end(), nums.begin(), nums.end());
        }
      }
    } else if (s.lhs == "b") {
      TRIMLAB_RETURN_IF_ERROR(NumbersOf(s.rhs, where, false, &b));
    } else if (s.lhs == "expmfs") {
      if (!ParseNumber(s.rhs, &expmfs)) {
        return Status::InvalidInput(where + ": expmfs is not a finite number");
      }
    } else {
      out->notes.push_back("ignored MATLAB variable '" + s.lhs + "'");
    }
  }
  if (a.size() != 9 || a_row_lengths.size() != 3 || a_row_lengths[0] != 3 ||
      a_row_lengths[1] != 3 || a_row_lengths[2] != 3) {
    return Status::InvalidInput(name + ": needs A as a 3-by-3 matrix");
  }
  if (b.size() != 3) return Status::InvalidInput(name + ": needs b with 3 elements");
  Mat3 am;
  am << a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8];
  json s = SectionJson(am.transpose(), Vec3(b[0], b[1], b[2]));
  if (std::isfinite(expmfs)) s["field_strength"] = expmfs;
  out->sections["magnetometer"] = s;
  return Status::Ok();
}

}  // namespace

bool ParseConvention(const std::string& name, Convention* c) {
  static const std::map<std::string, Convention> kNames = {{"nxp", Convention::kNxp},
                                                           {"ardupilot", Convention::kArduPilot},
                                                           {"px4", Convention::kPx4},
                                                           {"fusion", Convention::kFusion},
                                                           {"matlab", Convention::kMatlab}};
  const auto it = kNames.find(name);
  if (it == kNames.end()) return false;
  *c = it->second;
  return true;
}

const char* ConventionName(Convention c) {
  switch (c) {
    case Convention::kNxp: return "nxp";
    case Convention::kArduPilot: return "ardupilot";
    case Convention::kPx4: return "px4";
    case Convention::kFusion: return "fusion";
    case Convention::kMatlab: return "matlab";
  }
  return "?";
}

namespace {

// Stage 1 of ConvertTrimTo: a sensor section as the converter sees it (trim, units, field
// strength, gravity from the section or its fit).
Status ReadInput(const json& sec, const std::string& where, Input* in) {
  in->present = true;
  TRIMLAB_RETURN_IF_ERROR(SensorTrimFromJson(sec, where, &in->trim));
  if (sec.contains("field_strength") && sec["field_strength"].is_number()) {
    in->field_strength = sec["field_strength"].get<double>();
  }
  SensorSectionUnits(sec, &in->raw_units, &in->cal_units);
  if (sec.contains("gravity") && sec["gravity"].is_number()) {
    in->gravity = sec["gravity"].get<double>();
  } else if (sec.contains("fit") && sec["fit"].is_object() && sec["fit"].contains("gravity") &&
             sec["fit"]["gravity"].is_number()) {
    in->gravity = sec["fit"]["gravity"].get<double>();
  }
  return Status::Ok();
}

// The magnetometer in `c`: units to uT for the physical conventions, the symmetric part for
// ArduPilot and PX4, PX4's scale limits.
Status MagnetometerMatrix(Input* in, Convention c, const ConvertToOptions& options,
                          std::vector<std::string>* notes, Prepared* p, Vec3* offset, Mat3* m) {
  const bool physical =
      c == Convention::kNxp || c == Convention::kArduPilot || c == Convention::kPx4;
  double raw_to_ut = 1.0, cal_to_ut = 1.0;
  if (physical) {
    TRIMLAB_RETURN_IF_ERROR(MagUnitFactors(*in, c, &raw_to_ut, &cal_to_ut, notes));
    // cal_uT = cal_to_ut * M * (raw_uT / raw_to_ut - offset)
    *m *= cal_to_ut / raw_to_ut;
    *offset *= raw_to_ut;
    in->trim.matrix = *m;
  }
  if (std::isfinite(in->field_strength)) p->field_strength_ut = in->field_strength * cal_to_ut;
  if (c == Convention::kArduPilot || c == Convention::kPx4) {
    TRIMLAB_RETURN_IF_ERROR(SymmetricPart(in->trim.matrix, kMag, c, options.lossy, notes, m));
  }
  if (c == Convention::kPx4) {
    for (int i = 0; i < 3; ++i) {
      TRIMLAB_RETURN_IF_ERROR(CheckRange((*m)(i, i), 0.1, 3.0,
                                         std::string("CAL_MAG0_") + "XYZ"[i] + "SCALE", c,
                                         "PX4 refuses such a scale"));
    }
  }
  return Status::Ok();
}

// The accelerometer in `c`: gravity, Fusion's units, the diagonal for ArduPilot and PX4 and
// their scale limits.
Status AccelerometerMatrix(const Input& in, Convention c, const ConvertToOptions& options,
                           std::vector<std::string>* notes, Prepared* p, Mat3* m) {
  if (std::isfinite(in.gravity)) p->gravity = in.gravity;
  if (c == Convention::kFusion) TRIMLAB_RETURN_IF_ERROR(CheckCalUnits(in, kAccel, notes));
  if (c != Convention::kArduPilot && c != Convention::kPx4) return Status::Ok();
  TRIMLAB_RETURN_IF_ERROR(CheckSiRaw(in, kAccel, c));
  TRIMLAB_RETURN_IF_ERROR(DiagonalPart(in.trim.matrix, kAccel, c, options.lossy, notes, m));
  const bool ap = c == Convention::kArduPilot;
  for (int i = 0; i < 3; ++i) {
    TRIMLAB_RETURN_IF_ERROR(CheckRange(
        (*m)(i, i), ap ? 0.8 : 0.1, ap ? 1.2 : 3.0,
        std::string(ap ? "INS_ACCSCAL_" : "CAL_ACC0_") + "XYZ"[i] + (ap ? "" : "SCALE"), c,
        "the scale is applied to readings already in m/s^2, so this trim (of raw counts, "
        "or far off nominal) cannot be expressed"));
  }
  return Status::Ok();
}

// The gyroscope in `c`: Fusion's units; ArduPilot and PX4 hold an offset only.
Status GyroscopeMatrix(const Input& in, Convention c, const ConvertToOptions& options,
                       std::vector<std::string>* notes, Mat3* m) {
  if (c == Convention::kFusion) TRIMLAB_RETURN_IF_ERROR(CheckCalUnits(in, kGyro, notes));
  if (c == Convention::kArduPilot || c == Convention::kPx4) {
    TRIMLAB_RETURN_IF_ERROR(CheckSiRaw(in, kGyro, c));
    TRIMLAB_RETURN_IF_ERROR(IdentityPart(in.trim.matrix, kGyro, c, options.lossy, notes));
    *m = Mat3::Identity();
  }
  return Status::Ok();
}

// Stage 2: one sensor section converted into `p` (matrix and offset in the convention's terms).
Status PrepareSensor(const json& sec, const std::string& name, Sensor s, Convention c,
                     const ConvertToOptions& options, std::vector<std::string>* notes,
                     Prepared* p) {
  const char* key = kSensorKey[s];
  Input in;
  TRIMLAB_RETURN_IF_ERROR(ReadInput(sec, name + ": " + key, &in));
  Vec3 offset;
  TRIMLAB_RETURN_IF_ERROR(EffectiveOffset(in, s, c, options, notes, &offset));
  Mat3 m = in.trim.matrix;
  if (s == kMag) {
    TRIMLAB_RETURN_IF_ERROR(MagnetometerMatrix(&in, c, options, notes, p, &offset, &m));
  } else if (s == kAccel) {
    TRIMLAB_RETURN_IF_ERROR(AccelerometerMatrix(in, c, options, notes, p, &m));
  } else {
    TRIMLAB_RETURN_IF_ERROR(GyroscopeMatrix(in, c, options, notes, &m));
  }
  if (c == Convention::kFusion && s != kMag) {
    for (int i = 0; i < 3; ++i) {
      if (!(std::fabs(m(i, i)) > 1e-12 * OpNorm(m))) {
        return Status::InvalidInput(std::string(key) +
                                    ": a zero diagonal element leaves Fusion's sensitivity "
                                    "undefined");
      }
    }
  }
  p->present[s] = true;
  p->matrix[s] = m;
  p->offset[s] = offset;
  return Status::Ok();
}

// Stage 3: the convention's own file text.
std::string WriteConvention(const Prepared& p, const json& trim, const std::string& name,
                            Convention c, std::vector<std::string>* notes) {
  const bool hash = c == Convention::kArduPilot || c == Convention::kPx4;
  const std::string head = HeaderLine(trim, name, hash ? "#" : c == Convention::kMatlab ? "%" : "//");
  switch (c) {
    case Convention::kNxp: return WriteNxp(p, head);
    case Convention::kArduPilot: return WriteArduPilot(p, head);
    case Convention::kPx4:
      notes->push_back("PX4 applies CAL_*0_* only to the sensor whose device id is in "
                       "CAL_*0_ID; set it to your sensor's id");
      return WritePx4(p, head);
    case Convention::kFusion: return WriteFusion(p, head);
    case Convention::kMatlab: return WriteMatlab(p, head);
  }
  return "";
}

}  // namespace

Status ConvertTrimTo(const json& trim, const std::string& name, Convention c,
                     const ConvertToOptions& options, std::string* text,
                     std::vector<std::string>* notes) {
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(trim, name));
  bool wanted[3];
  TRIMLAB_RETURN_IF_ERROR(ResolveSensors(options.sensors, wanted));
  std::vector<std::string> local;
  if (notes == nullptr) notes = &local;
  Prepared p;
  int converted = 0;
  for (int si = 0; si < 3; ++si) {
    const Sensor s = static_cast<Sensor>(si);
    const char* key = kSensorKey[s];
    if (!trim.contains(key)) {
      if (!options.sensors.empty() && wanted[s]) {
        return Bad(name, std::string("has no ") + key + " section to convert");
      }
      continue;
    }
    if (!wanted[s]) continue;
    if (!Supports(c, s)) {
      if (!options.sensors.empty()) {
        return Status::InvalidInput(std::string(Pretty(c)) + " has no " + key + " calibration");
      }
      notes->push_back(std::string(key) + ": " + Pretty(c) + " has no " + key +
                       " calibration; not converted");
      continue;
    }
    TRIMLAB_RETURN_IF_ERROR(PrepareSensor(trim[key], name, s, c, options, notes, &p));
    ++converted;
  }
  if (converted == 0) {
    return Bad(name, std::string("nothing to convert: ") + Pretty(c) +
                         (Supports(c, kAccel) ? " takes magnetometer, accelerometer and gyroscope"
                                              : " takes the magnetometer only") +
                         " sections, and the trim has none of them selected");
  }
  *text = WriteConvention(p, trim, name, c, notes);
  return Status::Ok();
}

Status ConvertTrimFrom(Convention c, const std::string& text, const ConvertFromOptions& options,
                       json* trim, std::vector<std::string>* notes) {
  const std::string name = options.input_name.empty() ? "input" : options.input_name;
  Imported im;
  switch (c) {
    case Convention::kArduPilot:
    case Convention::kPx4: {
      ParamMap params;
      TRIMLAB_RETURN_IF_ERROR(ParseParams(text, name, &params));
      TRIMLAB_RETURN_IF_ERROR(c == Convention::kArduPilot ? FromArduPilot(params, name, &im)
                                                          : FromPx4(params, name, &im));
      break;
    }
    case Convention::kNxp: TRIMLAB_RETURN_IF_ERROR(FromNxp(text, name, &im)); break;
    case Convention::kFusion: TRIMLAB_RETURN_IF_ERROR(FromFusion(text, name, &im)); break;
    case Convention::kMatlab: TRIMLAB_RETURN_IF_ERROR(FromMatlab(text, name, &im)); break;
  }
  if (im.sections.empty()) {
    return Bad(name, std::string("holds no calibration in the ") + Pretty(c) + " convention");
  }
  const std::string created = options.created.empty() ? TrimTimestampNow() : options.created;
  json t = NewTrim(options.identity, created);
  for (auto it = im.sections.begin(); it != im.sections.end(); ++it) {
    json s = it.value();
    s["provenance"] = {{"pipeline", "convert"},
                       {"capture", name},
                       {"model", std::string(ConventionName(c)) + " import"},
                       {"options", {{"from", ConventionName(c)}}},
                       {"created", created},
                       {"tool_version", TrimToolVersion()}};
    t[it.key()] = s;
  }
  TRIMLAB_RETURN_IF_ERROR(ValidateTrim(t, name + " (imported)"));
  if (notes != nullptr) notes->insert(notes->end(), im.notes.begin(), im.notes.end());
  *trim = std::move(t);
  return Status::Ok();
}

}  // namespace trimlab::calib
