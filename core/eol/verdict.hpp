#pragma once
/// The end-of-line verdict on one measured trace, and the kinds of band a failed unit violates,
/// with their JSON names next to them (the names stations, the database and the console read).

#include <array>
#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <string_view>

namespace epsqc {

/// pass: inside every band. fail: a band is violated, the unit is out of tolerance. invalid:
/// the station did not apply the test's excitation (T_in does not follow it), not a unit failure.
enum class Verdict { kPass, kFail, kInvalid };
inline constexpr std::array<std::string_view, 3> kVerdictNames = {"pass", "fail", "invalid"};

NLOHMANN_JSON_SERIALIZE_ENUM(Verdict, {{Verdict::kPass, "pass"},
                                       {Verdict::kFail, "fail"},
                                       {Verdict::kInvalid, "invalid"}})

/// "pass", "fail", "invalid".
constexpr std::string_view VerdictName(Verdict verdict) {
  return kVerdictNames[static_cast<std::size_t>(verdict)];
}
/// The verdict of that name, or nothing.
constexpr std::optional<Verdict> ParseVerdict(std::string_view name) {
  for (std::size_t i = 0; i < kVerdictNames.size(); ++i) {
    if (kVerdictNames[i] == name) return static_cast<Verdict>(i);
  }
  return std::nullopt;
}

/// What a violation broke: the tolerance envelope of a channel over time, a metric limit
/// (rms/max deviation, lag, a final value), or an identified parameter's limits.
enum class ViolationKind { kEnvelope, kMetric, kParameter };

NLOHMANN_JSON_SERIALIZE_ENUM(ViolationKind, {{ViolationKind::kEnvelope, "envelope"},
                                             {ViolationKind::kMetric, "metric"},
                                             {ViolationKind::kParameter, "parameter"}})

/// "envelope", "metric", "parameter".
constexpr std::string_view ViolationKindName(ViolationKind kind) {
  constexpr std::array<std::string_view, 3> kNames = {"envelope", "metric", "parameter"};
  return kNames[static_cast<std::size_t>(kind)];
}

}  // namespace epsqc
