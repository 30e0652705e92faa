#include "core/ident/evaluation.hpp"

#include <algorithm>
#include <cmath>

namespace epsqc {

SimulationOptions LabSimulationOptions() {
  SimulationOptions o;
  o.integrator = IntegratorKind::kAuto;
  o.tolerance = 1e-8;
  return o;
}

SimulationOptions ScreeningSimulationOptions() {
  SimulationOptions o = LabSimulationOptions();
  o.tolerance = 1e-7;
  return o;
}

Evaluator::Evaluator(const Model& model, const Profile& profile,
                     const std::vector<Measurement>& runs, SimulationOptions options)
    : model_(model), runs_(&runs), options_(options) {
  for (const Measurement& m : runs) {
    excitations_.push_back(profile.Test(m.test, m.source).excitation);
    sample_times_.push_back(m.trace.channel("t"));
  }
}

std::vector<Trace> Evaluator::Simulate(std::span<const double> params, double horizon) const {
  std::vector<Trace> out;
  out.reserve(runs_->size());
  for (std::size_t r = 0; r < runs_->size(); ++r) {
    const std::vector<double>& t = sample_times_[r];
    if (horizon < 1.0 && !t.empty()) {
      const double end = horizon * t.back();
      const std::vector<double> prefix(t.begin(), std::upper_bound(t.begin(), t.end(), end));
      Simulation sim(model_, params, excitations_[r], prefix, options_);
      sim.Run();
      out.push_back(sim.Output());
      continue;
    }
    Simulation sim(model_, params, excitations_[r], t, options_);
    sim.Run();
    out.push_back(sim.Output());
  }
  return out;
}

namespace {

// |4th-order differences| of y, appended to `out`.
void AppendDifferences(std::span<const double> y, std::vector<double>& out) {
  for (std::size_t k = 0; k + 4 < y.size(); ++k) {
    out.push_back(std::abs(y[k] - 4 * y[k + 1] + 6 * y[k + 2] - 4 * y[k + 3] + y[k + 4]));
  }
}

double NoiseFromDifferences(std::vector<double>& d) {
  if (d.size() < 16) return 0.0;
  auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
  std::nth_element(d.begin(), mid, d.end());
  // median |N(0, 70 s^2)| = 0.67449 * sqrt(70) * s
  return *mid / (0.6744897501960817 * std::sqrt(70.0));
}

}  // namespace

double EstimateNoise(std::span<const double> y) {
  std::vector<double> d;
  AppendDifferences(y, d);
  return NoiseFromDifferences(d);
}

std::map<std::string, double> EstimateNoise(const std::vector<Measurement>& runs) {
  std::map<std::string, std::vector<double>> diffs;
  for (const Measurement& m : runs) {
    for (const std::string& c : ComparedChannels(m.trace)) {
      AppendDifferences(m.trace.channel(c), diffs[c]);
    }
  }
  std::map<std::string, double> out;
  for (auto& [c, d] : diffs) out[c] = NoiseFromDifferences(d);
  return out;
}

namespace {

struct Accumulator {
  std::size_t n = 0;
  double sum_r2 = 0, max_abs = 0, t_max = 0, sum_y = 0, sum_y2 = 0;
  void Add(double t, double y, double r) {
    ++n;
    sum_r2 += r * r;
    sum_y += y;
    sum_y2 += y * y;
    if (std::abs(r) > max_abs) {
      max_abs = std::abs(r);
      t_max = t;
    }
  }
  ChannelDeviation Finish(double noise) const {
    ChannelDeviation d;
    d.samples = n;
    if (n == 0) return d;
    d.rms = std::sqrt(sum_r2 / n);
    d.max_abs = max_abs;
    d.t_max = t_max;
    const double var_y = std::max(0.0, sum_y2 - sum_y * sum_y / n);  // ||y - mean||^2
    d.fit_percent = var_y > 0 ? 100.0 * (1.0 - std::sqrt(sum_r2 / var_y)) : 0.0;
    d.noise = noise;
    d.ratio = noise > 0 ? d.rms / noise : 0.0;
    return d;
  }
};

}  // namespace

Deviations ComputeDeviations(const std::vector<Measurement>& runs,
                             const std::vector<Trace>& model_outputs,
                             const std::map<std::string, double>& noise) {
  Deviations out;
  std::map<std::string, Accumulator> pooled;
  for (std::size_t r = 0; r < runs.size(); ++r) {
    const Trace& measured = runs[r].trace;
    const std::vector<double>& t = measured.channel("t");
    std::map<std::string, ChannelDeviation> per;
    for (const std::string& c : ComparedChannels(measured)) {
      const std::vector<double>& y = measured.channel(c);
      const std::vector<double>& ym = model_outputs[r].channel(c);
      Accumulator acc;
      for (std::size_t k = 0; k < y.size(); ++k) {
        acc.Add(t[k], y[k], y[k] - ym[k]);
        pooled[c].Add(t[k], y[k], y[k] - ym[k]);
      }
      const auto it = noise.find(c);
      per[c] = acc.Finish(it == noise.end() ? 0.0 : it->second);
    }
    out.per_run.push_back(std::move(per));
  }
  for (const auto& [c, acc] : pooled) {
    const auto it = noise.find(c);
    out.pooled[c] = acc.Finish(it == noise.end() ? 0.0 : it->second);
    out.pooled[c].t_max = 0;  // a time means nothing across runs
  }
  return out;
}

}  // namespace epsqc
