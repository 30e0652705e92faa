#include "server/report/compare_report.hpp"

#include <fmt/format.h>

namespace epsqc::report {
namespace {

std::string G(double v, fmt::format_string<double> format = "{:.4g}") {
  return fmt::vformat(format, fmt::make_format_args(v));
}

std::vector<std::string> DeviationRow(const std::string& name, const ChannelDeviation& d,
                                      bool with_time) {
  return {name,
          G(d.rms),
          G(d.max_abs),
          with_time ? G(d.t_max, "{:.3f}") : "-",
          G(d.fit_percent, "{:.2f}"),
          G(d.noise),
          G(d.ratio, "{:.2f}")};
}

const std::vector<std::string> kDeviationHeader = {"channel", "rms",   "max |dev|",  "at t [s]",
                                                   "fit [%]", "noise", "rms / noise"};

Chart MakeChart(std::string title, Axis x_axis, Axis y_axis, std::vector<double> x = {}) {
  Chart c;
  c.title = std::move(title);
  c.x_axis = std::move(x_axis);
  c.y_axis = std::move(y_axis);
  c.x = std::move(x);
  return c;
}

Series Line(std::string label, std::vector<double> y, std::string color, bool points = false) {
  Series s;
  s.label = std::move(label);
  s.y = std::move(y);
  s.color = std::move(color);
  s.points = points;
  return s;
}

Series Xy(std::string label, std::vector<double> x, std::vector<double> y, std::string color) {
  Series s = Line(std::move(label), std::move(y), std::move(color));
  s.x = std::move(x);
  return s;
}

Chart VelocityChart(const ChannelComparison& cc, const VelocitySignature& s, const char* v_name,
                    const char* v_unit) {
  Chart c;
  c.title = "residual " + cc.channel + " against model " + v_name + " (bin mean +- standard error)";
  c.x_axis = {v_name, v_unit};
  c.y_axis = {"residual " + cc.channel, cc.unit};
  Series mean = Line("mean", {}, "#1f77b4", true), lo = Line("mean - se", {}, "#aaaaaa"),
         hi = Line("mean + se", {}, "#aaaaaa");
  for (const VelocityBin& b : s.bins) {
    if (b.count == 0) continue;
    c.x.push_back(0.5 * (b.v_lo + b.v_hi));
    mean.y.push_back(b.mean);
    lo.y.push_back(b.mean - b.standard_error);
    hi.y.push_back(b.mean + b.standard_error);
  }
  c.series = {mean, lo, hi};
  return c;
}

void AddChannelCharts(Section& section, const TraceComparison& tc, const ChannelComparison& cc) {
  const std::vector<double>& t = tc.measured.channel("t");
  const std::vector<double>& y = tc.measured.channel(cc.channel);
  const std::vector<double>& ym = tc.model.channel(cc.channel);
  std::vector<double> residual(y.size());
  for (std::size_t k = 0; k < y.size(); ++k) residual[k] = y[k] - ym[k];
  const std::string sync = tc.source + "/" + cc.channel;

  Chart overlay =
      MakeChart(cc.channel + ": measured and model", {"t", "s"}, {cc.channel, cc.unit}, t);
  overlay.series = {Line("measured", y, "#1f77b4"), Line("model", ym, "#d62728")};
  overlay.sync = sync;
  section.blocks.push_back(overlay);
  Chart res = MakeChart(cc.channel + ": residual (measured - model)", {"t", "s"},
                        {"residual " + cc.channel, cc.unit}, t);
  res.series = {Line("residual", residual, "#2ca02c")};
  res.height = 180;
  res.sync = sync;
  section.blocks.push_back(res);

  section.blocks.push_back(VelocityChart(cc, cc.vs_omega_pg, "omega_pg", "rad/s"));
  section.blocks.push_back(VelocityChart(cc, cc.vs_v_r, "v_r", "m/s"));

  Chart orders = MakeChart(cc.channel + ": residual order spectrum in motor angle (i * theta_pg)",
                           {"order N", "cycles/motor rev"}, {"amplitude", cc.unit});
  for (int n : cc.motor_orders.orders) orders.x.push_back(n);
  orders.series = {Line("amplitude", cc.motor_orders.amplitude, "#9467bd", true)};
  section.blocks.push_back(orders);

  if (cc.chirp) {
    Chart ratio = MakeChart(cc.channel + ": chirp amplitude ratio measured / model", {"f", "Hz"},
                            {"ratio", ""}, cc.chirp->frequency);
    ratio.series = {Line("measured / model", cc.chirp->amplitude_ratio, "#ff7f0e")};
    section.blocks.push_back(ratio);
    Chart phase =
        MakeChart(cc.channel + ": chirp phase difference measured - model (equivalent delay " +
                      G(cc.chirp->delay * 1e3, "{:.3g}") + " ms)",
                  {"f", "Hz"}, {"phase difference", "rad"}, cc.chirp->frequency);
    std::vector<double> fit;
    for (double f : cc.chirp->frequency)
      fit.push_back(-2 * 3.141592653589793 * f * cc.chirp->delay);
    phase.series = {Line("measured - model", cc.chirp->phase_difference, "#ff7f0e"),
                    Line("-2 pi f tau", fit, "#888888")};
    section.blocks.push_back(phase);
  }

  const Whiteness& w = cc.whiteness;
  Chart acf = MakeChart(
      cc.channel + ": residual autocorrelation (Ljung-Box p = " + G(w.p_value, "{:.3g}") + ")",
      {"lag", "samples"}, {"rho", ""});
  std::vector<double> bound_hi, bound_lo;
  for (std::size_t k = 0; k < w.autocorrelation.size(); ++k) {
    acf.x.push_back(static_cast<double>(k));
    bound_hi.push_back(w.significance_bound);
    bound_lo.push_back(-w.significance_bound);
  }
  acf.series = {Line("rho", w.autocorrelation, "#1f77b4", true),
                Line("+1.96/sqrt(n)", bound_hi, "#aaaaaa"),
                Line("-1.96/sqrt(n)", bound_lo, "#aaaaaa")};
  section.blocks.push_back(acf);
  Chart xcf =
      MakeChart(cc.channel + ": cross-correlation of the residual with T_in (lag > 0: T_in leads)",
                {"lag", "samples"}, {"c", ""});
  std::vector<double> xb_hi, xb_lo;
  for (int lag : w.cross_lags) {
    xcf.x.push_back(lag);
    xb_hi.push_back(w.significance_bound);
    xb_lo.push_back(-w.significance_bound);
  }
  xcf.series = {Line("c", w.cross_correlation, "#8c564b", true),
                Line("+1.96/sqrt(n)", xb_hi, "#aaaaaa"), Line("-1.96/sqrt(n)", xb_lo, "#aaaaaa")};
  section.blocks.push_back(xcf);
}  // namespace

}  // namespace

Document BuildCompareDocument(const CompareReport& report) {
  Document doc;
  doc.title = "epsqc compare: where the model fails";
  std::string effects;
  for (const std::string& e : report.effects) effects += (effects.empty() ? "" : ", ") + e;
  std::string files;
  for (const TraceComparison& tc : report.traces) files += (files.empty() ? "" : ", ") + tc.source;
  doc.subtitle = "profile " + report.profile +
                 " (effects: " + (effects.empty() ? "none" : effects) +
                 "), nominal parameters; measured: " + files;

  Section summary{"Summary", {}};
  summary.blocks.push_back(Paragraph{
      "residual = measured - model on the measured samples. The noise of each channel is "
      "estimated from the measured data alone; rms / noise near 1 means the model explains the "
      "channel down to the noise. Units SI (T_tb N*m, theta_sw rad)."});
  Table pooled{"all traces", kDeviationHeader, {}};
  for (const auto& [c, d] : report.pooled) pooled.rows.push_back(DeviationRow(c, d, false));
  summary.blocks.push_back(pooled);
  doc.sections.push_back(summary);

  for (const TraceComparison& tc : report.traces) {
    Section s{tc.source + " (test " + tc.test + ")", {}};
    Table dev{"deviation", kDeviationHeader, {}};
    for (const ChannelComparison& cc : tc.channels) {
      dev.rows.push_back(DeviationRow(cc.channel + " [" + cc.unit + "]", cc.deviation, true));
    }
    s.blocks.push_back(dev);
    Table sig{"signatures",
              {"channel", "step at omega_pg=0 [noise]", "step z", "burst ratio omega_pg",
               "burst ratio v_r", "order peak", "peak amplitude", "peak / median", "Ljung-Box p",
               "max |xcorr T_in|", "chirp ratio", "delay [ms]"},
              {}};
    for (const ChannelComparison& cc : tc.channels) {
      sig.rows.push_back(
          {cc.channel, G(cc.vs_omega_pg.step_in_noise, "{:.3g}"),
           G(cc.vs_omega_pg.step_z, "{:.3g}"), G(cc.vs_omega_pg.burst_ratio, "{:.3g}"),
           G(cc.vs_v_r.burst_ratio, "{:.3g}"), std::to_string(cc.motor_orders.peak_order),
           G(cc.motor_orders.peak_amplitude, "{:.3g}"),
           G(cc.motor_orders.peak_prominence, "{:.3g}"), G(cc.whiteness.p_value, "{:.3g}"),
           G(cc.whiteness.max_abs_cross, "{:.3g}"),
           cc.chirp ? G(cc.chirp->mean_amplitude_ratio, "{:.4g}") : "-",
           cc.chirp ? G(cc.chirp->delay * 1e3, "{:.3g}") : "-"});
    }
    s.blocks.push_back(sig);
    Table windows{"largest-residual windows", {"channel", "from [s]", "to [s]", "rms"}, {}};
    for (const ChannelComparison& cc : tc.channels) {
      for (const ResidualWindow& w : cc.worst_windows) {
        windows.rows.push_back(
            {cc.channel, G(w.t_start, "{:.3f}"), G(w.t_end, "{:.3f}"), G(w.rms)});
      }
    }
    s.blocks.push_back(windows);
    for (const ChannelComparison& cc : tc.channels) AddChannelCharts(s, tc, cc);
    Chart loop =
        MakeChart("T_tb against theta_sw (area: measured " + G(tc.loop_measured.area, "{:.3g}") +
                      " J, model " + G(tc.loop_model.area, "{:.3g}") + " J)",
                  {"theta_sw", "rad"}, {"T_tb", "N*m"});
    loop.series = {Xy("measured", tc.loop_measured.x, tc.loop_measured.y, "#1f77b4"),
                   Xy("model", tc.loop_model.x, tc.loop_model.y, "#d62728")};
    loop.height = 360;
    s.blocks.push_back(loop);
    doc.sections.push_back(std::move(s));
  }
  return doc;
}

}  // namespace epsqc::report
