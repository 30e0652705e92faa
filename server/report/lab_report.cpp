#include "server/report/lab_report.hpp"

#include <cmath>
#include <set>

#include "core/common/format.hpp"

namespace epsqc::report {
namespace {

// A table cell: 4 significant digits, "-" for a value that is not a number.
std::string Cell(double v, int digits = 4) {
  return std::isfinite(v) ? FormatNumber(v, digits) : "-";
}

}  // namespace

Section HistorySection(const std::vector<HistoryEntry>& history) {
  Section s{"Model history: the error against version", {}};
  if (history.empty()) {
    s.blocks.push_back(
        Paragraph{"No history yet: it starts with the first 'epsqc diagnose "
                  "--apply-best' or 'epsqc fit --out-profile'."});
    return s;
  }
  std::set<std::pair<std::string, std::string>> columns;  // (test, channel)
  for (const HistoryEntry& e : history) {
    for (const auto& [test, channels] : e.error) {
      for (const auto& [c, v] : channels) columns.insert({test, c});
    }
  }
  Chart chart;
  chart.title = "residual RMS / noise per version (1 = down to the noise)";
  chart.x_axis = {"version", ""};
  chart.y_axis = {"residual / noise", "-"};
  for (const HistoryEntry& e : history) chart.x.push_back(e.version);
  for (const auto& [test, c] : columns) {
    Series series{test + " " + c, {}, {}, "", true};
    for (const HistoryEntry& e : history) {
      double v = NAN;
      const auto t = e.error.find(test);
      const auto n = e.noise.find(c);
      if (t != e.error.end() && t->second.contains(c) && n != e.noise.end() && n->second > 0) {
        v = t->second.at(c) / n->second;
      }
      series.y.push_back(v);
    }
    chart.series.push_back(std::move(series));
  }
  s.blocks.push_back(chart);
  Table table{
      "versions (residual RMS in SI: N*m for T_tb, rad for angles)", {"version", "date"}, {}};
  for (const auto& [test, c] : columns) table.header.push_back(test + " " + c);
  table.header.push_back("change");
  for (const HistoryEntry& e : history) {
    std::vector<std::string> row = {std::to_string(e.version), e.date};
    for (const auto& [test, c] : columns) {
      const auto t = e.error.find(test);
      double v = NAN;
      if (t != e.error.end() && t->second.contains(c)) v = t->second.at(c);
      const auto n = e.noise.find(c);
      std::string cell = Cell(v);
      if (n != e.noise.end() && n->second > 0 && std::isfinite(v)) {
        cell += " (" + Cell(v / n->second, 3) + "x)";
      }
      row.push_back(cell);
    }
    row.push_back(e.change);
    table.rows.push_back(std::move(row));
  }
  s.blocks.push_back(table);
  return s;
}

Document BuildHistoryDocument(const std::string& profile,
                              const std::vector<HistoryEntry>& history) {
  Document doc;
  doc.title = "epsqc history: " + profile;
  doc.subtitle = std::to_string(history.size()) + " model versions";
  doc.sections.push_back(HistorySection(history));
  return doc;
}

Document BuildDiagnosisDocument(const std::string& profile, const Diagnosis& d,
                                const std::vector<HistoryEntry>& history) {
  Document doc;
  doc.title = "epsqc diagnose: " + ToString(d.verdict);
  doc.subtitle = "profile " + profile;
  Section summary{"Verdict", {}};
  summary.blocks.push_back(Paragraph{d.summary});
  Table noise{"noise estimated from the data, and the profile model's residual",
              {"channel", "noise", "residual RMS", "residual / noise"},
              {}};
  for (const auto& [c, v] : d.noise) {
    const auto it = d.baseline.pooled.find(c);
    noise.rows.push_back({c, Cell(v), it == d.baseline.pooled.end() ? "-" : Cell(it->second.rms),
                          it == d.baseline.pooled.end() ? "-" : Cell(it->second.ratio, 3)});
  }
  summary.blocks.push_back(noise);
  doc.sections.push_back(summary);

  Section ranked{"Candidates, best first", {}};
  Chart chart;
  chart.title = "worst residual / noise after fitting each candidate (rank on x)";
  chart.x_axis = {"rank", ""};
  chart.y_axis = {"residual / noise", "-"};
  Series after{"after the candidate", {}, {}, "", true};
  Series before{"profile model", {}, {}, "#888888", false};
  for (std::size_t k = 0; k < d.candidates.size(); ++k) {
    chart.x.push_back(static_cast<double>(k + 1));
    after.y.push_back(d.candidates[k].worst_ratio);
    before.y.push_back(d.baseline_worst_ratio);
  }
  chart.series = {before, after};
  ranked.blocks.push_back(chart);
  Table table{"",
              {"rank", "kind", "candidate", "fitted (± standard error)", "BIC change",
               "worst residual / noise", "evidence"},
              {}};
  for (std::size_t k = 0; k < d.candidates.size(); ++k) {
    const CandidateOutcome& o = d.candidates[k];
    std::string fitted;
    for (const auto& [name, v] : o.discrete) fitted += name + " = " + Cell(v) + "; ";
    for (const FittedParameter& p : o.fit.fitted) {
      fitted +=
          p.name + " = " + Cell(p.value) +
          (p.identifiable && std::isfinite(p.std_error) ? " ± " + Cell(p.std_error, 2)
                                                        : std::string(" (not identifiable)")) +
          " " + p.unit + "; ";
    }
    table.rows.push_back({std::to_string(k + 1), ToString(o.kind),
                          o.label + (o.channel.empty() ? "" : " on " + o.channel), fitted,
                          Cell(o.delta_bic, 5), Cell(o.worst_ratio, 3), o.evidence});
  }
  ranked.blocks.push_back(table);
  doc.sections.push_back(ranked);
  if (!history.empty()) doc.sections.push_back(HistorySection(history));
  return doc;
}

}  // namespace epsqc::report
