#include "core/lab/compare.hpp"

#include <fmt/format.h>

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/model/units.hpp"

namespace epsqc {
namespace {

std::vector<double> Residual(const std::vector<double>& measured,
                             const std::vector<double>& model) {
  std::vector<double> r(measured.size());
  for (std::size_t k = 0; k < r.size(); ++k) r[k] = measured[k] - model[k];
  return r;
}

// Chirp rate a [Hz/s] of a chirp excitation (T_in = A sin(2 pi a t^2)), or nullopt.
std::optional<double> ChirpRate(const Excitation& excitation) {
  if (excitation.type() != Excitation::Type::kChirp) return std::nullopt;
  const nlohmann::json j = excitation.ToJson();
  if (!j.contains("a") || !j["a"].is_number()) return std::nullopt;
  return j["a"].get<double>();
}

}  // namespace

CompareReport RunCompare(const Profile& profile, const std::vector<Measurement>& runs,
                         const CompareOptions& options) {
  if (runs.empty()) throw InputError("", "--measured", "at least one measured file is needed");
  const Model& model = profile.model;
  CompareReport report;
  report.profile = profile.name;
  for (const auto& e : model.effects()) report.effects.push_back(e->name());
  report.gear_ratio = model.nominal()[model.ParameterIndex("i")];

  // The model at every trace's sample times, and the residual statistics of evaluation.hpp.
  const Evaluator evaluator(model, profile, runs, options.simulation);
  std::vector<Trace> outputs = evaluator.Simulate(model.nominal());
  report.noise = EstimateNoise(runs);
  const Deviations deviations = ComputeDeviations(runs, outputs, report.noise);
  report.pooled = deviations.pooled;

  for (std::size_t r = 0; r < runs.size(); ++r) {
    const Measurement& m = runs[r];
    TraceComparison tc;
    tc.source = m.source;
    tc.test = m.test;
    const Excitation& excitation = profile.Test(m.test, m.source).excitation;
    tc.excitation = excitation.type_name();
    const std::optional<double> chirp_rate = ChirpRate(excitation);
    const Trace& model_out = outputs[r];
    const std::vector<double>& t = m.trace.channel("t");
    const std::vector<double>& T_in = m.trace.channel("T_in");
    // Motor angle [rad] = i * theta_pg: the angle cogging repeats in (docs/model.md §7).
    std::vector<double> motor_angle = model_out.channel("theta_pg");
    for (double& v : motor_angle) v *= report.gear_ratio;

    for (const std::string& c : ComparedChannels(m.trace)) {
      ChannelComparison cc;
      cc.channel = c;
      const ChannelInfo* info = FindChannel(c);
      cc.unit = info ? std::string(info->si_unit) : "";
      cc.deviation = deviations.per_run[r].at(c);
      const std::vector<double> residual = Residual(m.trace.channel(c), model_out.channel(c));
      const double noise = report.noise.contains(c) ? report.noise.at(c) : 0.0;
      cc.worst_windows = LargestResidualWindows(t, residual, options.window, options.top_windows);
      cc.vs_omega_pg =
          BinByVelocity(t, model_out.channel("omega_pg"), residual, noise, options.velocity);
      cc.vs_v_r = BinByVelocity(t, model_out.channel("v_r"), residual, noise, options.velocity);
      cc.motor_orders = ComputeOrderSpectrum(motor_angle, residual, options.max_order);
      cc.whiteness = ComputeWhiteness(residual, T_in, options.max_lag);
      if (chirp_rate) {
        cc.chirp = ComputeChirpResponse(t, m.trace.channel(c), model_out.channel(c), *chirp_rate,
                                        options.chirp);
      }
      tc.channels.push_back(std::move(cc));
    }
    tc.loop_measured =
        ComputeLoop(m.trace.channel("theta_sw"), m.trace.channel("T_tb"), options.loop_points);
    tc.loop_model =
        ComputeLoop(model_out.channel("theta_sw"), model_out.channel("T_tb"), options.loop_points);
    tc.measured = m.trace;
    tc.model = std::move(outputs[r]);
    report.traces.push_back(std::move(tc));
  }
  return report;
}

// ---------------------------------------------------------------------------------------------
// JSON

namespace {

using nlohmann::json;

json DeviationJson(const ChannelDeviation& d, bool with_time) {
  json j = {{"samples", d.samples},         {"rms", d.rms},     {"max_abs", d.max_abs},
            {"fit_percent", d.fit_percent}, {"noise", d.noise}, {"ratio", d.ratio}};
  if (with_time) j["t_max"] = d.t_max;
  return j;
}

json VelocityJson(const VelocitySignature& s, const char* unit) {
  json bins = json::array();
  for (const VelocityBin& b : s.bins) {
    bins.push_back({{"v_lo", b.v_lo},
                    {"v_hi", b.v_hi},
                    {"count", b.count},
                    {"mean", b.mean},
                    {"standard_error", b.standard_error}});
  }
  return {{"unit", unit},
          {"v_max", s.v_max},
          {"bins", bins},
          {"step", s.step},
          {"step_standard_error", s.step_standard_error},
          {"step_in_noise", s.step_in_noise},
          {"step_z", s.step_z},
          {"reversals", s.reversals},
          {"burst_rms", s.burst_rms},
          {"elsewhere_rms", s.elsewhere_rms},
          {"burst_ratio", s.burst_ratio},
          {"burst_fraction", s.burst_fraction}};
}

json OrdersJson(const OrderSpectrum& o) {
  return {{"orders", o.orders},
          {"amplitude", o.amplitude},
          {"phase", o.phase},
          {"peak_order", o.peak_order},
          {"peak_amplitude", o.peak_amplitude},
          {"peak_prominence", o.peak_prominence},
          {"revolutions", o.revolutions}};
}

json WhitenessJson(const Whiteness& w) {
  return {{"autocorrelation", w.autocorrelation},
          {"ljung_box_q", w.ljung_box_q},
          {"dof", w.dof},
          {"p_value", w.p_value},
          {"cross_lags", w.cross_lags},
          {"cross_correlation", w.cross_correlation},
          {"significance_bound", w.significance_bound},
          {"max_abs_cross", w.max_abs_cross}};
}

json ChirpJson(const ChirpResponse& c) {
  return {{"frequency", c.frequency},
          {"measured_amplitude", c.measured_amplitude},
          {"model_amplitude", c.model_amplitude},
          {"amplitude_ratio", c.amplitude_ratio},
          {"phase_difference", c.phase_difference},
          {"delay", c.delay},
          {"delay_standard_error", c.delay_standard_error},
          {"mean_amplitude_ratio", c.mean_amplitude_ratio}};
}

}  // namespace

nlohmann::json CompareToJson(const CompareReport& report) {
  json pooled = json::object();
  for (const auto& [c, d] : report.pooled) pooled[c] = DeviationJson(d, false);
  json traces = json::array();
  for (const TraceComparison& tc : report.traces) {
    json channels = json::object();
    for (const ChannelComparison& cc : tc.channels) {
      json j = DeviationJson(cc.deviation, true);
      j["unit"] = cc.unit;
      json windows = json::array();
      for (const ResidualWindow& w : cc.worst_windows) {
        windows.push_back({{"t_start", w.t_start}, {"t_end", w.t_end}, {"rms", w.rms}});
      }
      j["worst_windows"] = windows;
      j["velocity"] = {{"omega_pg", VelocityJson(cc.vs_omega_pg, "rad/s")},
                       {"v_r", VelocityJson(cc.vs_v_r, "m/s")}};
      j["motor_orders"] = OrdersJson(cc.motor_orders);
      j["whiteness"] = WhitenessJson(cc.whiteness);
      j["chirp"] = cc.chirp ? ChirpJson(*cc.chirp) : json(nullptr);
      channels[cc.channel] = std::move(j);
    }
    const std::vector<double>& t = tc.measured.channel("t");
    traces.push_back({{"source", tc.source},
                      {"test", tc.test},
                      {"excitation", tc.excitation},
                      {"samples", tc.measured.num_samples()},
                      {"duration", t.empty() ? 0.0 : t.back() - t.front()},
                      {"channels", channels},
                      {"hysteresis",
                       {{"x", "theta_sw"},
                        {"y", "T_tb"},
                        {"unit", "J"},
                        {"area_measured", tc.loop_measured.area},
                        {"area_model", tc.loop_model.area}}}});
  }
  return {{"schema", "epsqc.compare/1"},
          {"profile", report.profile},
          {"effects", report.effects},
          {"gear_ratio", report.gear_ratio},
          {"noise", report.noise},
          {"pooled", pooled},
          {"traces", traces}};
}

// ---------------------------------------------------------------------------------------------
// Text

namespace {

std::string G(double v) { return fmt::format("{:.3g}", v); }

void DeviationRow(std::ostringstream& out, const std::string& channel, const std::string& unit,
                  const ChannelDeviation& d, bool with_time) {
  // fmt::bytes: padded by bytes, as printf's %-9s was (a plain string pads by display width).
  out << fmt::format("  {:<9} {:<6} {:>10.4g} {:>10.4g} {:>9} {:>8.2f} {:>10.4g} {:>9.2f}\n",
                     fmt::bytes(channel), fmt::bytes(unit), d.rms, d.max_abs,
                     with_time ? fmt::format("{:.3f}", d.t_max) : "-", d.fit_percent, d.noise,
                     d.ratio);
}

const char* kHeader =
    "  channel   unit          rms  max |dev|  at t [s]    fit %      noise rms/noise\n";

}  // namespace

std::string CompareToText(const CompareReport& report) {
  std::ostringstream out;
  std::string effects;
  for (const std::string& e : report.effects) effects += (effects.empty() ? "" : ", ") + e;
  out << "epsqc compare: profile '" << report.profile
      << "' (effects: " << (effects.empty() ? "none" : effects) << "), nominal parameters, "
      << report.traces.size() << " trace" << (report.traces.size() == 1 ? "" : "s") << "\n";
  out << "residual = measured - model; noise estimated from the data; rms/noise ~ 1 means the\n"
         "model explains the channel down to the noise.\n";
  for (const TraceComparison& tc : report.traces) {
    out << "\n"
        << tc.source << " (test " << tc.test << ", " << tc.measured.num_samples() << " samples)\n"
        << kHeader;
    for (const ChannelComparison& cc : tc.channels) {
      DeviationRow(out, cc.channel, cc.unit, cc.deviation, true);
    }
    for (const ChannelComparison& cc : tc.channels) {
      out << "  " << cc.channel << ":";
      if (!cc.worst_windows.empty()) {
        const ResidualWindow& w = cc.worst_windows.front();
        out << " worst window " << fmt::format("{:.3f}", w.t_start) << "-"
            << fmt::format("{:.3f}", w.t_end) << " s (rms " << G(w.rms) << ");";
      }
      out << " Ljung-Box p " << G(cc.whiteness.p_value) << "; max |xcorr T_in| "
          << G(cc.whiteness.max_abs_cross) << "\n";
      out << "    step at omega_pg=0 " << G(cc.vs_omega_pg.step_in_noise) << " noise (z "
          << G(cc.vs_omega_pg.step_z) << "); bursts after reversals: omega_pg x"
          << G(cc.vs_omega_pg.burst_ratio) << ", v_r x" << G(cc.vs_v_r.burst_ratio) << "\n";
      out << "    motor order peak " << cc.motor_orders.peak_order << " (amplitude "
          << G(cc.motor_orders.peak_amplitude) << " " << cc.unit << ", "
          << G(cc.motor_orders.peak_prominence) << "x the median order, over "
          << G(cc.motor_orders.revolutions) << " motor rev)\n";
      if (cc.chirp) {
        out << "    chirp: amplitude ratio " << G(cc.chirp->mean_amplitude_ratio)
            << ", equivalent delay " << G(cc.chirp->delay * 1e3) << " ms (+- "
            << G(cc.chirp->delay_standard_error * 1e3) << ")\n";
      }
    }
    out << "  T_tb-theta_sw loop area: measured " << G(tc.loop_measured.area) << " J, model "
        << G(tc.loop_model.area) << " J\n";
  }
  if (report.traces.size() > 1) {
    out << "\nall traces\n" << kHeader;
    for (const auto& [c, d] : report.pooled) {
      const ChannelInfo* info = FindChannel(c);
      DeviationRow(out, c, info ? std::string(info->si_unit) : "", d, false);
    }
  }
  return out.str();
}

}  // namespace epsqc
