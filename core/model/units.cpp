#include "core/model/units.hpp"

#include <numbers>
#include <string>

#include "core/common/error.hpp"

namespace epsqc {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct UnitInfo {
  std::string_view name;
  Quantity quantity;
  double factor;  // value_SI = factor * value_in_unit
};

// Spellings that appear in lab files; "\xC2\xB7" is the UTF-8 middle dot, "\xC2\xB2" is '²'.
constexpr UnitInfo kUnits[] = {
    {"s", Quantity::kTime, 1.0},
    {"ms", Quantity::kTime, 1e-3},
    {"rad", Quantity::kAngle, 1.0},
    {"deg", Quantity::kAngle, kDeg},
    {"m", Quantity::kLength, 1.0},
    {"mm", Quantity::kLength, 1e-3},
    {"N*m", Quantity::kTorque, 1.0},
    {"Nm", Quantity::kTorque, 1.0},
    {"N\xC2\xB7m", Quantity::kTorque, 1.0},
    {"N.m", Quantity::kTorque, 1.0},
    {"N*mm", Quantity::kTorque, 1e-3},
    {"N", Quantity::kForce, 1.0},
    {"kN", Quantity::kForce, 1e3},
    {"rad/s", Quantity::kAngularVelocity, 1.0},
    {"deg/s", Quantity::kAngularVelocity, kDeg},
    {"rpm", Quantity::kAngularVelocity, 2.0 * std::numbers::pi / 60.0},
    {"m/s", Quantity::kVelocity, 1.0},
    {"mm/s", Quantity::kVelocity, 1e-3},
    {"rad/s^2", Quantity::kAngularAcceleration, 1.0},
    {"rad/s2", Quantity::kAngularAcceleration, 1.0},
    {"rad/s\xC2\xB2", Quantity::kAngularAcceleration, 1.0},
    {"deg/s^2", Quantity::kAngularAcceleration, kDeg},
    {"deg/s2", Quantity::kAngularAcceleration, kDeg},
    {"deg/s\xC2\xB2", Quantity::kAngularAcceleration, kDeg},
};

// With the indefinite article, for "unit 'mm' is a length, but theta_sw is an angle".
std::string_view Describe(Quantity q) {
  switch (q) {
    case Quantity::kTime:
      return "a time";
    case Quantity::kAngle:
      return "an angle";
    case Quantity::kLength:
      return "a length";
    case Quantity::kTorque:
      return "a torque";
    case Quantity::kForce:
      return "a force";
    case Quantity::kAngularVelocity:
      return "an angular velocity";
    case Quantity::kVelocity:
      return "a velocity";
    case Quantity::kAngularAcceleration:
      return "an angular acceleration";
  }
  return "an unknown quantity";
}

std::string AcceptedUnits(Quantity q) {
  std::string out;
  for (const UnitInfo& u : kUnits) {
    if (u.quantity != q) continue;
    if (!out.empty()) out += ", ";
    out += u.name;
  }
  return out;
}

}  // namespace

const std::vector<ChannelInfo>& Channels() {
  static const std::vector<ChannelInfo> kChannels = {
      {"t", Quantity::kTime, "s", "time since excitation start"},
      {"T_in", Quantity::kTorque, "N*m", "assist torque at motor shaft"},
      {"T_dr", Quantity::kTorque, "N*m", "driver torque"},
      {"theta_sw", Quantity::kAngle, "rad", "steering wheel angle"},
      {"theta_pg", Quantity::kAngle, "rad", "pinion/gearbox angle"},
      {"theta_em", Quantity::kAngle, "rad", "motor angle"},
      {"x_r", Quantity::kLength, "m", "rack displacement"},
      {"omega_sw", Quantity::kAngularVelocity, "rad/s", "steering wheel angular velocity"},
      {"omega_pg", Quantity::kAngularVelocity, "rad/s", "pinion/gearbox angular velocity"},
      {"omega_em", Quantity::kAngularVelocity, "rad/s", "motor angular velocity"},
      {"v_r", Quantity::kVelocity, "m/s", "rack velocity"},
      {"alpha_sw", Quantity::kAngularAcceleration, "rad/s^2",
       "steering wheel angular acceleration"},
      {"T_tb", Quantity::kTorque, "N*m",
       "torsion bar torque k_tb*(theta_sw - theta_pg): the steering wheel torque"},
      {"z", Quantity::kLength, "m", "LuGre bristle deflection (worm gear)"},
      {"F_f", Quantity::kForce, "N", "LuGre friction force (worm gear)"},
      {"T_f", Quantity::kTorque, "N*m", "LuGre friction torque (worm gear)"},
  };
  return kChannels;
}

const ChannelInfo* FindChannel(std::string_view name) {
  for (const ChannelInfo& c : Channels()) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

double ToSiFactor(std::string_view channel, std::string_view unit, const std::string& source,
                  const std::string& location) {
  const ChannelInfo* info = FindChannel(channel);
  if (info == nullptr) {
    throw InputError(source, location, "unknown channel '" + std::string(channel) + "'");
  }
  if (unit.empty()) return 1.0;
  for (const UnitInfo& u : kUnits) {
    if (u.name != unit) continue;
    if (u.quantity == info->quantity) return u.factor;
    throw InputError(source, location,
                     "unit '" + std::string(unit) + "' is " + std::string(Describe(u.quantity)) +
                         ", but " + std::string(channel) + " is " +
                         std::string(Describe(info->quantity)) +
                         " (accepted: " + AcceptedUnits(info->quantity) + ")");
  }
  throw InputError(source, location,
                   "unknown unit '" + std::string(unit) + "' for channel " + std::string(channel) +
                       " (accepted: " + AcceptedUnits(info->quantity) + ")");
}

}  // namespace epsqc
