#pragma once
/// A profile's model history, as profile data: every applied model change is a version, with
/// its error on the measured traces it was judged on, so an engineer sees the error fall as
/// effects are added (docs/model-lab.md). Parsed with the profile (ParseProfile), written back
/// with it (ProfileToJson); the lab appends to it (core/lab/history.hpp).
///
///   "history": [
///     {"version": 1, "change": "initial model", "date": "2026-12-14T09:00:00Z",
///      "model": {...}, "traces": ["pulse.csv", "chirp.csv"],
///      "noise": {"T_tb": 0.005, "theta_sw": 0.0005},
///      "error": {"pulse": {"T_tb": 0.021, "theta_sw": 0.0006}, "chirp": {...}}},   // RMS, SI
///     {"version": 2, "change": "added rack_backlash (b = 0.00098 rad)", ...}]

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace epsqc {

struct HistoryEntry {
  int version = 0;
  std::string change;
  std::string date;                     ///< ISO 8601 UTC
  nlohmann::json model;                 ///< the model of this version, as the profile's "model" key
  std::vector<std::string> traces;      ///< the traces it was judged on
  std::map<std::string, double> noise;  ///< noise level per channel [SI]
  /// Residual RMS per test and channel [SI].
  std::map<std::string, std::map<std::string, double>> error;
};

/// The "history" key of a profile document: an array of versions, each with at least
/// "version" (a whole number, increasing) and "error". Throws InputError naming `source` and
/// the field (history[k].error.pulse.T_tb) of the first thing wrong.
std::vector<HistoryEntry> ParseHistory(const nlohmann::json& history, const std::string& source);

nlohmann::json HistoryToJson(const std::vector<HistoryEntry>& history);

}  // namespace epsqc
