#pragma once
// What a line station sends: the paper profile's units as synthetic traces (model plus station
// noise, seeded), and the JSON and CSV submissions of interface.md made from them.

#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"
#include "tests/support/lab_util.hpp"

namespace epsqc::testing {

inline const Profile& Paper() {
  static const Profile p =
      LoadProfile(std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json");
  return p;
}

// A unit's pulse trace (paper model plus station noise), optionally with a defect.
inline const Trace& GoodPulse(std::uint64_t seed = 11) {
  static std::map<std::uint64_t, Trace> cache;
  if (!cache.contains(seed)) {
    cache[seed] = SyntheticMeasurement(Paper(), Paper().model, "pulse", seed).trace;
  }
  return cache[seed];
}

inline const Trace& RackFrictionPulse() {
  static const Trace t =
      SyntheticMeasurement(
          Paper(), WithEffect(Paper().model, {{"type", "rack_coulomb"}, {"params", {{"F", 40.0}}}}),
          "pulse", 21)
          .trace;
  return t;
}

inline const Trace& DoubleWormFrictionPulse() {
  static const Trace t =
      SyntheticMeasurement(
          Paper(),
          WithParameter(
              Paper().model, "lugre_worm.F_C",
              2 * Paper().model.nominal()[Paper().model.ParameterIndex("lugre_worm.F_C")]),
          "pulse", 31)
          .trace;
  return t;
}

// `submission` with its measured_at set to `time` (ISO-8601).
inline nlohmann::json MeasuredAt(nlohmann::json submission, const std::string& time) {
  submission["measured_at"] = time;
  return submission;
}

inline nlohmann::json SubmissionJson(const Trace& trace, const std::string& serial,
                                     const std::string& station = "L1-EOL-03",
                                     const std::string& key = "") {
  nlohmann::json channels = nlohmann::json::object();
  for (std::size_t i = 0; i < trace.channel_names.size(); ++i) {
    channels[trace.channel_names[i]] = trace.columns[i];
  }
  nlohmann::json j = {{"serial", serial},
                      {"station", station},
                      {"profile", "sp-eps-paper"},
                      {"test", trace.meta("test").value_or("pulse")},
                      {"measured_at", "2026-12-14T07:12:00Z"},
                      {"channels", channels}};
  if (!key.empty()) j["idempotency_key"] = key;
  return j;
}

inline std::string SubmissionCsv(const Trace& trace, const std::string& serial,
                                 const std::string& station = "L1-EOL-03") {
  Trace t = trace;
  t.metadata.clear();
  t.set_meta("test", trace.meta("test").value_or("pulse"));
  t.set_meta("serial", serial);
  t.set_meta("station", station);
  t.set_meta("profile", "sp-eps-paper");
  t.set_meta("measured_at", "2026-12-14T07:13:00Z");
  std::ostringstream out;
  WriteTraceCsv(t, out);
  return out.str();
}

}  // namespace epsqc::testing
