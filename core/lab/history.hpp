#pragma once
/// The lab's side of a profile's model history (the data: core/model/history.hpp): recording a
/// model change with its error before and after, the parameters the lab has touched, the table.
///
/// The history is kept in the profile document (key "history") and written back with it.

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/ident/evaluation.hpp"
#include "core/model/history.hpp"

namespace epsqc {

/// Deviations per test and channel (RMS pooled over the runs of each test).
std::map<std::string, std::map<std::string, double>> ErrorByTest(
    const std::vector<Measurement>& runs, const Deviations& d);

/// Replaces the profile's model by `new_model` and records the change. If the history is empty
/// the model before the change is recorded first, as version 1 "initial model" with `before`.
void RecordModelChange(Profile& profile, const Model& new_model, const std::string& change,
                       const std::vector<Measurement>& runs,
                       const std::map<std::string, double>& noise, const Deviations& before,
                       const Deviations& after);

/// The deviations of `model` from the runs: the lab's evaluator (LabSimulationOptions) at the
/// model's nominal parameters, scaled by `noise` (ComputeDeviations).
Deviations ModelDeviations(const Model& model, const Profile& profile,
                           const std::vector<Measurement>& runs,
                           const std::map<std::string, double>& noise);

/// A lab result applied from its model alone: RecordModelChange with the deviations before
/// (the profile's model) and after (`new_model`) computed on the runs. What the daemon stores
/// when it applies a job that another daemon ran (the diagnosis itself is not kept, its
/// candidates' models are).
void ApplyModel(Profile& profile, const Model& new_model, const std::string& change,
                const std::vector<Measurement>& runs, const std::map<std::string, double>& noise);

/// Parameters the lab has added or changed since the profile's first recorded version: every
/// continuous parameter of an effect not in version 1's model (unless still at its default, so
/// never fitted), and every base parameter whose
/// value differs from version 1's. Empty without a history. A diagnosis refits these together
/// with its best candidates, so an effect applied in an earlier round (fitted while another was
/// still missing) can settle once the other is found.
std::vector<std::string> LabParameters(const Profile& profile);

/// A table: version, change, then the error of each test and channel.
std::string HistoryText(const std::vector<HistoryEntry>& history);

}  // namespace epsqc
