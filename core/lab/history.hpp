#pragma once
/// A profile's model history: every applied model change is a version, with its error on the
/// measured traces it was judged on, so an engineer sees the error fall as effects are added.
///
///   "history": [
///     {"version": 1, "change": "initial model", "date": "2026-12-14T09:00:00Z",
///      "model": {...}, "traces": ["pulse.csv", "chirp.csv"],
///      "noise": {"T_tb": 0.005, "theta_sw": 0.0005},
///      "error": {"pulse": {"T_tb": 0.021, "theta_sw": 0.0006}, "chirp": {...}}},   // RMS, SI
///     {"version": 2, "change": "added rack_backlash (b = 0.00098 rad)", ...}]
///
/// The history is kept in the profile document (key "history") and written back with it.

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/ident/evaluation.hpp"

namespace epsqc {

struct HistoryEntry {
  int version = 0;
  std::string change;
  std::string date;  ///< ISO 8601 UTC
  nlohmann::json model;
  std::vector<std::string> traces;
  std::map<std::string, double> noise;
  /// Residual RMS per test and channel [SI].
  std::map<std::string, std::map<std::string, double>> error;
};

/// The history of a profile (empty if it has none). Throws InputError naming the field when the
/// "history" key is malformed.
std::vector<HistoryEntry> ProfileHistory(const Profile& profile, const std::string& source = "");

/// Deviations per test and channel (RMS pooled over the runs of each test).
std::map<std::string, std::map<std::string, double>> ErrorByTest(
    const std::vector<Measurement>& runs, const Deviations& d);

/// Replaces the profile's model by `new_model` and records the change. If the history is empty
/// the model before the change is recorded first, as version 1 "initial model" with `before`.
void RecordModelChange(Profile& profile, const Model& new_model, const std::string& change,
                       const std::vector<Measurement>& runs,
                       const std::map<std::string, double>& noise, const Deviations& before,
                       const Deviations& after);

/// Parameters the lab has added or changed since the profile's first recorded version: every
/// continuous parameter of an effect not in version 1's model (unless still at its default, so
/// never fitted), and every base parameter whose
/// value differs from version 1's. Empty without a history. A diagnosis refits these together
/// with its best candidates, so an effect applied in an earlier round (fitted while another was
/// still missing) can settle once the other is found.
std::vector<std::string> LabParameters(const Profile& profile);

nlohmann::json HistoryToJson(const std::vector<HistoryEntry>& history);
/// A table: version, change, then the error of each test and channel.
std::string HistoryText(const std::vector<HistoryEntry>& history);

}  // namespace epsqc
