#pragma once
/// The tolerance bands of one profile test (`tests.NAME.bands`), all SI:
///
///   {"envelope": {"T_tb": {"abs": 0.03, "rel": 0.05,        // |meas - bench| <= abs + rel*|bench|
///                          "windows": [{"from": 0.0, "to": 0.5, "abs": 0.01, "rel": 0}]}, ...},
///    "metrics": {"rms": {"T_tb": 0.012}, "max": {"theta_sw": 0.004},  // of meas - bench
///                "lag": {"T_tb": 0.003},                  // |lag| by cross-correlation [s]
///                "theta_sw_final": [0.29, 0.33],          // mean over the last 0.2 s [rad]
///                "T_tb_peak": [1.7, 2.1]},                // max |T_tb| [N*m]
///    "parameters": {"lugre_worm.F_C": [0.5, 2.0]}}        // identified on the unit's own trace
///
/// An envelope window overrides the band's abs/rel (a key it omits keeps the band's value) for
/// the samples with from <= t < to; windows must not overlap.
///
/// Parsed once, with the profile (ParseProfile), into TestBands; what they mean for a unit is
/// core/eol/check.hpp. Whether the channels and parameters they name exist in the profile's
/// model is checked where the model's outputs are known, when a check is prepared
/// (CheckBandsAgainstModel in core/eol/check.hpp).

#include <array>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace epsqc {

/// One time window of an envelope band: its abs/rel hold for samples with from <= t < to.
struct EnvelopeWindow {
  double from = 0, to = 0;  ///< [s]
  double abs = 0;           ///< [channel unit, SI]
  double rel = 0;           ///< [-], of |bench|
};

/// The envelope of one channel: |meas - bench| <= abs + rel * |bench| at every sample.
struct EnvelopeBand {
  std::string channel;
  double abs = 0, rel = 0;              ///< where no window holds
  std::vector<EnvelopeWindow> windows;  ///< sorted by `from`, not overlapping
  /// Index of the window that holds time t [s], or -1 (the band's own abs/rel).
  int WindowAt(double t) const;
};

/// A limit [lower, upper] on a physical parameter of the unit, by address ("lugre_worm.F_C").
struct ParameterBand {
  std::string name;
  double lower = 0, upper = 0;  ///< [the parameter's unit, SI]
};

/// The bands of one test, parsed and validated.
struct TestBands {
  std::vector<EnvelopeBand> envelope;  ///< by channel name
  /// "rms", "max", "lag" -> channel -> largest allowed |value| [channel unit; lag: s].
  std::map<std::string, std::map<std::string, double>> limits;
  std::optional<std::array<double, 2>> theta_sw_final;  ///< [rad]
  std::optional<std::array<double, 2>> T_tb_peak;       ///< [N*m]
  std::vector<ParameterBand> parameters;                ///< by address
};

/// Parses the bands document `j` found at `field` (e.g. "tests.pulse.bands"). Throws
/// InputError naming the field (e.g. "tests.pulse.bands.envelope.T_tb.windows[1].from") for
/// anything malformed: a negative or non-numeric tolerance, a range with lower > upper, a window
/// with from >= to or overlapping another, an unknown key.
TestBands ParseBands(const nlohmann::json& j, const std::string& source, const std::string& field);

/// The bands as profile JSON (what ParseBands reads back): every envelope band with its abs and
/// rel, every window with all four keys.
void to_json(nlohmann::json& j, const TestBands& bands);

}  // namespace epsqc
