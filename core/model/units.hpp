#pragma once
/// Channels of docs/model.md §6 and the units accepted for them at the edges (CSV headers, JSON).
/// Inside epsqc everything is SI; these functions are the only place units are interpreted.

#include <string>
#include <string_view>
#include <vector>

namespace epsqc {

/// Physical dimension of a channel, which decides the units it accepts.
enum class Quantity {
  kTime,
  kAngle,
  kLength,
  kTorque,
  kForce,
  kAngularVelocity,
  kVelocity,
  kAngularAcceleration
};

struct ChannelInfo {
  std::string_view name;  ///< e.g. "theta_sw"
  Quantity quantity;
  std::string_view si_unit;  ///< unit written in CSV headers, e.g. "rad", "N*m"
  std::string_view meaning;  ///< one line, for help texts
};

/// All channels of docs/model.md §6, in the spec's order.
const std::vector<ChannelInfo>& Channels();

/// The channel of that name, or nullptr if it is not a known channel.
const ChannelInfo* FindChannel(std::string_view name);

/// Factor f such that value_SI = f * value_in_unit, for a unit of the channel's quantity.
/// Accepted at least: s, ms; rad, deg; m, mm; N*m, Nm, N·m, N*mm; N; rad/s, deg/s; m/s, mm/s;
/// rad/s^2, deg/s^2. An empty unit means SI (factor 1). Throws InputError(source, location,
/// "unknown unit 'X' for channel C (accepted: ...)") for an unknown unit or one of the wrong
/// dimension ("unit 'mm' is a length, but theta_sw is an angle").
double ToSiFactor(std::string_view channel, std::string_view unit, const std::string& source,
                  const std::string& location);

}  // namespace epsqc
