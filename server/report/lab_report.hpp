#pragma once
/// HTML reports of the model lab beyond compare: the diagnosis (candidates ranked, each with its
/// fitted values and residual after) and the model history (error against version).

#include <string>
#include <vector>

#include "core/lab/diagnose.hpp"
#include "core/lab/history.hpp"
#include "server/report/html.hpp"

namespace epsqc::report {

/// "Model history" section: residual RMS / noise against version per test and channel (a
/// chart) and the table of versions with their changes and errors in SI.
Section HistorySection(const std::vector<HistoryEntry>& history);

/// The report of `epsqc history --html`.
Document BuildHistoryDocument(const std::string& profile, const std::vector<HistoryEntry>& history);

/// The report of `epsqc diagnose --html`: verdict, noise, the candidates ranked with their
/// residual after (chart and table) and evidence, and the profile's history if it has one.
Document BuildDiagnosisDocument(const std::string& profile, const Diagnosis& d,
                                const std::vector<HistoryEntry>& history);

}  // namespace epsqc::report
