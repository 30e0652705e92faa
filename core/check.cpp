#include "core/check.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.hpp"
#include "core/format.hpp"
#include "core/lab/evaluation.hpp"
#include "core/lab/fit_profile.hpp"
#include "core/lab/measurements.hpp"

namespace epsqc {
namespace {

std::string Num(double v, int digits = 4) { return FormatNumber(v, digits); }

std::string UnitOf(const std::string& channel) {
  if (channel == "T_tb") return "N*m";
  if (channel == "x_r") return "m";
  if (channel.rfind("omega", 0) == 0) return "rad/s";
  if (channel == "v_r") return "m/s";
  return "rad";
}

// [lo, hi] from a JSON pair, or InputError naming the field.
std::pair<double, double> Range(const nlohmann::json& j, const std::string& source,
                                const std::string& field) {
  if (!j.is_array() || j.size() != 2 || !j[0].is_number() || !j[1].is_number() ||
      !(j[0].get<double>() <= j[1].get<double>())) {
    throw InputError(source, "field " + field, "must be [lower, upper] with lower <= upper");
  }
  return {j[0].get<double>(), j[1].get<double>()};
}

double Number(const nlohmann::json& j, const std::string& source, const std::string& field) {
  if (!j.is_number() || !std::isfinite(j.get<double>()) || j.get<double>() < 0) {
    throw InputError(source, "field " + field, "must be a number >= 0");
  }
  return j.get<double>();
}

// Lag [s] of `measured` behind `bench` by cross-correlation over +-max_lag samples (positive:
// the measurement lags).
double LagByCrossCorrelation(const std::vector<double>& bench, const std::vector<double>& measured,
                             double dt, int max_lag) {
  const std::size_t n = bench.size();
  double mb = 0, mm = 0;
  for (std::size_t k = 0; k < n; ++k) {
    mb += bench[k];
    mm += measured[k];
  }
  mb /= n;
  mm /= n;
  double best = -INFINITY;
  int best_lag = 0;
  for (int lag = -max_lag; lag <= max_lag; ++lag) {
    double s = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const long j = static_cast<long>(k) - lag;
      if (j < 0 || j >= static_cast<long>(n)) continue;
      s += (measured[k] - mm) * (bench[j] - mb);
    }
    if (s > best) {
      best = s;
      best_lag = lag;
    }
  }
  return best_lag * dt;
}

}  // namespace

CheckResult CheckUnit(const Profile& profile, const Trace& measured, const std::string& source) {
  CheckResult r;
  r.test = measured.meta("test").value_or("");
  Measurement m;
  try {
    m = CheckMeasurement(profile, measured, source);
  } catch (const InputMismatchError& e) {
    r.verdict = "invalid";
    r.reason = "input_mismatch";
    r.message = e.problem();
    return r;
  }
  const TestSpec& spec = profile.Test(m.test, source);
  const std::string where = "tests." + m.test + ".bands";
  const nlohmann::json bands = spec.extra.value("bands", nlohmann::json::object());
  if (!bands.is_object()) throw InputError(source, "field " + where, "must be an object");
  const std::vector<Measurement> runs = {m};
  const Evaluator evaluator(profile.model, profile, runs);
  const Trace bench = evaluator.Simulate(profile.model.nominal()).front();
  const std::vector<double>& t = m.trace.channel("t");
  const std::vector<std::string> channels = ComparedChannels(m.trace);

  // Envelope: |meas - bench| <= abs + rel * |bench| at every sample.
  // (Each band object is a named local: iterating items() of a temporary would dangle.)
  const nlohmann::json envelope = bands.value("envelope", nlohmann::json::object());
  if (!envelope.is_object())
    throw InputError(source, "field " + where + ".envelope", "must be an object");
  for (const auto& [channel, band] : envelope.items()) {
    if (!band.is_object()) {
      throw InputError(source, "field " + where + ".envelope." + channel,
                       "must be an object {\"abs\": ..., \"rel\": ...}");
    }
    const std::string field = where + ".envelope." + channel;
    if (!m.trace.has_channel(channel)) continue;  // a band on a channel this station lacks
    const double abs_tol = Number(band.value("abs", nlohmann::json(0.0)), source, field + ".abs");
    const double rel_tol = Number(band.value("rel", nlohmann::json(0.0)), source, field + ".rel");
    const auto& y = m.trace.channel(channel);
    const auto& yb = bench.channel(channel);
    double worst_excess = 0, worst_dev = 0, worst_allowed = 0;
    std::size_t first = y.size(), last = 0, count = 0;
    for (std::size_t k = 0; k < y.size(); ++k) {
      const double allowed = abs_tol + rel_tol * std::abs(yb[k]);
      const double dev = std::abs(y[k] - yb[k]);
      if (dev > allowed) {
        ++count;
        first = std::min(first, k);
        last = k;
        if (dev - allowed > worst_excess) {
          worst_excess = dev - allowed;
          worst_dev = dev;
          worst_allowed = allowed;
        }
      }
    }
    r.metrics["envelope"][channel] = {{"samples_outside", count}};
    if (count > 0) {
      r.violations.push_back(
          {"envelope", channel, worst_dev, worst_allowed, t[first], t[last],
           channel + " leaves its envelope at " + std::to_string(count) + " samples between " +
               Num(t[first]) + " and " + Num(t[last]) + " s: |deviation| up to " + Num(worst_dev) +
               " " + UnitOf(channel) + " where " + Num(worst_allowed) + " is allowed"});
    }
  }

  // Deviation metrics of every compared channel, then their limits.
  const Deviations dev = ComputeDeviations(runs, {bench}, {});
  for (const std::string& c : channels) {
    const ChannelDeviation& d = dev.per_run[0].at(c);
    r.metrics["rms"][c] = d.rms;
    r.metrics["max"][c] = d.max_abs;
    const double dt = (t.back() - t.front()) / std::max<std::size_t>(1, t.size() - 1);
    r.metrics["lag"][c] = LagByCrossCorrelation(bench.channel(c), m.trace.channel(c), dt,
                                                static_cast<int>(std::lround(0.05 / dt)));
  }
  const nlohmann::json metric_bands = bands.value("metrics", nlohmann::json::object());
  if (!metric_bands.is_object()) {
    throw InputError(source, "field " + where + ".metrics", "must be an object");
  }
  for (const char* kind : {"rms", "max", "lag"}) {
    const nlohmann::json limits = metric_bands.value(kind, nlohmann::json::object());
    if (!limits.is_object()) {
      throw InputError(source, "field " + where + ".metrics." + kind,
                       "must be an object of channel limits");
    }
    for (const auto& [c, limit_json] : limits.items()) {
      if (!r.metrics[kind].contains(c)) continue;
      const double limit =
          Number(limit_json, source, where + ".metrics." + std::string(kind) + "." + c);
      const double value = r.metrics[kind][c].get<double>();
      if (std::abs(value) > limit) {
        const std::string unit = std::string(kind) == "lag" ? "s" : UnitOf(c);
        r.violations.push_back(
            {"metric", std::string(kind) + "." + c, value, limit, t.front(), t.back(),
             std::string(kind) + " " +
                 (std::string(kind) == "lag" ? "of " + c + " behind the benchmark"
                                             : "deviation of " + c) +
                 " is " + Num(value) + " " + unit + ", limit " + Num(limit)});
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
    if (!metric_bands.contains(name) || !r.metrics.contains(name)) continue;
    const auto [lo, hi] = Range(metric_bands[name], source, where + ".metrics." + name);
    const double value = r.metrics[name].get<double>();
    if (value < lo || value > hi) {
      const bool final_angle = std::string(name) == "theta_sw_final";
      r.violations.push_back(
          {"metric", name, value, value < lo ? lo : hi, final_angle ? t.back() - 0.2 : t.front(),
           t.back(),
           std::string(final_angle ? "the steering wheel settles at " : "peak |T_tb| is ") +
               Num(value) + (final_angle ? " rad" : " N*m") + ", outside [" + Num(lo) + ", " +
               Num(hi) + "]"});
    }
  }

  // Physical parameters identified on the unit's own trace: says *what* is wrong.
  const nlohmann::json parameter_bands = bands.value("parameters", nlohmann::json::object());
  if (!parameter_bands.is_object()) {
    throw InputError(source, "field " + where + ".parameters", "must be an object");
  }
  if (!parameter_bands.empty()) {
    std::vector<std::string> names;
    for (const auto& [name, range] : parameter_bands.items()) {
      Range(range, source, where + ".parameters." + name);
      profile.model.ParameterIndex(name, source, "field " + where + ".parameters." + name);
      names.push_back(name);
    }
    const ProfileFit fit = FitProfile(profile, runs, names, 1);
    for (const FittedParameter& p : fit.fit.fitted) {
      const auto [lo, hi] = Range(parameter_bands[p.name], source, where + ".parameters." + p.name);
      const double nominal = profile.model.nominal()[profile.model.ParameterIndex(p.name)];
      r.metrics["parameters"][p.name] = {
          {"value", p.value}, {"nominal", nominal}, {"identifiable", p.identifiable}};
      if (!p.identifiable) continue;  // the trace does not determine it: no finding
      if (p.value < lo || p.value > hi) {
        std::string ratio = nominal != 0 ? " (" + Num(p.value / nominal, 3) + "x nominal)" : "";
        r.violations.push_back({"parameter", p.name, p.value, p.value < lo ? lo : hi, t.front(),
                                t.back(),
                                p.name + " = " + Num(p.value) + " " + p.unit + ratio +
                                    ", outside [" + Num(lo) + ", " + Num(hi) + "]"});
      }
    }
  }
  r.verdict = r.violations.empty() ? "pass" : "fail";
  r.message = r.violations.empty()
                  ? "the unit is within every band of test '" + m.test + "'"
                  : std::to_string(r.violations.size()) +
                        " band(s) violated; first: " + r.violations.front().message;
  return r;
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
  return j;
}

std::string CheckResultText(const CheckResult& r) {
  std::ostringstream s;
  s << "verdict: " << r.verdict << (r.reason.empty() ? "" : " (" + r.reason + ")") << "\n"
    << r.message << "\n";
  for (const Violation& v : r.violations) s << "  - " << v.message << "\n";
  return s.str();
}

}  // namespace epsqc
