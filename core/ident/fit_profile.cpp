#include "core/ident/fit_profile.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc {
namespace {

// Candidate start magnitudes for a parameter at 0: decades inside its bounds, both signs if
// allowed. A user's new expression parameter has no natural scale, so the data choose one.
// The decades searched, 1e-9..1e9, times `sign`, in increasing magnitude.
std::vector<double> SignedDecades(double sign) {
  std::vector<double> out;
  for (int e = -9; e <= 9; ++e) out.push_back(sign * std::pow(10.0, e));
  return out;
}

std::vector<double> DecadeStarts(const ParamSpec& spec) {
  std::vector<double> out;
  for (const double v : SignedDecades(1.0)) {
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
                      const std::vector<std::string>& free, int threads,
                      const SimulationOptions& simulation) {
  threads = ThreadCount(threads);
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
  const Evaluator evaluator(model, profile, runs, simulation);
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
  // More starts for the parameters at 0: the chi2 of a strong user effect over its magnitude can
  // have several basins (a stiffness in parallel with the torsion bar: 10x too stiff a coupling
  // hides the twist T_tb measures, which scores better than a wrong phase), and parameters that
  // act together (the two ends of one spring, tau_sw += -dk*(theta_sw - theta_pg) and tau_pg +=
  // dk*(...)) are mis-started one at a time (one end alone is a torque with no reaction). So the
  // same decade for all of them at once is scanned too, and LM runs from the one-at-a-time start
  // and from the three lowest local minima of that scan (each sign a sequence of decades), each
  // refined on a finer ladder; the fit with the lowest chi2 stands.
  std::vector<std::size_t> zero;
  for (const FreeParameter& p : fp) {
    if (model.nominal()[p.index] == 0) zero.push_back(p.index);
  }
  std::vector<std::vector<double>> starts = {start};
  if (!zero.empty()) {
    struct Point {
      double chi2;
      std::vector<double> params;
    };
    std::vector<Point> minima;
    for (double sign : {1.0, -1.0}) {
      std::vector<Point> run;
      for (const double v : SignedDecades(sign)) {
        std::vector<double> trial = start;
        bool inside = true;
        for (std::size_t index : zero) {
          inside = inside && CheckParamValue(model.ParameterSpec(index), v).empty();
          trial[index] = v;
        }
        if (!inside) continue;
        try {
          run.push_back({ChiSquare(f, trial), std::move(trial)});
        } catch (const NumericalError&) {
        }
      }
      for (std::size_t k = 0; k < run.size(); ++k) {
        const bool below_left = k == 0 || run[k].chi2 < run[k - 1].chi2;
        const bool below_right = k + 1 == run.size() || run[k].chi2 < run[k + 1].chi2;
        if (below_left && below_right) minima.push_back(run[k]);
      }
    }
    std::sort(minima.begin(), minima.end(),
              [](const Point& x, const Point& y) { return x.chi2 < y.chi2; });
    if (minima.size() > 3) minima.resize(3);
    // Each minimum refined on a finer ladder around it (0.25..4x, the decade's neighbours are
    // already worse): a basin narrower than a decade (a force strong enough to trap the rack in
    // its wells) is entered from inside, not from its rim.
    for (Point& m : minima) {
      const double v = m.params[zero.front()];
      for (double factor : {0.25, 0.5, 2.0, 4.0}) {
        std::vector<double> trial = m.params;
        bool inside = true;
        for (std::size_t index : zero) {
          inside = inside && CheckParamValue(model.ParameterSpec(index), factor * v).empty();
          trial[index] = factor * v;
        }
        if (!inside) continue;
        try {
          const double c = ChiSquare(f, trial);
          if (c < m.chi2) m = {c, std::move(trial)};
        } catch (const NumericalError&) {
        }
      }
      if (m.params != start) starts.push_back(m.params);
    }
  }
  FitOptions options;
  options.threads = threads;
  options.max_evaluations = 60 * static_cast<int>(fp.size());
  bool have_fit = false;
  for (const std::vector<double>& from : starts) {
    std::vector<FreeParameter> scaled = fp;
    for (FreeParameter& p : scaled) {
      if (model.nominal()[p.index] == 0 && from[p.index] != 0) p.scale = std::abs(from[p.index]);
    }
    FitResult fit = FitParameters(f, from, scaled, options);
    const bool usable = fit.status != FitStatus::kNumericalFailure;
    if (!have_fit || (usable && !(out.fit.chi2 <= fit.chi2))) {
      const int used = have_fit ? out.fit.evaluations : 0;
      out.fit = std::move(fit);
      out.fit.evaluations += used;
      have_fit = have_fit || usable;
    } else {
      out.fit.evaluations += fit.evaluations;
    }
  }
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
    s += (j ? ", " : " ") + p.name + " = " + FormatNumber(p.value, 4) + " " + p.unit;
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
  s << fmt::format("{:<28} {:>14} {:>14} {:>12}  {}\n", "parameter", "start", "fitted", "std error",
                   "unit");
  // fmt::bytes: padded by bytes, as printf's %-28s was (a plain string pads by display width).
  for (const FittedParameter& p : f.fit.fitted) {
    s << fmt::format("{:<28} {:>14.6g} {:>14.6g} {:>12.3g}  {}{}\n", fmt::bytes(p.name), p.start,
                     p.value, p.std_error, p.unit, p.identifiable ? "" : "  NOT IDENTIFIABLE");
  }
  if (f.fit.fitted.size() > 1) {
    s << "\ncorrelations:\n";
    for (std::size_t a = 0; a < f.fit.fitted.size(); ++a) {
      for (std::size_t b = a + 1; b < f.fit.fitted.size(); ++b) {
        s << "  " << f.fit.fitted[a].name << " ~ " << f.fit.fitted[b].name << ": "
          << FormatNumber(f.fit.correlation[a][b], 3) << "\n";
      }
    }
  }
  s << "\nresidual RMS (x the noise):\n";
  for (const auto& [c, b] : f.before.pooled) {
    const ChannelDeviation& a = f.after.pooled.at(c);
    s << "  " << c << ": " << FormatNumber(b.rms, 3) << " (" << FormatNumber(b.ratio, 3) << "x) -> "
      << FormatNumber(a.rms, 3) << " (" << FormatNumber(a.ratio, 3) << "x)\n";
  }
  for (const std::string& w : f.fit.warnings) s << "warning: " << w << "\n";
  return s.str();
}

}  // namespace epsqc
