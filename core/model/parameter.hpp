#pragma once
/// Declarations of physical parameters and states, in the manner of Drake's named vectors: each
/// carries its unit, a doc string, a default and its bounds, so that validation, fitting and help
/// texts all read the same table.

#include <limits>
#include <string>

namespace epsqc {

/// One scalar parameter of the model (a base parameter or an effect's), always SI.
struct ParamSpec {
  std::string name;  ///< bare name, e.g. "J_sw" or "b"
  std::string unit;  ///< SI unit as shown to users, e.g. "kg*m^2", "rad", "-"
  std::string doc;   ///< one line: what it is
  double default_value = 0.0;
  double lower = -std::numeric_limits<double>::infinity();  ///< inclusive unless lower_open
  double upper = std::numeric_limits<double>::infinity();   ///< inclusive
  bool lower_open = false;  ///< true: value must be > lower (inertias, stiffnesses)
  bool integer = false;     ///< discrete parameter (e.g. cogging order N); fits search it
};

/// Returns an empty string if `value` satisfies the spec, else the reason, e.g.
/// "must be > 0, got -1".
std::string CheckParamValue(const ParamSpec& spec, double value);

/// One state of an effect (e.g. the LuGre bristle deflection z [m]).
struct StateSpec {
  std::string name;  ///< e.g. "z"
  std::string unit;  ///< e.g. "m"
  /// Typical magnitude [unit]: the integrator's absolute tolerance for this state is
  /// tolerance * scale, so states of very different sizes are controlled alike.
  double scale = 1.0;
};

}  // namespace epsqc
