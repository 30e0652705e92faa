#include "core/eol/check.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/ident/evaluation.hpp"
#include "core/ident/fit_profile.hpp"
#include "core/ident/measurements.hpp"
#include "core/model/units.hpp"
#include "core/sim/simulator.hpp"

namespace epsqc {
namespace {

using nlohmann::json;

// The secant of a banded parameter spans nominal +- h with h = this fraction of the band width.
constexpr double kSecantBandFraction = 0.25;
// ... and at least this fraction of |nominal|, so a narrow band still averages over stick-slip.
constexpr double kMinSecantRelativeStep = 0.05;
// A linear estimate closer than this fraction of the band width to a limit (or outside the
// band) is confirmed by the full fit: there the verdict depends on the estimate's accuracy.
constexpr double kEscalationMargin = 0.25;

// The SI unit of a channel (docs/model.md §6), for messages.
std::string UnitOf(const std::string& channel) {
  const ChannelInfo* info = FindChannel(channel);
  return info ? std::string(info->si_unit) : "";
}

// Channels a band may name: the model's outputs a station could measure (ComparedChannels).
std::vector<std::string> BandChannels(const Model& model) {
  Trace names;
  names.channel_names = OutputChannels(model);
  return ComparedChannels(names);
}

void RequireChannel(const std::vector<std::string>& known, const std::string& channel,
                    const std::string& source, const std::string& field) {
  if (std::find(known.begin(), known.end(), channel) != known.end()) return;
  std::string list;
  for (const std::string& c : known) list += (list.empty() ? "" : ", ") + c;
  throw InputError(source, "field " + field,
                   "unknown channel '" + channel + "' (a band may name: " + list + ")");
}

// Lag [s] of `measured` behind `bench` by cross-correlation over +-max_lag samples (positive:
// the measurement lags).
// The work is O(n * lags): every lag within kExactLags samples is tried; beyond that (a
// fast sample rate) every stride-th lag is, then every lag within a stride of the best. A
// correlation of the smooth responses of a pulse or chirp is smooth over a stride.
double LagByCrossCorrelation(const std::vector<double>& bench, const std::vector<double>& measured,
                             double dt, int max_lag) {
  constexpr int kExactLags = 128;
  const std::size_t n = bench.size();
  max_lag = std::clamp(max_lag, 0, static_cast<int>(n) - 1);
  double mb = 0, mm = 0;
  for (std::size_t k = 0; k < n; ++k) {
    mb += bench[k];
    mm += measured[k];
  }
  mb /= n;
  mm /= n;
  auto correlation = [&](int lag) {
    double s = 0;
    const long lo = std::max(0L, static_cast<long>(lag));
    const long hi = std::min(static_cast<long>(n), static_cast<long>(n) + lag);
    for (long k = lo; k < hi; ++k) s += (measured[k] - mm) * (bench[k - lag] - mb);
    return s;
  };
  const int stride = std::max(1, (max_lag + kExactLags - 1) / kExactLags);
  double best = -INFINITY;
  int best_lag = 0;
  auto scan = [&](int from, int to, int step) {
    for (int lag = from; lag <= to; lag += step) {
      const double s = correlation(lag);
      if (s > best) {
        best = s;
        best_lag = lag;
      }
    }
  };
  scan(-max_lag, max_lag, stride);
  if (stride > 1) {
    const int centre = best_lag;
    scan(std::max(-max_lag, centre - stride), std::min(max_lag, centre + stride), 1);
  }
  return best_lag * dt;
}

// The grid of a measured trace as the check uses it: clamped into [0, duration] (a 1 kHz clock
// printed with 10 digits may be one rounding past either end; CheckMeasurement clamps alike).
double ClampTime(double t, double duration) { return std::clamp(t, 0.0, duration); }

// ---------------------------------------------------------------------------------------------
// Quick identification of the banded parameters.
//
// With r = (y - y_bench) / s_c the residual of every compared channel c weighted by its noise
// s_c (EstimateNoise on the unit's own trace, as the lab weighs), and S the prepared secant
// sensitivities likewise weighted, one Gauss-Newton step from nominal solves
//
//   (S^T S) dp = S^T r,   p = nominal + dp,
//   Cov(p) = (S^T S)^-1 * max(1, chi2 / (n - m)),   chi2 = |r - S dp|^2,
//
// the lab fit's covariance (fit.hpp), so a misfit the parameters do not explain widens the
// standard errors instead of hiding. Identifiable as in the lab: chi2 changes by more than 1
// over the parameter's whole scale (|nominal|) and S^T S is not singular.
struct LinearIdentification {
  std::vector<double> value, std_error;
  std::vector<bool> identifiable;
  std::vector<std::string> distrust;  ///< per parameter: why not trusted, or empty
  double chi2_nominal = 0, chi2 = 0;
  std::size_t residuals = 0;
};

LinearIdentification IdentifyLinear(const Benchmark& b, const Trace& measured,
                                    const std::vector<std::string>& channels) {
  const std::size_t m = b.parameters.size();
  LinearIdentification out;
  out.value.resize(m);
  out.std_error.assign(m, std::numeric_limits<double>::quiet_NaN());
  out.identifiable.assign(m, false);
  out.distrust.assign(m, "");
  for (std::size_t j = 0; j < m; ++j) out.value[j] = b.parameters[j].nominal;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(m);
  double rr = 0;
  std::vector<const double*> S(m);
  for (const std::string& c : channels) {
    const std::vector<double>& y = measured.channel(c);
    const double s = EstimateNoise(y);
    if (!(s > 0)) {
      out.distrust.assign(m, "the noise of " + c +
                                 " cannot be estimated (a constant or quantised signal), so the "
                                 "channels cannot be weighed");
      return out;
    }
    const double w = 1.0 / (s * s);
    const std::vector<double>& yb = b.response.channel(c);
    for (std::size_t j = 0; j < m; ++j) S[j] = b.parameters[j].sensitivity.at(c).data();
    for (std::size_t k = 0; k < y.size(); ++k) {
      const double r = y[k] - yb[k];
      rr += w * r * r;
      for (std::size_t i = 0; i < m; ++i) {
        g[i] += w * S[i][k] * r;
        for (std::size_t j = 0; j <= i; ++j) A(i, j) += w * S[i][k] * S[j][k];
      }
    }
    out.residuals += y.size();
  }
  for (std::size_t i = 0; i < m; ++i) {
    for (std::size_t j = 0; j < i; ++j) A(j, i) = A(i, j);
  }
  out.chi2_nominal = out.chi2 = rr;
  // Per unit of each parameter's scale, for the identifiability test.
  Eigen::VectorXd scale(m);
  for (std::size_t j = 0; j < m; ++j) {
    const BenchmarkParameter& p = b.parameters[j];
    scale[j] = std::abs(p.nominal) > 0 ? std::abs(p.nominal) : p.step;
  }
  const Eigen::MatrixXd As = scale.asDiagonal() * A * scale.asDiagonal();
  bool any_seen = false;
  for (std::size_t j = 0; j < m; ++j) {
    if (As(j, j) > 1.0) {
      out.identifiable[j] = true;
      any_seen = true;
    } else {
      out.distrust[j] = "not identifiable from this trace: changing it by its whole scale (" +
                        FormatNumber(scale[j], 4) + " " + b.parameters[j].unit +
                        ") changes chi2 by less than 1";
    }
  }
  if (!any_seen) return out;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(As);
  if (!(eig.eigenvalues().minCoeff() > 1e-12 * eig.eigenvalues().maxCoeff())) {
    for (std::size_t j = 0; j < m; ++j) {
      out.identifiable[j] = false;
      out.distrust[j] = "confounded with the other banded parameters on this trace";
    }
    return out;
  }
  const Eigen::MatrixXd Ainv = A.inverse();
  const Eigen::VectorXd dp = Ainv * g;
  out.chi2 = std::max(0.0, rr - g.dot(dp));
  const double dof = std::max(1.0, static_cast<double>(out.residuals) - static_cast<double>(m));
  const double variance_factor = std::max(1.0, out.chi2 / dof);
  for (std::size_t j = 0; j < m; ++j) {
    const BenchmarkParameter& p = b.parameters[j];
    out.value[j] = p.nominal + dp[j];
    out.std_error[j] = std::sqrt(Ainv(j, j) * variance_factor);
    if (!out.distrust[j].empty()) continue;
    // Trusted only inside the secant's span (an interpolation of two simulated responses, not
    // an extrapolation) and well inside the band, where its accuracy cannot change the verdict.
    const double margin = kEscalationMargin * (p.upper - p.lower);
    if (std::abs(dp[j]) > p.step) {
      out.distrust[j] = "the linear estimate " + FormatNumber(out.value[j], 4) + " " + p.unit +
                        " lies outside the secant span nominal +- " + FormatNumber(p.step, 4);
    } else if (out.value[j] < p.lower + margin || out.value[j] > p.upper - margin) {
      out.distrust[j] = "the linear estimate " + FormatNumber(out.value[j], 4) + " " + p.unit +
                        " is outside the band or within 25 % of its width of a limit";
    }
  }
  return out;
}

json NullIfNan(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

void AddParameterViolation(CheckResult& r, const std::string& name, const std::string& unit,
                           double value, double nominal, const ParameterBand& band,
                           const std::vector<double>& t) {
  if (value >= band.lower && value <= band.upper) return;
  const std::string ratio =
      nominal != 0 ? " (" + FormatNumber(value / nominal, 3) + "x nominal)" : "";
  r.violations.push_back({ViolationKind::kParameter, name, value,
                          value < band.lower ? band.lower : band.upper, t.front(), t.back(),
                          name + " = " + FormatNumber(value, 4) + " " + unit + ratio +
                              ", outside [" + FormatNumber(band.lower, 4) + ", " +
                              FormatNumber(band.upper, 4) + "]"});
}

// Identifies the banded parameters on the unit's trace: linearly when that can be trusted for
// every one of them, else by the full fit of all of them together (they share one residual).
void CheckParameters(const Profile& profile, const Measurement& m, const Benchmark& b,
                     const std::vector<std::string>& channels, CheckResult& r) {
  if (b.parameters.empty()) return;
  const std::vector<double>& t = m.trace.channel("t");
  const LinearIdentification lin = IdentifyLinear(b, m.trace, channels);
  const bool trusted = std::all_of(lin.distrust.begin(), lin.distrust.end(),
                                   [](const std::string& s) { return s.empty(); });
  json& out = r.metrics["parameters"];
  if (trusted) {
    for (std::size_t j = 0; j < b.parameters.size(); ++j) {
      const BenchmarkParameter& p = b.parameters[j];
      out[p.name] = {{"method", "linear"},   {"value", lin.value[j]},
                     {"nominal", p.nominal}, {"std_error", NullIfNan(lin.std_error[j])},
                     {"identifiable", true}, {"unit", p.unit}};
      // Trusted implies well inside the band, so this never fires; the rule stays written once.
      AddParameterViolation(r, p.name, p.unit, lin.value[j], p.nominal, {p.name, p.lower, p.upper},
                            t);
    }
    return;
  }
  std::vector<std::string> names;
  std::string first_reason;
  for (std::size_t j = 0; j < b.parameters.size(); ++j) {
    names.push_back(b.parameters[j].name);
    if (first_reason.empty() && !lin.distrust[j].empty()) {
      first_reason = b.parameters[j].name + ": " + lin.distrust[j];
    }
  }
  const std::vector<Measurement> runs = {m};
  const ProfileFit fit = FitProfile(profile, runs, names, 1);
  for (std::size_t j = 0; j < fit.fit.fitted.size(); ++j) {
    const FittedParameter& f = fit.fit.fitted[j];
    const BenchmarkParameter& p = b.parameters[j];
    out[p.name] = {
        {"method", "fit"},
        {"value", f.value},
        {"nominal", p.nominal},
        {"std_error", NullIfNan(f.std_error)},
        {"identifiable", f.identifiable},
        {"unit", p.unit},
        {"linear", {{"value", lin.value[j]}, {"std_error", NullIfNan(lin.std_error[j])}}},
        {"escalated",
         lin.distrust[j].empty() ? "fitted together with " + first_reason : lin.distrust[j]}};
    if (!f.problem.empty()) out[p.name]["problem"] = f.problem;
    if (!f.identifiable) continue;  // the trace does not determine it: no finding
    AddParameterViolation(r, p.name, p.unit, f.value, p.nominal, {p.name, p.lower, p.upper}, t);
  }
}

// The envelope of one channel: one violation for the channel (as without windows), naming the
// window of the worst sample (largest |dev| - allowed); how many samples leave each window is
// in the metrics. Which samples are outside is EvaluateEnvelope's, as in the envelope view.
void CheckEnvelope(const EnvelopeBand& band, const std::vector<double>& t,
                   const std::vector<double>& y, const std::vector<double>& yb, CheckResult& r) {
  const EnvelopeSamples samples = EvaluateEnvelope(band, t, y, yb);
  std::vector<std::size_t> outside(band.windows.size(), 0);
  const std::size_t count = samples.outside.size();
  std::size_t first = 0, last = 0, worst = 0;
  double worst_excess = -1, worst_dev = 0, worst_allowed = 0;
  int worst_window = -1;
  if (count > 0) {
    first = samples.outside.front();
    last = samples.outside.back();
  }
  for (const std::size_t k : samples.outside) {
    const int w = band.WindowAt(t[k]);
    const double allowed = samples.allowed[k];
    const double dev = std::abs(y[k] - yb[k]);
    if (w >= 0) ++outside[w];
    if (dev - allowed > worst_excess) {
      worst_excess = dev - allowed;
      worst_dev = dev;
      worst_allowed = allowed;
      worst = k;
      worst_window = w;
    }
  }
  json& metric = r.metrics["envelope"][band.channel];
  metric = {{"samples_outside", count}};
  if (!band.windows.empty()) {
    metric["windows"] = json::array();
    for (std::size_t w = 0; w < band.windows.size(); ++w) {
      metric["windows"].push_back({{"from", band.windows[w].from},
                                   {"to", band.windows[w].to},
                                   {"samples_outside", outside[w]}});
    }
  }
  if (count == 0) return;
  std::string where;
  if (!band.windows.empty()) {
    const std::size_t left =
        std::count_if(outside.begin(), outside.end(), [](std::size_t n) { return n > 0; });
    where = " (in " + std::to_string(left) + " of its " + std::to_string(band.windows.size()) +
            " windows)";
  }
  std::string at = " where ";
  if (worst_window >= 0) {
    const EnvelopeWindow& w = band.windows[worst_window];
    at = " at t = " + FormatNumber(t[worst], 6) + " s in the window [" + FormatNumber(w.from, 4) +
         ", " + FormatNumber(w.to, 4) + ") s, where ";
  } else if (!band.windows.empty()) {
    at = " at t = " + FormatNumber(t[worst], 6) + " s outside every window, where ";
  }
  r.violations.push_back(
      {ViolationKind::kEnvelope, band.channel, worst_dev, worst_allowed, t[first], t[last],
       band.channel + " leaves its envelope at " + std::to_string(count) + " samples between " +
           FormatNumber(t[first], 4) + " and " + FormatNumber(t[last], 4) + " s" + where +
           ": |deviation| up to " + FormatNumber(worst_dev, 4) + " " + UnitOf(band.channel) + at +
           FormatNumber(worst_allowed, 4) + " is allowed"});
}

// The probable causes of a failed unit, and what they change in its messages: the verdict
// leads with the top cause, and a parameter violation that is not the top cause says it was
// fitted alone. Why: the unit's fit frees only the banded parameters, so a unit with high rack
// friction fits a high worm F_C (the only friction it may move) and would be reported as "worm
// friction high". The screening lets every library effect and base parameter compete with the
// banded parameters on the same noise-weighted chi2.
void AddProbableCauses(const Profile& profile, const Measurement& m, const Benchmark& b,
                       const CheckOptions& options, CheckResult& r) {
  ProbableCauseOptions po;
  po.guard_seconds =
      options.cause_budget_seconds > 0 ? options.cause_budget_seconds : kDefaultCauseGuardSeconds;
  po.max_evaluations = CauseMaxEvaluations(profile, options.cause_max_evaluations);
  po.threads = std::max(1, options.cause_threads);
  for (const ParameterBand& p : b.bands.parameters) po.extra_parameters.push_back(p.name);
  r.probable_causes = FindProbableCauses(profile, {m}, po, &r.cause_search);
  for (ProbableCause& c : r.probable_causes) c.physics = CausePhysics(profile, c);
  r.causes_searched = true;
  r.cause_budget_seconds = po.guard_seconds;
  if (r.probable_causes.empty()) return;
  const ProbableCause& top = r.probable_causes.front();
  for (Violation& v : r.violations) {
    if (v.kind != ViolationKind::kParameter) continue;
    if (top.kind == CandidateKind::kParameter && top.label == v.name) continue;
    // The worm gear's friction level moves the banded F_C too: the band and the cause agree.
    const std::string instance = top.label.substr(0, top.label.find('.') + 1);  // "lugre_worm."
    if (IsFrictionLevel(top) && v.name.rfind(instance, 0) == 0 &&
        top.params.contains(v.name.substr(instance.size()))) {
      continue;
    }
    v.message += " (fitted alone; the top probable cause is " + top.label +
                 (top.channel.empty() ? "" : " on " + top.channel) + ")";
  }
}

// The channels whose envelope the verdict judges: those of the test's bands the trace has (a
// band on a channel this station lacks is skipped). Every one is a compared channel of the
// trace (ComparedChannels), since a band names only model outputs (CheckBandsAgainstModel).
bool EnvelopeJudged(const EnvelopeBand& band, const Measurement& m) {
  return m.trace.has_channel(band.channel);
}

// The check of a measurement already checked against the profile (CheckMeasurement).
CheckResult CheckMeasured(const Profile& profile, const Measurement& m, const Benchmark& b,
                          const CheckOptions& options) {
  RequireBenchmarkOf(profile, m, b);
  const std::vector<double>& t = m.trace.channel("t");
  CheckResult r;
  r.test = m.test;
  const Trace& bench = b.response;
  const std::vector<std::string> channels = ComparedChannels(m.trace);

  // Envelope: |meas - bench| <= abs + rel * |bench| at every sample, per window.
  for (const EnvelopeBand& band : b.bands.envelope) {
    if (!EnvelopeJudged(band, m)) continue;
    CheckEnvelope(band, t, m.trace.channel(band.channel), bench.channel(band.channel), r);
  }

  // Deviation metrics of every compared channel, then their limits.
  const std::vector<Measurement> runs = {m};
  const Deviations dev = ComputeDeviations(runs, {bench}, {});
  const double dt = (t.back() - t.front()) / std::max<std::size_t>(1, t.size() - 1);
  for (const std::string& c : channels) {
    const ChannelDeviation& d = dev.per_run[0].at(c);
    r.metrics["rms"][c] = d.rms;
    r.metrics["max"][c] = d.max_abs;
    r.metrics["lag"][c] =
        LagByCrossCorrelation(bench.channel(c), m.trace.channel(c), dt,
                              static_cast<int>(std::lround(std::min(0.05 / dt, 1e6))));
  }
  for (const std::string kind : {"rms", "max", "lag"}) {
    const auto it = b.bands.limits.find(kind);
    if (it == b.bands.limits.end()) continue;
    for (const auto& [c, limit] : it->second) {
      if (!r.metrics[kind].contains(c)) continue;
      const double value = r.metrics[kind][c].get<double>();
      if (std::abs(value) > limit) {
        const std::string unit = kind == "lag" ? "s" : UnitOf(c);
        r.violations.push_back(
            {ViolationKind::kMetric, kind + "." + c, value, limit, t.front(), t.back(),
             kind + " " +
                 (kind == "lag" ? "of " + c + " behind the benchmark" : "deviation of " + c) +
                 " is " + FormatNumber(value, 4) + " " + unit + ", limit " +
                 FormatNumber(limit, 4)});
      }
    }
  }
  // Physical metrics of the measured response.
  if (m.trace.has_channel("theta_sw")) {
    const auto& th = m.trace.channel("theta_sw");
    double sum = 0;
    std::size_t n = 0;
    for (std::size_t k = 0; k < th.size(); ++k) {
      if (t[k] >= t.back() - 0.2) {
        sum += th[k];
        ++n;
      }
    }
    r.metrics["theta_sw_final"] = sum / std::max<std::size_t>(1, n);
  }
  if (m.trace.has_channel("T_tb")) {
    double peak = 0, t_peak = 0;
    const auto& T = m.trace.channel("T_tb");
    for (std::size_t k = 0; k < T.size(); ++k) {
      if (std::abs(T[k]) > peak) {
        peak = std::abs(T[k]);
        t_peak = t[k];
      }
    }
    r.metrics["T_tb_peak"] = peak;
    r.metrics["T_tb_peak_time"] = t_peak;
  }
  for (const char* name : {"theta_sw_final", "T_tb_peak"}) {
    const bool final_angle = std::string(name) == "theta_sw_final";
    const auto& range = final_angle ? b.bands.theta_sw_final : b.bands.T_tb_peak;
    if (!range || !r.metrics.contains(name)) continue;
    const auto [lo, hi] = *range;
    const double value = r.metrics[name].get<double>();
    if (value < lo || value > hi) {
      r.violations.push_back(
          {ViolationKind::kMetric, name, value, value < lo ? lo : hi,
           final_angle ? t.back() - 0.2 : t.front(), t.back(),
           std::string(final_angle ? "the steering wheel settles at " : "peak |T_tb| is ") +
               FormatNumber(value, 4) + (final_angle ? " rad" : " N*m") + ", outside [" +
               FormatNumber(lo, 4) + ", " + FormatNumber(hi, 4) + "]"});
    }
  }

  // Physical parameters identified on the unit's own trace: says *what* is wrong.
  CheckParameters(profile, m, b, channels, r);

  r.verdict = r.violations.empty() ? Verdict::kPass : Verdict::kFail;
  // Only a failed unit is searched: the pass path stays free of simulations.
  if (r.verdict == Verdict::kFail && options.probable_causes)
    AddProbableCauses(profile, m, b, options, r);
  if (r.violations.empty()) {
    r.message = "the unit is within every band of test '" + m.test + "'";
  } else {
    r.message = std::to_string(r.violations.size()) +
                " band(s) violated; first: " + r.violations.front().message;
    const std::string cut_short =
        r.causes_searched ? ProbableCauseSearchNote(r.cause_search) : "";
    if (!r.probable_causes.empty()) {
      const ProbableCause& top = r.probable_causes.front();
      r.message = "probable cause" + (cut_short.empty() ? "" : " " + cut_short) + ": " +
                  CauseInWords(profile, top) + " (explains " +
                  std::to_string(std::lround(100 * top.explained)) + " % of the deviation); " +
                  r.message;
    } else if (!cut_short.empty()) {
      // Nothing named, and the guard stopped the search or its bound left candidates out: say
      // so, or "no cause" reads as "none".
      r.message = "no probable cause named " + cut_short + "; " + r.message;
    }
  }
  return r;
}

}  // namespace

void RequireBenchmarkOf(const Profile& profile, const Measurement& m, const Benchmark& b) {
  if (b.profile != profile.name || b.test != m.test) {
    throw std::invalid_argument("CheckUnit: the benchmark was prepared for profile '" + b.profile +
                                "' test '" + b.test + "', the trace is of profile '" +
                                profile.name + "' test '" + m.test + "'");
  }
  const std::vector<double>& t = m.trace.channel("t");
  if (t != b.t) {
    throw std::invalid_argument("CheckUnit: the benchmark was prepared on another sample grid (" +
                                std::to_string(b.t.size()) + " samples) than the trace's (" +
                                std::to_string(t.size()) +
                                "); prepare one for this grid (Benchmark::MatchesGrid)");
  }
}

int CauseMaxEvaluations(const Profile& profile, int requested) {
  if (requested > 0) return requested;
  return profile.cause_max_evaluations > 0 ? profile.cause_max_evaluations
                                           : kDefaultCauseEvaluations;
}

std::string CausePhysics(const Profile& profile, const ProbableCause& c) {
  static const std::map<std::string, std::string> kEffects = {
      {"column_coulomb", "column friction"},
      {"load_dependent_friction", "load-dependent worm friction"},
      {"lugre_worm", "worm friction"},
      {"motor_cogging", "motor cogging"},
      {"rack_backlash", "rack backlash"},
      {"rack_coulomb", "rack friction"},
      {"sensor_delay", "sensor delay"},
      {"sensor_gain", "sensor gain/offset error"}};
  if (c.kind == CandidateKind::kEffect) {
    const auto it = kEffects.find(c.label);
    return it != kEffects.end() ? it->second : "";
  }
  if (IsFrictionLevel(c)) return "worm gear friction level";
  // A parameter: its own one-line doc, with the effect it belongs to for a worm friction one
  // ("lugre_worm.F_C" -> "worm friction: Coulomb friction force").
  std::string doc;
  try {
    doc = profile.model.ParameterSpec(profile.model.ParameterIndex(c.label)).doc;
  } catch (const InputError&) {
    return "";
  }
  const std::size_t dot = c.label.find('.');
  if (dot != std::string::npos) {
    const std::string effect = c.label.substr(0, dot);
    const int e = profile.model.FindEffect(effect);
    const std::string type = e >= 0 ? std::string(profile.model.effects()[e]->type()) : effect;
    const auto it = kEffects.find(type);
    if (it != kEffects.end()) return it->second + " " + doc;
  }
  return doc;
}

std::string CauseInWords(const Profile& profile, const ProbableCause& c) {
  const std::string physics = CausePhysics(profile, c);
  std::string s = physics.empty() ? "" : physics + " ";
  s += c.label + (c.channel.empty() ? "" : " on " + c.channel);
  std::string values;
  // The friction level's factor first, then the forces it gives: "factor = 2, F_C = 2 N, ...".
  std::vector<std::pair<std::string, double>> params(c.params.begin(), c.params.end());
  std::stable_partition(params.begin(), params.end(),
                        [](const auto& p) { return p.first == "factor"; });
  for (const auto& [name, value] : params) {
    const auto unit = c.units.find(name);
    // A parameter cause's one value is the parameter itself: "lugre_worm.F_C = 2.1 N".
    const std::string label =
        c.kind == CandidateKind::kParameter && c.params.size() == 1 ? "" : name + " ";
    values +=
        (values.empty() ? "" : ", ") + label + "= " + FormatNumber(value, 3) +
        (unit != c.units.end() && !unit->second.empty() && unit->second != "-" ? " " + unit->second
                                                                               : "");
  }
  if (!values.empty()) s += " " + values;
  return s;
}

void CheckBandsAgainstModel(const Profile& profile, const std::string& test,
                            const std::string& source) {
  const TestSpec& spec = profile.Test(test, source);
  if (!spec.bands) return;
  const TestBands& bands = *spec.bands;
  const std::string where = "tests." + test + ".bands";
  const std::vector<std::string> channels = BandChannels(profile.model);
  for (const EnvelopeBand& e : bands.envelope) {
    RequireChannel(channels, e.channel, source, where + ".envelope." + e.channel);
  }
  for (const char* kind : {"rms", "max", "lag"}) {
    const auto it = bands.limits.find(kind);
    if (it == bands.limits.end()) continue;
    for (const auto& [c, limit] : it->second) {
      RequireChannel(channels, c, source, where + ".metrics." + kind + "." + c);
    }
  }
  for (const ParameterBand& p : bands.parameters) {
    const std::string field = where + ".parameters." + p.name;
    const std::size_t index = profile.model.ParameterIndex(p.name, source, "field " + field);
    if (profile.model.ParameterSpec(index).integer) {
      throw InputError(source, "field " + field,
                       "is discrete (an integer such as a cogging order): it has no band");
    }
  }
}

std::uint64_t SampleGridHash(std::span<const double> times) {
  std::uint64_t h = 14695981039346656037ull;  // FNV-1a 64
  for (double t : times) {
    const std::uint64_t bits = std::bit_cast<std::uint64_t>(t);
    for (int i = 0; i < 8; ++i) {
      h ^= (bits >> (8 * i)) & 0xff;
      h *= 1099511628211ull;
    }
  }
  return h;
}

bool Benchmark::MatchesGrid(std::span<const double> times) const {
  if (times.size() != t.size()) return false;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (ClampTime(times[k], duration) != t[k]) return false;
  }
  return true;
}

void CheckTestGrid(const TestSpec& spec, std::span<const double> t, const std::string& source) {
  const double duration = spec.excitation.duration();
  const double rate = spec.sample_rate;
  const std::string of_test = " (test '" + spec.name + "': " + FormatNumber(duration) + " s at " +
                              FormatNumber(rate) + " Hz)";
  if (t.size() < 2) {
    throw GridMismatchError(
        source, "t",
        "has " + std::to_string(t.size()) + " samples; a trace needs at least 2" + of_test);
  }
  // floor(duration * rate) + 1 samples from 0 to the end; the margin allows a station's clock
  // rounding and one sample past either end.
  const double expected = std::floor(duration * rate + 1e-9) + 1;
  const double allowed = expected + 2 + 1e-3 * expected;
  if (static_cast<double>(t.size()) > allowed) {
    throw GridMismatchError(source, "t",
                            "has " + std::to_string(t.size()) + " samples; the test has " +
                                FormatNumber(expected, 10) + " (at most " +
                                FormatNumber(std::floor(allowed), 10) + " are accepted)" + of_test);
  }
  const double slack = 1e-9 * std::max(1.0, duration);
  if (!std::isfinite(t.front()) || !std::isfinite(t.back()) || t.front() < -slack ||
      t.back() > duration + slack) {
    throw GridMismatchError(source, "t",
                            "spans [" + FormatNumber(t.front(), 10) + ", " +
                                FormatNumber(t.back(), 10) + "] s, outside [0, " +
                                FormatNumber(duration) + "] s" + of_test);
  }
  const double interval = (t.back() - t.front()) / static_cast<double>(t.size() - 1);
  if (!(std::abs(interval * rate - 1) <= 0.02)) {
    throw GridMismatchError(source, "t",
                            "is sampled at " + FormatNumber(1 / interval, 6) +
                                " Hz on average; the test's sample_rate is " + FormatNumber(rate) +
                                " Hz (2 % accepted)" + of_test);
  }
}

std::size_t Benchmark::Bytes() const {
  std::size_t samples = t.size();
  for (const auto& column : response.columns) samples += column.size();
  for (const BenchmarkParameter& p : parameters) {
    for (const auto& [channel, s] : p.sensitivity) samples += s.size();
  }
  return samples * sizeof(double) + 4096;  // + the bands, names and maps, roughly
}

Trace BenchmarkResponse(const Profile& profile, const std::string& test,
                        const std::vector<double>& t, const std::string& source,
                        std::chrono::steady_clock::time_point deadline,
                        const std::atomic<bool>* cancel) {
  const TestSpec& spec = profile.Test(test, source);
  const double duration = spec.excitation.duration();
  // The slack of CheckMeasurement: one rounding past either end.
  const double slack = 1e-9 * std::max(1.0, duration);
  if (t.empty()) throw InputError(source, "t", "the sample grid is empty");
  std::vector<double> grid(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (!std::isfinite(t[k]) || t[k] < -slack || t[k] > duration + slack) {
      throw InputError(source, "t",
                       "sample time " + FormatNumber(t[k], 10) +
                           " s is outside the duration of test '" + test + "' [0, " +
                           FormatNumber(duration, 4) + "] s");
    }
    if (k > 0 && !(t[k] > t[k - 1])) {
      throw InputError(
          source, "t",
          "sample times must increase strictly (at t = " + FormatNumber(t[k], 10) + " s)");
    }
    grid[k] = ClampTime(t[k], duration);
  }
  const Model& model = profile.model;
  SimulationOptions options = LabSimulationOptions();
  options.deadline = deadline;
  options.cancel = cancel;
  Simulation sim(model, model.nominal(), spec.excitation, grid, options);
  sim.Run();
  return sim.Output();
}

// Why a secant and not a derivative: with LuGre stick-slip the response is not smooth in the
// friction parameters. Whether and when the pinion sticks changes at thresholds, so a
// derivative from a tiny step (the fit's 1e-3 of scale) sees local kinks and integrator jitter
// and can be off by a large factor from how the response changes over a tolerance band. The
// linear estimate is trusted only in the band's interior (kEscalationMargin = a quarter width
// inside each limit) and within the secant's span, so the slope that matters is the chord over
// that region: a central secant over nominal +- h with h a quarter of the band width (for the
// shipped F_C band [0.6, 1.6] N: +-0.25 N around 1 N), at least 5 % of |nominal| so that a narrow
// taught band still averages over stick-slip. Central, so the curvature cancels to first order.
std::shared_ptr<const Benchmark> PrepareBenchmark(const Profile& profile, const std::string& test,
                                                  const std::vector<double>& t,
                                                  const std::string& source,
                                                  std::chrono::steady_clock::time_point deadline,
                                                  const std::atomic<bool>* cancel) {
  CheckTestGrid(profile.Test(test, source), t, source);
  SimulationOptions options = LabSimulationOptions();
  options.deadline = deadline;
  options.cancel = cancel;
  auto b = std::make_shared<Benchmark>();
  b->profile = profile.name;
  b->test = test;
  CheckBandsAgainstModel(profile, test, source);
  if (const auto& bands = profile.Test(test, source).bands) b->bands = *bands;
  b->response = BenchmarkResponse(profile, test, t, source, deadline, cancel);
  b->t = b->response.channel("t");
  b->duration = profile.Test(test, source).excitation.duration();
  b->grid_hash = SampleGridHash(t);
  const Model& model = profile.model;
  const std::vector<std::string> channels = ComparedChannels(b->response);
  const Excitation& excitation = profile.Test(test, source).excitation;
  for (const ParameterBand& band : b->bands.parameters) {
    BenchmarkParameter p;
    p.name = band.name;
    p.index = model.ParameterIndex(band.name);
    const ParamSpec& spec = model.ParameterSpec(p.index);
    p.unit = spec.unit;
    p.nominal = model.nominal()[p.index];
    p.lower = band.lower;
    p.upper = band.upper;
    double h = std::max(kSecantBandFraction * (band.upper - band.lower),
                        kMinSecantRelativeStep * std::abs(p.nominal));
    if (!(h > 0)) h = 1e-3;  // a zero-width band at a zero nominal: any small step
    // Keep both ends admissible (an open lower bound of 0 stays excluded).
    if (std::isfinite(spec.lower)) h = std::min(h, 0.999 * (p.nominal - spec.lower));
    if (std::isfinite(spec.upper)) h = std::min(h, spec.upper - p.nominal);
    if (!(h > 0)) {
      throw InputError(source, "field tests." + test + ".bands.parameters." + band.name,
                       "its nominal value " + FormatNumber(p.nominal, 4) + " " + p.unit +
                           " sits on a bound of the parameter, so it cannot be varied");
    }
    p.step = h;
    std::vector<double> lo = model.nominal(), hi = model.nominal();
    lo[p.index] -= h;
    hi[p.index] += h;
    Simulation sim_lo(model, lo, excitation, b->t, options);
    Simulation sim_hi(model, hi, excitation, b->t, options);
    sim_lo.Run();
    sim_hi.Run();
    const Trace y_lo = sim_lo.Output(), y_hi = sim_hi.Output();
    for (const std::string& c : channels) {
      const std::vector<double>& a = y_lo.channel(c);
      const std::vector<double>& z = y_hi.channel(c);
      std::vector<double>& s = p.sensitivity[c];
      s.resize(a.size());
      for (std::size_t k = 0; k < a.size(); ++k) s[k] = (z[k] - a[k]) / (2 * h);
    }
    b->parameters.push_back(std::move(p));
  }
  return b;
}

CheckResult CheckUnit(const Profile& profile, const Trace& measured, const Benchmark& benchmark,
                      const std::string& source, const CheckOptions& options) {
  CheckResult r;
  r.test = measured.meta("test").value_or("");
  Measurement m;
  try {
    m = CheckMeasurement(profile, measured, source);
  } catch (const InputMismatchError& e) {
    r.verdict = Verdict::kInvalid;
    r.reason = "input_mismatch";
    r.message = e.problem();
    return r;
  }
  return CheckMeasured(profile, m, benchmark, options);
}

CheckResult CheckUnit(const Profile& profile, const Trace& measured, const std::string& source,
                      const CheckOptions& options) {
  const auto test = measured.meta("test");
  // No or an unknown test: CheckMeasurement throws the InputError that names it.
  if (!test || !profile.tests.contains(*test)) CheckMeasurement(profile, measured, source);
  const std::shared_ptr<const Benchmark> b =
      PrepareBenchmark(profile, *test, measured.channel("t"), source);
  return CheckUnit(profile, measured, *b, source, options);
}

double AllowedDeviation(const EnvelopeBand& band, double t, double bench) {
  const int w = band.WindowAt(t);
  const double abs_tol = w < 0 ? band.abs : band.windows[w].abs;
  const double rel_tol = w < 0 ? band.rel : band.windows[w].rel;
  return abs_tol + rel_tol * std::abs(bench);
}

EnvelopeSamples EvaluateEnvelope(const EnvelopeBand& band, std::span<const double> t,
                                 std::span<const double> y, std::span<const double> bench) {
  if (y.size() != t.size() || bench.size() != t.size()) {
    throw std::invalid_argument("EvaluateEnvelope: " + band.channel + " has " +
                                std::to_string(y.size()) + " samples, its benchmark " +
                                std::to_string(bench.size()) + ", the grid " +
                                std::to_string(t.size()));
  }
  EnvelopeSamples out;
  out.allowed.resize(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    out.allowed[k] = AllowedDeviation(band, t[k], bench[k]);
    // Written as "not inside", so a NaN deviation would count as inside, as it always has.
    if (std::abs(y[k] - bench[k]) > out.allowed[k]) out.outside.push_back(k);
  }
  return out;
}

EnvelopeView BuildEnvelopeView(const Profile& profile, const Trace& measured,
                               const Benchmark& benchmark, const std::string& source,
                               const std::vector<std::string>& only) {
  EnvelopeView view;
  // The check's own preparation of the trace (t clamped into the test, the station channels
  // required); a T_in that does not follow the excitation is reported, not thrown.
  const Measurement m = CheckMeasurement(profile, measured, source, &view.input_mismatch);
  view.judged = view.input_mismatch.empty();
  RequireBenchmarkOf(profile, m, benchmark);
  view.test = m.test;
  view.t = m.trace.channel("t");
  const std::vector<std::string> compared = ComparedChannels(m.trace);
  for (const std::string& c : only) {
    if (std::find(compared.begin(), compared.end(), c) == compared.end()) {
      std::string list;
      for (const std::string& name : compared) list += (list.empty() ? "" : ", ") + name;
      throw InputError(
          source, "field channels",
          "'" + c + "' is not a compared channel of this trace (it has: " + list + ")");
    }
  }
  for (const std::string& c : compared) {
    if (!only.empty() && std::find(only.begin(), only.end(), c) == only.end()) continue;
    EnvelopeChannelView ch;
    ch.channel = c;
    ch.unit = UnitOf(c);
    ch.measured = m.trace.channel(c);
    ch.bench = benchmark.response.channel(c);
    ch.residual.resize(ch.measured.size());
    for (std::size_t k = 0; k < ch.measured.size(); ++k) {
      ch.residual[k] = ch.measured[k] - ch.bench[k];
    }
    for (const EnvelopeBand& band : benchmark.bands.envelope) {
      if (band.channel != c || !EnvelopeJudged(band, m)) continue;
      EnvelopeSamples samples = EvaluateEnvelope(band, view.t, ch.measured, ch.bench);
      ch.lower.resize(ch.bench.size());
      ch.upper.resize(ch.bench.size());
      for (std::size_t k = 0; k < ch.bench.size(); ++k) {
        ch.lower[k] = ch.bench[k] - samples.allowed[k];
        ch.upper[k] = ch.bench[k] + samples.allowed[k];
      }
      ch.outside = std::move(samples.outside);
      ch.band = band;
    }
    view.channels.push_back(std::move(ch));
  }
  return view;
}

nlohmann::json CheckResultToJson(const CheckResult& r) {
  nlohmann::json j = {{"verdict", r.verdict}, {"test", r.test}, {"message", r.message}};
  if (!r.reason.empty()) j["reason"] = r.reason;
  j["violations"] = nlohmann::json::array();
  for (const Violation& v : r.violations) {
    j["violations"].push_back({{"kind", v.kind},
                               {"name", v.name},
                               {"value", v.value},
                               {"limit", v.limit},
                               {"t_from", v.t_from},
                               {"t_to", v.t_to},
                               {"message", v.message}});
  }
  j["metrics"] = r.metrics;
  j["probable_causes"] = ProbableCausesToJson(r.probable_causes);
  if (r.causes_searched) {
    j["probable_cause_search"] = ProbableCauseSearchToJson(r.cause_search);
  }
  return j;
}

std::string CheckResultText(const CheckResult& r) {
  std::ostringstream s;
  s << "verdict: " << VerdictName(r.verdict) << (r.reason.empty() ? "" : " (" + r.reason + ")")
    << "\n"
    << r.message << "\n";
  for (const Violation& v : r.violations) s << "  - " << v.message << "\n";
  if (!r.probable_causes.empty()) {
    s << "probable causes (share of the deviation each explains alone):\n";
    for (const ProbableCause& c : r.probable_causes) s << "  - " << c.description << "\n";
  } else if (r.causes_searched) {
    s << "probable causes: none found (no library effect or parameter explains a material share "
         "of the deviation)\n";
  }
  return s.str();
}

}  // namespace epsqc
