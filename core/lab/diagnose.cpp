#include "core/lab/diagnose.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "core/effect_registry.hpp"
#include "core/error.hpp"
#include "core/format.hpp"
#include "core/lab/compare.hpp"

namespace epsqc {
namespace {

std::string Num(double v, int digits = 3) { return FormatNumber(v, digits); }

// What a candidate is before it is fitted.
struct CandidateSpec {
  std::string kind, label, channel;
  nlohmann::json effect;          // effects: the JSON description, params at defaults
  std::vector<std::string> free;  // bare names within the effect, or the parameter's address
  std::vector<double> scales;     // typical magnitude of each free parameter
  // Start points to search (each a value per free parameter); the best by chi2 is refined.
  std::vector<std::vector<double>> starts;
  bool search_orders = false;  // motor_cogging: search the order N first (SearchOrders)
};

std::vector<double> LogGrid(double lo, double hi, int n) {
  std::vector<double> g;
  for (int k = 0; k < n; ++k) g.push_back(lo * std::pow(hi / lo, k / double(n - 1)));
  return g;
}

std::vector<std::vector<double>> Single(const std::vector<double>& values) {
  std::vector<std::vector<double>> out;
  for (double v : values) out.push_back({v});
  return out;
}

// Cogging orders N (cycles per motor revolution) worth fitting, best first. For a small
// amplitude the response to a cogging torque is linear in (A cos phi, A sin phi), so each order
// is scored by two probe simulations (phi = 0 and pi/2 at a small A): the chi2 that the best
// combination of the two response changes removes from the residual. With roughly one motor
// revolution of travel an order spectrum over angle resolves no better than a few orders; this
// search separates neighbouring orders through their full dynamic response. (A cogging torque
// large against the worm friction traps the motor in its detents, which is far from linear;
// then the orders found here are only starts, and the fit may not reach the noise.)
std::vector<int> SearchOrders(const ResidualFunction& f, const Model& model,
                              const std::string& instance, int max_order, int keep,
                              int& evaluations) {
  std::vector<double> base = model.nominal();
  const std::size_t iA = model.ParameterIndex(instance + ".A");
  const std::size_t iN = model.ParameterIndex(instance + ".N");
  const std::size_t iphi = model.ParameterIndex(instance + ".phi");
  constexpr double kProbe = 1e-3;  // [N*m] small enough to stay linear, large against rounding
  std::vector<double> r0, rs, rc;
  f.Evaluate(base, r0);
  ++evaluations;
  std::vector<std::pair<double, int>> scores;
  for (int N = 1; N <= max_order; ++N) {
    std::vector<double> p = base;
    p[iA] = kProbe;
    p[iN] = N;
    p[iphi] = 0;
    evaluations += 2;
    try {
      f.Evaluate(p, rs);
      p[iphi] = std::numbers::pi / 2;
      f.Evaluate(p, rc);
    } catch (const NumericalError&) {
      continue;
    }
    // r(a, b) ~ r0 - a*ds - b*dc with ds = r0 - rs, dc = r0 - rc: least squares in (a, b).
    Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (std::size_t k = 0; k < r0.size(); ++k) {
      const Eigen::Vector2d d(r0[k] - rs[k], r0[k] - rc[k]);
      A += d * d.transpose();
      g += d * r0[k];
    }
    if (!(A.determinant() > 0)) continue;
    scores.push_back({g.dot(A.ldlt().solve(g)), N});
  }
  std::sort(scores.begin(), scores.end(), std::greater<>());
  std::vector<int> out;
  for (std::size_t k = 0; k < scores.size() && static_cast<int>(k) < keep; ++k) {
    out.push_back(scores[k].second);
  }
  return out;
}

std::vector<CandidateSpec> BuildCandidates(const Profile& profile,
                                           const std::vector<Measurement>& runs,
                                           const std::map<std::string, double>& noise,
                                           bool parameters) {
  const Model& model = profile.model;
  std::vector<CandidateSpec> out;
  auto absent = [&](const std::string& type) { return model.FindEffect(type) < 0; };
  auto effect = [&](const std::string& type, std::vector<std::string> free,
                    std::vector<double> scales, std::vector<std::vector<double>> starts) {
    CandidateSpec c;
    c.kind = "effect";
    c.label = type;
    c.effect = {{"type", type}};
    c.free = std::move(free);
    c.scales = std::move(scales);
    c.starts = std::move(starts);
    return c;
  };
  if (absent("column_coulomb")) {
    out.push_back(effect("column_coulomb", {"T"}, {0.01}, Single(LogGrid(1e-3, 0.3, 6))));
  }
  if (absent("load_dependent_friction") && !absent("lugre_worm")) {
    out.push_back(effect("load_dependent_friction", {"kappa"}, {1.0}, Single(LogGrid(0.1, 30, 6))));
  }
  if (absent("lugre_worm")) {
    CandidateSpec c = effect("lugre_worm", {"F_C", "F_S", "sigma2"}, {1.0, 1.0, 0.4}, {});
    for (double F : LogGrid(0.1, 10, 5)) c.starts.push_back({F, 1.5 * F, 0.4});
    out.push_back(std::move(c));
  }
  if (absent("motor_cogging")) {
    CandidateSpec c = effect("motor_cogging", {"A", "phi"}, {0.01, 1.0}, {});
    for (double A : {0.001, 0.005, 0.02}) {
      for (double phi : {-0.75 * std::numbers::pi, -0.25 * std::numbers::pi,
                         0.25 * std::numbers::pi, 0.75 * std::numbers::pi}) {
        c.starts.push_back({A, phi});
      }
    }
    c.search_orders = true;
    out.push_back(std::move(c));
  }
  if (absent("rack_backlash")) {
    out.push_back(effect("rack_backlash", {"b"}, {1e-3}, Single(LogGrid(5e-5, 2e-2, 8))));
  }
  if (absent("rack_coulomb")) {
    out.push_back(effect("rack_coulomb", {"F"}, {10.0}, Single(LogGrid(0.3, 3e3, 9))));
  }
  // Sensor effects, once per measured channel that has none of that type yet.
  std::vector<std::string> channels;
  for (const Measurement& m : runs) {
    for (const std::string& ch : ComparedChannels(m.trace)) {
      if (std::find(channels.begin(), channels.end(), ch) == channels.end()) channels.push_back(ch);
    }
  }
  for (const std::string& type : {std::string("sensor_delay"), std::string("sensor_gain")}) {
    for (const std::string& ch : channels) {
      bool present = false;
      for (const auto& e : model.effects()) {
        present |= e->type() == type && e->sensed_channel() == ch;
      }
      if (present) continue;
      CandidateSpec c = type == "sensor_delay"
                            ? effect(type, {"tau"}, {1e-3}, Single(LogGrid(2e-4, 0.05, 8)))
                            : effect(type, {"gain", "offset"}, {0.01, noise.at(ch)}, {{0.0, 0.0}});
      c.channel = ch;
      c.effect["channel"] = ch;
      c.effect["name"] = type + "_" + ch;
      out.push_back(std::move(c));
    }
  }
  // Library effects without a tailored search above (a built-in effect added later): every
  // continuous parameter free, the first searched over decades inside its bounds.
  static const std::set<std::string_view> kTailored = {
      "column_coulomb", "expression",    "load_dependent_friction",
      "lugre_worm",     "motor_cogging", "rack_backlash",
      "rack_coulomb",   "sensor_delay",  "sensor_gain"};
  for (const EffectType& type : EffectTypes()) {
    if (kTailored.contains(type.name) || !absent(std::string(type.name))) continue;
    const nlohmann::json j = {{"type", std::string(type.name)}};
    std::shared_ptr<const Effect> probe;
    try {
      probe = MakeEffect({j, "candidate", ""});
    } catch (const InputError&) {
      continue;  // needs options the lab cannot guess
    }
    CandidateSpec c = effect(std::string(type.name), {}, {}, {});
    std::vector<double> defaults;
    for (const ParamSpec& ps : probe->params()) {
      if (ps.integer) continue;
      c.free.push_back(ps.name);
      c.scales.push_back(std::abs(ps.default_value) > 0 ? std::abs(ps.default_value) : 1.0);
      defaults.push_back(ps.default_value);
    }
    if (c.free.empty()) continue;
    const ParamSpec& first = *std::find_if(probe->params().begin(), probe->params().end(),
                                           [](const ParamSpec& ps) { return !ps.integer; });
    for (int e = -6; e <= 6; ++e) {
      std::vector<double> start = defaults;
      start[0] = std::pow(10.0, e);
      if (CheckParamValue(first, start[0]).empty()) c.starts.push_back(start);
    }
    if (c.starts.empty()) c.starts.push_back(defaults);
    out.push_back(std::move(c));
  }
  if (parameters) {
    for (const ParamSpec& spec : BaseParamSpecs()) {
      CandidateSpec c;
      c.kind = "parameter";
      c.label = spec.name;
      c.free = {spec.name};
      const double v = model.nominal()[model.ParameterIndex(spec.name)];
      c.scales = {std::abs(v) > 0 ? std::abs(v) : 1.0};
      c.starts = {{v}};
      out.push_back(std::move(c));
    }
  }
  return out;
}

std::string FormatValue(const FittedParameter& p) {
  std::string s = p.name + " = " + Num(p.value);
  if (p.identifiable && std::isfinite(p.std_error) && p.std_error > 0) {
    s += " ± " + Num(p.std_error, 2);
  }
  return s + " " + p.unit;
}

std::string RatioChange(const Deviations& before, const Deviations& after) {
  std::string s;
  for (const auto& [c, d] : before.pooled) {
    const auto it = after.pooled.find(c);
    if (it == after.pooled.end()) continue;
    s += (s.empty() ? "" : ", ") + c + " " + Num(d.ratio) + "x -> " + Num(it->second.ratio) + "x";
  }
  return s;
}

// What the profile model's residual shows that points at this candidate, from the compare
// signatures (docs/model-lab.md), as a clause a person can check against the compare report.
std::string SignatureClause(const CandidateOutcome& o, const CompareReport* report) {
  if (report == nullptr) return "";
  // The channel comparison with the most significant value of `score`, over traces.
  auto strongest = [&](auto score, const TraceComparison** trace) {
    const ChannelComparison* best = nullptr;
    double best_score = 0;
    for (const TraceComparison& tc : report->traces) {
      for (const ChannelComparison& cc : tc.channels) {
        const double v = score(cc);
        if (std::isfinite(v) && v > best_score) {
          best_score = v;
          best = &cc;
          *trace = &tc;
        }
      }
    }
    return best;
  };
  const TraceComparison* tc = nullptr;
  const std::string& type = o.label;
  if (type == "column_coulomb" || type == "rack_coulomb" || type == "lugre_worm") {
    const bool rack = type == "rack_coulomb";
    const ChannelComparison* cc = strongest(
        [&](const ChannelComparison& c) {
          return std::abs(rack ? c.vs_v_r.step_z : c.vs_omega_pg.step_z);
        },
        &tc);
    if (cc == nullptr) return "";
    const VelocitySignature& v = rack ? cc->vs_v_r : cc->vs_omega_pg;
    return "the " + cc->channel + " residual of " + tc->source + " steps by " +
           Num(v.step_in_noise, 2) + " noise levels across " + (rack ? "v_r" : "omega_pg") +
           " = 0 (z = " + Num(v.step_z, 2) + "), the mark of Coulomb-like friction";
  }
  if (type == "rack_backlash") {
    const ChannelComparison* cc = strongest(
        [](const ChannelComparison& c) {
          return c.vs_omega_pg.burst_fraction < 0.5 ? c.vs_omega_pg.burst_ratio : 0.0;
        },
        &tc);
    if (cc == nullptr) return "";
    return "the " + cc->channel + " residual of " + tc->source + " is " +
           Num(cc->vs_omega_pg.burst_ratio, 3) + "x larger just after the " +
           std::to_string(cc->vs_omega_pg.reversals) +
           " pinion velocity reversals than elsewhere, the mark of a dead zone";
  }
  if (type == "motor_cogging") {
    const ChannelComparison* cc = strongest(
        [](const ChannelComparison& c) {
          return c.motor_orders.peak_order > 0 && !c.motor_orders.amplitude.empty()
                     ? c.motor_orders.amplitude[c.motor_orders.peak_order - 1] / c.deviation.noise
                     : 0.0;
        },
        &tc);
    if (cc == nullptr) return "";
    return "the " + cc->channel + " residual of " + tc->source + " peaks at motor order " +
           std::to_string(cc->motor_orders.peak_order) + " over " +
           Num(cc->motor_orders.revolutions, 2) +
           " motor revolutions (a torque periodic in motor angle; the order spectrum resolves "
           "about one order per revolution of travel)";
  }
  if (type == "sensor_delay" || type == "sensor_gain") {
    for (const TraceComparison& t : report->traces) {
      for (const ChannelComparison& c : t.channels) {
        if (c.channel != o.channel || !c.chirp) continue;
        if (type == "sensor_delay") {
          return "on " + t.source + " the " + c.channel +
                 " phase lags the model's in proportion "
                 "to frequency, an equivalent delay of " +
                 Num(c.chirp->delay * 1e3, 3) + " ± " +
                 Num(c.chirp->delay_standard_error * 1e3, 2) + " ms";
        }
        return "on " + t.source + " the " + c.channel + " amplitude is " +
               Num(c.chirp->mean_amplitude_ratio, 4) +
               "x the model's at every frequency of the chirp, the mark of a gain error";
      }
    }
    return "";
  }
  return "";
}

// One sentence a person can check against the compare report.
std::string Evidence(const CandidateOutcome& o, const Diagnosis& d, const CompareReport* report) {
  std::string what;
  if (o.kind == "parameter") {
    const FittedParameter& p = o.fit.fitted.front();
    what = "Changing " + p.name + " from " + Num(o.original.front()) + " to " + Num(p.value) +
           (std::isfinite(p.std_error) ? " ± " + Num(p.std_error, 2) : "") + " " + p.unit;
  } else {
    what = "Adding " + o.label + (o.channel.empty() ? "" : " on " + o.channel) + " (";
    bool first = true;
    for (const auto& [k, v] : o.discrete) {
      what += (first ? "" : ", ") + k + " = " + Num(v);
      first = false;
    }
    for (const FittedParameter& p : o.fit.fitted) {
      what += (first ? "" : ", ") + FormatValue(p);
      first = false;
    }
    what += ")";
  }
  std::string s = what + " moves the residual/noise ratio " + RatioChange(d.baseline, o.after) +
                  " (BIC " + (o.delta_bic <= 0 ? "" : "+") + Num(o.delta_bic, 4) + ")";
  const std::string signature = SignatureClause(o, report);
  if (!signature.empty()) s += "; before it, " + signature;
  if (!o.fit.warnings.empty()) s += "; note: " + o.fit.warnings.front();
  return s + ".";
}

// Where the data are not yet explained, the residual may depend non-smoothly on a parameter (a
// grazing contact in a dead zone, stick or slip decided by a hair): a gradient method then
// stalls between branches. Scans around the best point in shrinking spans, one parameter at a
// time, and refines again from the best point found. Returns the evaluations spent.
int ScanRefine(const ResidualFunction& f, const Model& model,
               const std::vector<FreeParameter>& free, FitResult& fit) {
  int evaluations = 0;
  std::vector<double> p = fit.params;
  double chi2 = fit.chi2;
  for (double span : {0.3, 0.08, 0.02, 0.005}) {
    for (std::size_t j = 0; j < free.size(); ++j) {
      const ParamSpec& ps = model.ParameterSpec(free[j].index);
      const double center = p[free[j].index];
      const double width = span * std::max(std::abs(center), free[j].scale);
      for (int q = -4; q <= 4; ++q) {
        if (q == 0) continue;
        std::vector<double> trial = p;
        double v = center + q * width / 4;
        if (std::isfinite(ps.lower)) v = std::max(v, ps.lower);
        if (std::isfinite(ps.upper)) v = std::min(v, ps.upper);
        trial[free[j].index] = v;
        ++evaluations;
        try {
          const double c = ChiSquare(f, trial);
          if (c < chi2) {
            chi2 = c;
            p = trial;
          }
        } catch (const NumericalError&) {
        }
      }
    }
  }
  if (chi2 < fit.chi2) {
    FitOptions fo;
    fo.max_evaluations = 40;
    FitResult again = FitParameters(f, p, free, fo);
    evaluations += again.evaluations;
    if (again.chi2 <= chi2) {
      fit = std::move(again);
    } else {  // the scan's point, with the uncertainty analysis done there
      fit = FitParameters(f, p, free, FitOptions{.max_evaluations = 0});
    }
  }
  return evaluations;
}

// The candidate's model (the profile's, plus the effect at its defaults) and free parameters.
Model CandidateModel(const CandidateSpec& spec, const Profile& profile, CandidateOutcome& o,
                     std::vector<FreeParameter>& free) {
  Model model = profile.model;
  if (spec.kind == "effect") {
    model = model.With(
        std::shared_ptr<const Effect>(MakeEffect({spec.effect, "candidate " + spec.label, ""})));
    o.instance = model.effects().back()->name();
  }
  o.free.clear();
  o.original.clear();
  free.clear();
  for (std::size_t j = 0; j < spec.free.size(); ++j) {
    const std::string address =
        spec.kind == "effect" ? o.instance + "." + spec.free[j] : spec.free[j];
    o.free.push_back(address);
    free.push_back({model.ParameterIndex(address), spec.scales[j]});
    o.original.push_back(model.nominal()[free.back().index]);
  }
  return model;
}

// After a fit: the fitted model, its deviations, whether it is usable, its BIC.
void FinishOutcome(CandidateOutcome& o, Model model, const std::vector<FreeParameter>& free,
                   const Evaluator& evaluator, const ResidualFunction& f,
                   const std::vector<Measurement>& runs,
                   const std::map<std::string, double>& noise) {
  for (std::size_t j = 0; j < model.num_parameters(); ++j) {
    if (o.fit.params[j] != model.nominal()[j]) model.SetParameter(j, o.fit.params[j]);
  }
  o.model = model;
  o.ok = o.fit.status != FitStatus::kNumericalFailure;
  for (const FittedParameter& p : o.fit.fitted) o.ok = o.ok && p.identifiable;
  if (o.fit.status != FitStatus::kNumericalFailure) {
    try {
      o.after = ComputeDeviations(runs, evaluator.Simulate(o.fit.params), noise);
      o.worst_ratio = WorstRatio(o.after);
    } catch (const NumericalError& e) {
      o.ok = false;
      o.fit.warnings.push_back(std::string("the fitted model diverges: ") + e.what());
    }
  }
  const double k = static_cast<double>(free.size() + o.discrete.size());
  o.bic = o.fit.chi2 + k * std::log(static_cast<double>(f.size()));
}

// Search the start points (and discrete choices), fit from the best of each discrete choice,
// keep the best fit.
CandidateOutcome RunCandidate(const CandidateSpec& spec, const Profile& profile,
                              const std::vector<Measurement>& runs,
                              const std::map<std::string, double>& noise) {
  CandidateOutcome o;
  o.kind = spec.kind;
  o.label = spec.label;
  o.channel = spec.channel;
  std::vector<FreeParameter> free;
  const Model model = CandidateModel(spec, profile, o, free);
  const Evaluator evaluator(model, profile, runs);
  const ResidualFunction f(evaluator, noise);
  int evaluations = 0;
  std::vector<int> orders = {0};
  int order_index = -1;
  if (spec.search_orders) {
    order_index = static_cast<int>(model.ParameterIndex(o.instance + ".N"));
    orders = SearchOrders(f, model, o.instance, 48, 3, evaluations);
    if (orders.empty()) orders = {static_cast<int>(model.nominal()[order_index])};
  }
  bool have = false;
  for (int N : orders) {
    std::vector<double> base = model.nominal();
    if (order_index >= 0) base[order_index] = N;
    double best_chi2 = std::numeric_limits<double>::infinity();
    std::vector<double> best = base;
    for (const std::vector<double>& start : spec.starts) {
      std::vector<double> p = base;
      for (std::size_t j = 0; j < free.size(); ++j) p[free[j].index] = start[j];
      ++evaluations;
      try {
        const double chi2 = ChiSquare(f, p);
        if (chi2 < best_chi2) {
          best_chi2 = chi2;
          best = p;
        }
      } catch (const NumericalError&) {
        // a start that diverges is not a start
      }
    }
    FitOptions fo;
    fo.max_evaluations = 40;
    FitResult fit = FitParameters(f, best, free, fo);
    evaluations += fit.evaluations;
    if (!have || fit.chi2 < o.fit.chi2) {
      o.fit = std::move(fit);
      if (order_index >= 0) o.discrete = {{"N", N}};
      have = true;
    }
  }
  o.fit.evaluations = evaluations;
  FinishOutcome(o, model, free, evaluator, f, runs, noise);
  return o;
}

// Second pass for a promising candidate that is not yet down to the noise (see ScanRefine).
void RefineCandidate(CandidateOutcome& o, const CandidateSpec& spec, const Profile& profile,
                     const std::vector<Measurement>& runs,
                     const std::map<std::string, double>& noise) {
  std::vector<FreeParameter> free;
  Model model = CandidateModel(spec, profile, o, free);
  if (!o.discrete.empty())
    model.SetParameter(model.ParameterIndex(o.instance + ".N"), o.discrete.at("N"));
  const Evaluator evaluator(model, profile, runs);
  const ResidualFunction f(evaluator, noise);
  int evaluations = o.fit.evaluations;
  // Earlier lab changes refitted together with the candidate.
  const std::vector<std::string> refit = LabParameters(profile);
  if (!refit.empty()) {
    std::vector<FreeParameter> joint = free;
    for (const std::string& name : refit) {
      const std::size_t index = model.ParameterIndex(name);
      const double v = o.fit.params[index];
      joint.push_back({index, std::abs(v) > 0 ? std::abs(v) : 1.0});
    }
    FitOptions fo;
    fo.max_evaluations = 20 * static_cast<int>(joint.size());
    FitResult fit = FitParameters(f, o.fit.params, joint, fo);
    evaluations += fit.evaluations;
    if (fit.status != FitStatus::kNumericalFailure && fit.chi2 < o.fit.chi2) {
      o.fit = std::move(fit);
      o.refitted = refit;
      free = std::move(joint);
    }
  }
  const double explained_chi2 = kExplainedRatio * kExplainedRatio * f.size();
  if (o.fit.chi2 > explained_chi2) evaluations += ScanRefine(f, model, free, o.fit);
  o.fit.evaluations = evaluations;
  FinishOutcome(o, model, free, evaluator, f, runs, noise);
}

}  // namespace

bool IsDecisive(const Diagnosis& d, const CandidateOutcome& o) {
  return o.ok && o.delta_bic < -std::max(kDecisiveBic, kMaterialChi2Fraction * d.baseline_chi2);
}

double WorstRatio(const Deviations& d) {
  double worst = 0;
  for (const auto& run : d.per_run) {
    for (const auto& [c, dev] : run) worst = std::max(worst, dev.ratio);
  }
  return worst;
}

Diagnosis Diagnose(const Profile& profile, const std::vector<Measurement>& runs,
                   const DiagnoseOptions& options) {
  Diagnosis d;
  d.noise = EstimateNoise(runs);
  const Evaluator evaluator(profile.model, profile, runs);
  const ResidualFunction f(evaluator, d.noise);
  d.residuals = f.size();
  const std::vector<Trace> model_out = evaluator.Simulate(profile.model.nominal());
  d.baseline = ComputeDeviations(runs, model_out, d.noise);
  d.baseline_worst_ratio = WorstRatio(d.baseline);
  d.baseline_chi2 = ChiSquare(f, profile.model.nominal());
  d.baseline_bic = d.baseline_chi2;
  d.evaluations = 2;

  const std::vector<CandidateSpec> specs =
      BuildCandidates(profile, runs, d.noise, options.parameters);
  std::vector<CandidateOutcome> outcomes(specs.size());
  std::mutex progress_mutex;
  DiagnoseProgress progress;
  progress.total = static_cast<int>(specs.size());
  double best_bic = d.baseline_bic;
  const int threads = options.threads > 0
                          ? options.threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  // Candidates are independent: the expensive ones (several parameters, searched orders) first
  // so the pool does not end on a long tail.
  std::vector<int> order(specs.size());
  for (std::size_t k = 0; k < specs.size(); ++k) order[k] = static_cast<int>(k);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    auto cost = [&](int k) {
      return specs[k].starts.size() + (specs[k].search_orders ? 100 : 0) +
             10 * specs[k].free.size();
    };
    return cost(a) > cost(b);
  });
  ParallelFor(static_cast<int>(specs.size()), threads, [&](int n) {
    const int k = order[n];
    outcomes[k] = RunCandidate(specs[k], profile, runs, d.noise);
    std::lock_guard lock(progress_mutex);
    ++progress.done;
    progress.last = outcomes[k].label;
    if (outcomes[k].ok && outcomes[k].bic < best_bic) {
      best_bic = outcomes[k].bic;
      progress.best = outcomes[k].label + " (residual " + Num(outcomes[k].worst_ratio) + "x noise)";
    }
    if (options.progress) options.progress(progress);
  });
  // Second pass: the most promising candidates that are not yet down to the noise get a scan
  // for a better branch of a non-smooth residual (ScanRefine).
  {
    std::vector<int> by_bic;
    for (std::size_t k = 0; k < outcomes.size(); ++k) {
      if (outcomes[k].fit.status != FitStatus::kNumericalFailure) by_bic.push_back(int(k));
    }
    std::sort(by_bic.begin(), by_bic.end(),
              [&](int a, int b) { return outcomes[a].bic < outcomes[b].bic; });
    std::vector<int> refine;
    for (int k : by_bic) {
      if (refine.size() == 3) break;
      if (outcomes[k].worst_ratio > kExplainedRatio && outcomes[k].bic < d.baseline_bic) {
        refine.push_back(k);
      }
    }
    ParallelFor(static_cast<int>(refine.size()), threads, [&](int n) {
      RefineCandidate(outcomes[refine[n]], specs[refine[n]], profile, runs, d.noise);
    });
  }
  for (CandidateOutcome& o : outcomes) {
    o.delta_bic = o.bic - d.baseline_bic;
    d.evaluations += o.fit.evaluations;
  }
  // Usable candidates by BIC, then the others (failed fits, unidentifiable parameters).
  std::stable_sort(outcomes.begin(), outcomes.end(),
                   [](const CandidateOutcome& a, const CandidateOutcome& b) {
                     if (a.ok != b.ok) return a.ok;
                     return a.bic < b.bic;
                   });
  // The profile model's residual signatures, for the evidence sentences.
  std::optional<CompareReport> report;
  try {
    report = RunCompare(profile, runs);
  } catch (const NumericalError&) {
  }
  for (CandidateOutcome& o : outcomes) o.evidence = Evidence(o, d, report ? &*report : nullptr);
  d.candidates = std::move(outcomes);

  const CandidateOutcome* best =
      !d.candidates.empty() && d.candidates.front().ok ? &d.candidates.front() : nullptr;
  const bool best_decisive = best != nullptr && IsDecisive(d, *best);
  if (d.baseline_worst_ratio <= kAdequateRatio && !best_decisive) {
    d.verdict = "adequate";
    d.summary = "The model explains the data down to the noise (worst trace and channel at " +
                Num(d.baseline_worst_ratio) + "x the noise); no candidate is decisively better.";
  } else if (best != nullptr && best_decisive && best->worst_ratio <= kExplainedRatio) {
    d.verdict = "explained";
    d.summary =
        "The model misses " +
        (best->kind == "parameter"
             ? "the right value of " + best->label
             : best->label + (best->channel.empty() ? std::string() : " on " + best->channel)) +
        ": with it the residual falls from " + Num(d.baseline_worst_ratio) + "x to " +
        Num(best->worst_ratio) + "x the noise.";
  } else {
    d.verdict = "unexplained";
    d.summary = "No candidate brings the residual to the noise: it is " +
                Num(d.baseline_worst_ratio) + "x the noise" +
                (best != nullptr ? ", and the best candidate (" + best->label + ") gets it to " +
                                       Num(best->worst_ratio) + "x"
                                 : std::string()) +
                ". The missing effect is not in the library: write an expression effect.";
  }
  return d;
}

namespace {

nlohmann::json DeviationJson(const ChannelDeviation& c) {
  return {{"rms", c.rms},
          {"max", c.max_abs},
          {"noise", c.noise},
          {"ratio", c.ratio},
          {"fit_percent", c.fit_percent}};
}

nlohmann::json DeviationsJson(const Deviations& d) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [c, dev] : d.pooled) out[c] = DeviationJson(dev);
  return out;
}

}  // namespace

nlohmann::json DiagnosisToJson(const Diagnosis& d) {
  nlohmann::json j;
  j["verdict"] = d.verdict;
  j["summary"] = d.summary;
  j["noise"] = d.noise;
  j["baseline"] = DeviationsJson(d.baseline);
  j["baseline_worst_ratio"] = d.baseline_worst_ratio;  // over traces and channels
  j["residuals"] = d.residuals;
  j["thresholds"] = {{"adequate_ratio", kAdequateRatio},
                     {"explained_ratio", kExplainedRatio},
                     {"decisive_bic", kDecisiveBic},
                     {"material_chi2_fraction", kMaterialChi2Fraction}};
  j["candidates"] = nlohmann::json::array();
  for (const CandidateOutcome& o : d.candidates) {
    nlohmann::json c;
    c["kind"] = o.kind;
    c["effect"] = o.label;
    if (!o.channel.empty()) c["channel"] = o.channel;
    if (o.kind == "effect") c["name"] = o.instance;
    c["params"] = nlohmann::json::object();
    c["std_errors"] = nlohmann::json::object();
    for (const auto& [k, v] : o.discrete) c["params"][k] = v;
    for (const FittedParameter& p : o.fit.fitted) {
      if (std::find(o.refitted.begin(), o.refitted.end(), p.name) != o.refitted.end()) {
        c["refitted"][p.name] = p.value;
        continue;
      }
      const std::string key = o.kind == "effect" ? p.name.substr(p.name.find('.') + 1) : p.name;
      c["params"][key] = p.value;
      c["std_errors"][key] = p.identifiable && std::isfinite(p.std_error)
                                 ? nlohmann::json(p.std_error)
                                 : nlohmann::json(nullptr);
      if (!p.identifiable) c["not_identifiable"][key] = p.problem;
      if (!p.at_bound.empty()) c["at_bound"][key] = p.at_bound;
    }
    c["after"] = DeviationsJson(o.after);
    c["worst_ratio"] = o.worst_ratio;  // after, over traces and channels
    c["bic"] = o.bic;
    c["delta_bic"] = o.delta_bic;
    c["ok"] = o.ok;
    c["fit"] = {{"status", o.fit.message}, {"evaluations", o.fit.evaluations}};
    c["warnings"] = o.fit.warnings;
    c["evidence"] = o.evidence;
    j["candidates"].push_back(std::move(c));
  }
  j["evaluations"] = d.evaluations;
  return j;
}

std::string CandidateChange(const CandidateOutcome& o) {
  if (o.kind == "parameter") {
    const FittedParameter& p = o.fit.fitted.front();
    std::string s =
        p.name + " " + Num(o.original.front(), 4) + " -> " + Num(p.value, 4) + " " + p.unit;
    for (std::size_t k = 1; k < o.fit.fitted.size(); ++k) {
      s += (k == 1 ? "; refitted " : ", ") + o.fit.fitted[k].name + " = " +
           Num(o.fit.fitted[k].value, 4) + " " + o.fit.fitted[k].unit;
    }
    return s;
  }
  std::string s = "added " + o.label + (o.channel.empty() ? "" : " on " + o.channel) + " (";
  bool first = true;
  for (const auto& [k, v] : o.discrete) {
    s += (first ? "" : ", ") + k + " = " + Num(v);
    first = false;
  }
  std::string refitted;
  for (const FittedParameter& p : o.fit.fitted) {
    if (std::find(o.refitted.begin(), o.refitted.end(), p.name) != o.refitted.end()) {
      refitted += (refitted.empty() ? "; refitted " : ", ") + p.name + " = " + Num(p.value, 4) +
                  " " + p.unit;
      continue;
    }
    s += (first ? "" : ", ") + p.name.substr(p.name.find('.') + 1) + " = " + Num(p.value, 4) + " " +
         p.unit;
    first = false;
  }
  return s + ")" + refitted;
}

void ApplyCandidate(Profile& profile, const Diagnosis& d, const CandidateOutcome& o,
                    const std::vector<Measurement>& runs) {
  RecordModelChange(profile, o.model, CandidateChange(o), runs, d.noise, d.baseline, o.after);
}

std::string DiagnosisText(const Diagnosis& d) {
  std::ostringstream s;
  s << "verdict: " << d.verdict << "\n" << d.summary << "\n\nnoise (estimated from the data):";
  for (const auto& [c, v] : d.noise) s << "  " << c << " " << Num(v);
  s << "\nprofile model: worst residual " << Num(d.baseline_worst_ratio) << "x the noise\n\n";
  s << "rank  candidate                      BIC change  worst ratio  fitted\n";
  int rank = 0;
  for (const CandidateOutcome& o : d.candidates) {
    char line[160];
    const std::string name = o.label + (o.channel.empty() ? "" : "@" + o.channel);
    std::snprintf(line, sizeof line, "%4d  %-30s %11.4g  %11.3g  ", ++rank, name.c_str(),
                  o.delta_bic, o.worst_ratio);
    s << line;
    for (const auto& [k, v] : o.discrete) s << k << "=" << Num(v) << " ";
    for (const FittedParameter& p : o.fit.fitted) {
      s << FormatValue(p) << (p.identifiable ? "" : " (not identifiable)") << "  ";
    }
    s << "\n";
    if (rank <= 3) s << "      " << o.evidence << "\n";
  }
  return s.str();
}

}  // namespace epsqc
