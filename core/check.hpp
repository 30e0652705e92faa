#pragma once
/// The end-of-line verdict for one measured trace of one unit against the tolerance bands of its
/// profile test (`epsqc check`, and later the daemon).
///
/// Bands live in the profile, per test (`tests.NAME.bands`), all SI:
///
///   {"envelope": {"T_tb": {"abs": 0.03, "rel": 0.05}, ...},   // |meas - bench| <= abs +
///   rel*|bench|
///    "metrics": {"rms": {"T_tb": 0.012}, "max": {"theta_sw": 0.004},  // of meas - bench
///                "lag": {"T_tb": 0.003},                  // |lag| by cross-correlation [s]
///                "theta_sw_final": [0.29, 0.33],          // mean over the last 0.2 s [rad]
///                "T_tb_peak": [1.7, 2.1]},                // max |T_tb| [N*m]
///    "parameters": {"lugre_worm.F_C": [0.5, 2.0]}}        // fitted on the unit's own trace
///
/// bench = the benchmark response: the profile's model simulated on the test at the trace's
/// sample times, sensor effects applied. The verdict is "pass", "fail" (a band is violated: the
/// unit is out of tolerance) or "invalid" (the station did not apply the test's excitation:
/// reason "input_mismatch"; not a unit failure). Every violation names the channel or metric,
/// the value, the limit and the time range.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/profile.hpp"
#include "core/trace.hpp"

namespace epsqc {

struct Violation {
  std::string kind;  ///< "envelope", "metric", "parameter"
  std::string name;  ///< channel, metric ("rms.T_tb", "theta_sw_final") or parameter address
  double value = 0;  ///< the measured value (envelope: the largest excess |dev| - allowed)
  double limit = 0;  ///< the limit it broke (envelope: the allowed |dev| at the worst sample)
  double t_from = 0, t_to = 0;  ///< time range [s] (the whole trace for a metric)
  std::string message;          ///< in words, with units, e.g. "worm friction F_C = 2.1x nominal"
};

struct CheckResult {
  std::string verdict;  ///< "pass", "fail", "invalid"
  std::string reason;   ///< for "invalid": "input_mismatch"; else empty
  std::string message;  ///< one sentence
  std::string test;
  std::vector<Violation> violations;
  nlohmann::json metrics = nlohmann::json::object();  ///< every computed metric, SI
};

/// Checks one measured trace (its `# test:` names the profile test). Throws InputError for bad
/// input (no test, unknown test, missing channel, too few samples); a T_in that does not follow
/// the excitation is the verdict "invalid", not an error. Throws InputError naming the field if
/// the test's bands are malformed.
CheckResult CheckUnit(const Profile& profile, const Trace& measured, const std::string& source);

nlohmann::json CheckResultToJson(const CheckResult& r);
std::string CheckResultText(const CheckResult& r);

}  // namespace epsqc
