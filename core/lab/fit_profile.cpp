#include "core/lab/fit_profile.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/format.hpp"

namespace epsqc {
namespace {

std::string Num(double v, int digits = 4) { return FormatNumber(v, digits); }

// Candidate start magnitudes for a parameter at 0: decades inside its bounds, both signs if
// allowed. A user's new expression parameter has no natural scale, so the data choose one.
std::vector<double> DecadeStarts(const ParamSpec& spec) {
  std::vector<double> out;
  for (int e = -9; e <= 9; ++e) {
    const double v = std::pow(10.0, e);
    if (v <= spec.upper && (v > spec.lower || (v == spec.lower && !spec.lower_open))) {
      out.push_back(v);
    }
    if (-v >= spec.lower && -v < spec.upper) out.push_back(-v);
  }
  return out;
}

nlohmann::json Dev(const Deviations& d) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [c, v] : d.pooled) {
    out[c] = {
        {"rms", v.rms}, {"max", v.max_abs}, {"ratio", v.ratio}, {"fit_percent", v.fit_percent}};
  }
  return out;
}

}  // namespace

ProfileFit FitProfile(const Profile& profile, const std::vector<Measurement>& runs,
                      const std::vector<std::string>& free, int threads) {
  if (threads <= 0) threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  if (free.empty()) throw InputError("", "--free", "name at least one parameter to fit");
  ProfileFit out;
  out.free = free;
  const Model& model = profile.model;
  std::vector<FreeParameter> fp;
  std::vector<double> start = model.nominal();
  for (const std::string& name : free) {
    const std::size_t index = model.ParameterIndex(name, "", "--free " + name);
    for (const FreeParameter& p : fp) {
      if (p.index == index) throw InputError("", "--free " + name, "named twice");
    }
    const ParamSpec& spec = model.ParameterSpec(index);
    if (spec.integer) {
      throw InputError("", "--free " + name,
                       "is discrete (an integer such as a cogging order): set it in the profile, "
                       "or let 'epsqc diagnose' search it");
    }
    const double v = start[index];
    fp.push_back({index, std::abs(v) > 0 ? std::abs(v) : 1.0});
  }
  out.noise = EstimateNoise(runs);
  const Evaluator evaluator(model, profile, runs);
  const ResidualFunction f(evaluator, out.noise);
  out.before = ComputeDeviations(runs, evaluator.Simulate(start), out.noise);
  // Parameters at 0 get a start magnitude from a search over decades, one at a time.
  for (FreeParameter& p : fp) {
    if (start[p.index] != 0) continue;
    double best = std::numeric_limits<double>::infinity();
    try {
      best = ChiSquare(f, start);
    } catch (const NumericalError&) {
    }
    double best_value = 0;
    for (double v : DecadeStarts(model.ParameterSpec(p.index))) {
      std::vector<double> trial = start;
      trial[p.index] = v;
      try {
        const double c = ChiSquare(f, trial);
        if (c < best) {
          best = c;
          best_value = v;
        }
      } catch (const NumericalError&) {
      }
    }
    start[p.index] = best_value;
    if (best_value != 0) p.scale = std::abs(best_value);
  }
  FitOptions options;
  options.threads = threads;
  options.max_evaluations = 60 * static_cast<int>(fp.size());
  out.fit = FitParameters(f, start, fp, options);
  out.model = model;
  for (const FreeParameter& p : fp) out.model.SetParameter(p.index, out.fit.params[p.index]);
  try {
    out.after = ComputeDeviations(runs, evaluator.Simulate(out.fit.params), out.noise);
  } catch (const NumericalError& e) {
    out.after = out.before;
    out.fit.warnings.push_back(std::string("the fitted model diverges: ") + e.what());
  }
  return out;
}

std::string FitChange(const ProfileFit& f) {
  std::string s = "fitted";
  for (std::size_t j = 0; j < f.fit.fitted.size(); ++j) {
    const FittedParameter& p = f.fit.fitted[j];
    s += (j ? ", " : " ") + p.name + " = " + Num(p.value) + " " + p.unit;
  }
  return s;
}

nlohmann::json ProfileFitToJson(const ProfileFit& f) {
  nlohmann::json j;
  j["converged"] = f.fit.status == FitStatus::kConverged;
  j["status"] = f.fit.message;
  j["noise"] = f.noise;
  j["before"] = Dev(f.before);
  j["after"] = Dev(f.after);
  j["chi2"] = {{"before", f.fit.chi2_start}, {"after", f.fit.chi2}, {"residuals", f.fit.residuals}};
  j["evaluations"] = f.fit.evaluations;
  j["params"] = nlohmann::json::object();
  for (const FittedParameter& p : f.fit.fitted) {
    nlohmann::json q = {{"value", p.value},
                        {"start", p.start},
                        {"unit", p.unit},
                        {"std_error", std::isfinite(p.std_error) ? nlohmann::json(p.std_error)
                                                                 : nlohmann::json(nullptr)},
                        {"identifiable", p.identifiable}};
    if (!p.problem.empty()) q["problem"] = p.problem;
    if (!p.at_bound.empty()) q["at_bound"] = p.at_bound;
    j["params"][p.name] = q;
  }
  nlohmann::json corr = nlohmann::json::object();
  for (std::size_t a = 0; a < f.fit.fitted.size(); ++a) {
    for (std::size_t b = 0; b < f.fit.fitted.size(); ++b) {
      const double c = f.fit.correlation[a][b];
      corr[f.fit.fitted[a].name][f.fit.fitted[b].name] =
          std::isfinite(c) ? nlohmann::json(c) : nlohmann::json(nullptr);
    }
  }
  j["correlation"] = corr;
  j["warnings"] = f.fit.warnings;
  return j;
}

std::string ProfileFitText(const ProfileFit& f) {
  std::ostringstream s;
  s << "fit: " << f.fit.message << " (" << f.fit.evaluations << " model evaluations)\n\n";
  char line[200];
  std::snprintf(line, sizeof line, "%-28s %14s %14s %12s  %s\n", "parameter", "start", "fitted",
                "std error", "unit");
  s << line;
  for (const FittedParameter& p : f.fit.fitted) {
    std::snprintf(line, sizeof line, "%-28s %14.6g %14.6g %12.3g  %s%s\n", p.name.c_str(), p.start,
                  p.value, p.std_error, p.unit.c_str(), p.identifiable ? "" : "  NOT IDENTIFIABLE");
    s << line;
  }
  if (f.fit.fitted.size() > 1) {
    s << "\ncorrelations:\n";
    for (std::size_t a = 0; a < f.fit.fitted.size(); ++a) {
      for (std::size_t b = a + 1; b < f.fit.fitted.size(); ++b) {
        s << "  " << f.fit.fitted[a].name << " ~ " << f.fit.fitted[b].name << ": "
          << Num(f.fit.correlation[a][b], 3) << "\n";
      }
    }
  }
  s << "\nresidual RMS (x the noise):\n";
  for (const auto& [c, b] : f.before.pooled) {
    const ChannelDeviation& a = f.after.pooled.at(c);
    s << "  " << c << ": " << Num(b.rms, 3) << " (" << Num(b.ratio, 3) << "x) -> " << Num(a.rms, 3)
      << " (" << Num(a.ratio, 3) << "x)\n";
  }
  for (const std::string& w : f.fit.warnings) s << "warning: " << w << "\n";
  return s.str();
}

}  // namespace epsqc
