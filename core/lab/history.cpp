#include "core/lab/history.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <set>
#include <sstream>

#include "core/common/error.hpp"
#include "core/ident/evaluation.hpp"

namespace epsqc {
namespace {

std::string UtcNow() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

std::map<std::string, std::map<std::string, double>> ErrorByTest(
    const std::vector<Measurement>& runs, const Deviations& d) {
  std::map<std::string, std::map<std::string, std::pair<double, std::size_t>>> acc;
  for (std::size_t r = 0; r < runs.size() && r < d.per_run.size(); ++r) {
    for (const auto& [c, dev] : d.per_run[r]) {
      auto& a = acc[runs[r].test][c];
      a.first += dev.rms * dev.rms * static_cast<double>(dev.samples);
      a.second += dev.samples;
    }
  }
  std::map<std::string, std::map<std::string, double>> out;
  for (const auto& [test, channels] : acc) {
    for (const auto& [c, a] : channels) out[test][c] = std::sqrt(a.first / a.second);
  }
  return out;
}

void RecordModelChange(Profile& profile, const Model& new_model, const std::string& change,
                       const std::vector<Measurement>& runs,
                       const std::map<std::string, double>& noise, const Deviations& before,
                       const Deviations& after) {
  std::vector<HistoryEntry>& history = profile.history;
  std::vector<std::string> traces;
  for (const Measurement& m : runs) traces.push_back(m.source);
  const std::string now = UtcNow();
  if (history.empty()) {
    history.push_back({1, "initial model", now, profile.model.ToJson(), traces, noise,
                       ErrorByTest(runs, before)});
  }
  history.push_back({history.back().version + 1, change, now, new_model.ToJson(), traces, noise,
                     ErrorByTest(runs, after)});
  profile.model = new_model;
}

std::vector<std::string> LabParameters(const Profile& profile) {
  const std::vector<HistoryEntry>& history = profile.history;
  std::vector<std::string> out;
  if (history.empty()) return out;
  const nlohmann::json& first = history.front().model;
  std::set<std::string> first_effects;
  for (const nlohmann::json& e : first.value("effects", nlohmann::json::array())) {
    first_effects.insert(e.value("name", e.value("type", std::string())));
  }
  const nlohmann::json first_params = first.value("parameters", nlohmann::json::object());
  const Model& model = profile.model;
  for (std::size_t k = 0; k < model.num_parameters(); ++k) {
    const std::string name = model.ParameterName(k);
    if (model.ParameterSpec(k).integer) continue;
    const std::size_t dot = name.find('.');
    if (dot == std::string::npos) {
      if (first_params.contains(name) && first_params[name].is_number() &&
          first_params[name].get<double>() != model.nominal()[k]) {
        out.push_back(name);
      }
    } else if (!first_effects.contains(name.substr(0, dot)) &&
               model.nominal()[k] != model.ParameterSpec(k).default_value) {
      // An effect's parameter still at its default was not fitted when the effect was added
      // (a regularisation width such as rack_coulomb.v_eps): freeing it later adds a direction
      // the data hardly see, confounded with the ones they do.
      out.push_back(name);
    }
  }
  return out;
}

std::string HistoryText(const std::vector<HistoryEntry>& history) {
  if (history.empty()) {
    return "no model history yet: it starts with the first 'diagnose --apply-best' or "
           "'fit --out-profile'\n";
  }
  std::set<std::pair<std::string, std::string>> columns;  // (test, channel)
  for (const HistoryEntry& e : history) {
    for (const auto& [test, channels] : e.error) {
      for (const auto& [c, v] : channels) columns.insert({test, c});
    }
  }
  std::ostringstream s;
  s << "version";
  // fmt::bytes: padded by bytes, as printf's %16s was (a plain string pads by display width).
  for (const auto& [test, c] : columns) s << fmt::format("  {:>16}", fmt::bytes(test + "/" + c));
  s << "  change\n";
  for (const HistoryEntry& e : history) {
    s << fmt::format("{:>7}", e.version);
    for (const auto& [test, c] : columns) {
      const auto t = e.error.find(test);
      double v = NAN;
      if (t != e.error.end() && t->second.contains(c)) v = t->second.at(c);
      const auto n = e.noise.find(c);
      if (n != e.noise.end() && n->second > 0 && std::isfinite(v)) {
        s << fmt::format("  {:>9.3g} ({:>4.2f}x)", v, v / n->second);
      } else {
        s << fmt::format("  {:>16.3g}", v);
      }
    }
    s << "  " << e.change << "\n";
  }
  s << "(residual RMS in SI units: N*m for T_tb, rad for angles; in brackets: x the noise)\n";
  return s.str();
}

Deviations ModelDeviations(const Model& model, const Profile& profile,
                           const std::vector<Measurement>& runs,
                           const std::map<std::string, double>& noise) {
  const Evaluator evaluator(model, profile, runs, LabSimulationOptions());
  return ComputeDeviations(runs, evaluator.Simulate(model.nominal()), noise);
}

void ApplyModel(Profile& profile, const Model& new_model, const std::string& change,
                const std::vector<Measurement>& runs, const std::map<std::string, double>& noise) {
  const Deviations before = ModelDeviations(profile.model, profile, runs, noise);
  const Deviations after = ModelDeviations(new_model, profile, runs, noise);
  RecordModelChange(profile, new_model, change, runs, noise, before, after);
}

}  // namespace epsqc
