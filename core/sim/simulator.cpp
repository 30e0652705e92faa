#include "core/sim/simulator.hpp"

#include <algorithm>
#include <cmath>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/sim/adaptive.hpp"
#include "core/sim/dynamics.hpp"
#include "core/sim/rk4.hpp"
#include "core/sim/run.hpp"

namespace epsqc {

IntegratorKind ParseIntegrator(const std::string& name) {
  if (name == "rk4") return IntegratorKind::kRk4;
  if (name == "auto") return IntegratorKind::kAuto;
  throw InputError("", "--integrator", "unknown integrator '" + name + "' (known: rk4, auto)");
}

std::vector<double> SampleTimes(double duration, double sample_rate) {
  const long n = static_cast<long>(std::floor(duration * sample_rate + 1e-9));
  std::vector<double> t(n + 1);
  for (long k = 0; k <= n; ++k) t[k] = static_cast<double>(k) / sample_rate;
  return t;
}

std::vector<std::string> OutputChannels(const Model& model) {
  std::vector<std::string> names(sim::kBaseChannelNames,
                                 sim::kBaseChannelNames + sim::kNumBaseChannels);
  for (const auto& e : model.effects()) {
    for (const std::string& c : EffectOutputChannels(*e)) names.push_back(c);
  }
  return names;
}

// ---------------------------------------------------------------------------------------------
// A simulation: the right-hand side (dynamics.hpp), the query times and output rows the
// integrators (rk4.hpp, adaptive.hpp) fill (run.hpp), and the sensors applied on output.
struct Simulation::Impl {
  Impl(const Model& model, std::span<const double> params, const Excitation& excitation,
       const std::vector<double>& sample_times, const SimulationOptions& opts)
      : dynamics(model, params.empty() ? std::span<const double>(model.nominal()) : params,
                 excitation),
        options(opts),
        channel_names(OutputChannels(model)),
        run(dynamics, options) {
    if (!params.empty() && params.size() != model.num_parameters()) {
      throw std::invalid_argument("Simulation: parameter vector has the wrong size");
    }
    dynamics.set_state_scale(model.StateScales());
    const double duration = excitation.duration();
    for (double t : sample_times) {
      if (!(t >= 0) || t > duration * (1 + 1e-12) + 1e-12) {
        throw InputError("", "sample times",
                         "sample time " + FormatNumber(t, 6) +
                             " s is outside the test's duration [0, " + FormatNumber(duration, 6) +
                             "] s");
      }
    }
    grid = sample_times;
    // Sensor delays: a delayed channel is the model channel at t - tau, so those times are
    // queried too (exactly, from the integrator's continuous output, not interpolated).
    const auto& effects = model.effects();
    std::span<const double> values = params.empty() ? model.nominal() : params;
    for (std::size_t e = 0; e < effects.size(); ++e) {
      const SensorEffect* sensor_effect = effects[e]->sensor();
      if (sensor_effect == nullptr) continue;
      const std::string_view c = sensor_effect->sensed_channel();
      Sensor* sensor = nullptr;
      for (Sensor& s : sensors) {
        if (s.channel == c) sensor = &s;
      }
      if (sensor == nullptr) {
        sensors.push_back({std::string(c), 0.0, {}, {}});
        sensor = &sensors.back();
        const auto it = std::find(channel_names.begin(), channel_names.end(), c);
        if (it == channel_names.end()) {
          throw InputError("", "effect " + effects[e]->name(),
                           "channel '" + std::string(c) + "' is not an output of this model");
        }
        sensor->column = static_cast<int>(it - channel_names.begin());
      }
      sensor->delay += sensor_effect->SensorDelay(values.data() + model.param_offset(e));
      sensor->effects.push_back(e);
    }
    // Query times: the grid and the grid shifted by each sensor's delay, merged and sorted. A
    // sample grid is increasing (SampleTimes, a trace's checked time column), so each shifted
    // copy is too and one linear merge per sensor does it; a sort only for a grid that is not.
    // (A sort of every grid, once per simulation, was a tenth of a diagnosis's time.)
    std::vector<double> sorted_grid;
    const bool increasing = std::is_sorted(grid.begin(), grid.end());
    if (!increasing) {
      sorted_grid = grid;
      std::sort(sorted_grid.begin(), sorted_grid.end());
    }
    const std::vector<double>& base = increasing ? grid : sorted_grid;
    std::vector<double>& queries = run.queries;
    queries = base;
    for (const Sensor& s : sensors) {
      if (s.delay <= 0) continue;
      const auto middle = static_cast<std::ptrdiff_t>(queries.size());
      for (double t : base) {
        if (t - s.delay >= 0) queries.push_back(t - s.delay);
      }
      std::inplace_merge(queries.begin(), queries.begin() + middle, queries.end());
    }
    queries.erase(std::unique(queries.begin(), queries.end()), queries.end());
    run.row_width = channel_names.size();
    run.rows.assign(queries.size() * channel_names.size(), 0.0);
    params_copy.assign(values.begin(), values.end());
  }

  struct Sensor {
    std::string channel;
    double delay;
    std::vector<std::size_t> effects;
    int column = 0;
  };

  sim::Dynamics dynamics;
  SimulationOptions options;
  std::vector<std::string> channel_names;
  sim::RunContext run;  // the query times, their output rows, the statistics, the limits
  std::vector<double> grid, params_copy;
  std::vector<Sensor> sensors;
};

Simulation::Simulation(const Model& model, std::span<const double> params,
                       const Excitation& excitation, const std::vector<double>& sample_times,
                       const SimulationOptions& options)
    : impl_(new Impl(model, params, excitation, sample_times, options)) {}

Simulation::~Simulation() { delete impl_; }

void Simulation::Run() {
  if (impl_->options.integrator == IntegratorKind::kRk4) {
    sim::RunRk4(impl_->run);
  } else {
    sim::RunAuto(impl_->run);
  }
  impl_->run.ChargeWork();
  impl_->run.stats.rhs_evaluations = impl_->dynamics.rhs_evaluations();
}

const SimulationStats& Simulation::stats() const { return impl_->run.stats; }

Trace Simulation::Output() const {
  const Impl& m = *impl_;
  const std::vector<double>& queries = m.run.queries;
  const std::vector<double>& rows = m.run.rows;
  const std::size_t nc = m.channel_names.size();
  Trace trace;
  trace.channel_names = m.channel_names;
  trace.columns.assign(nc, std::vector<double>(m.grid.size()));
  // The row of query time t (every t asked for is one of the queries). Times asked for in
  // increasing order, as a sample grid's are, walk a cursor forward: O(n) for the whole trace
  // instead of a binary search per sample (which was a tenth of a diagnosis's time).
  struct QueryCursor {
    const std::vector<double>& queries;
    std::size_t at = 0;
    std::size_t operator()(double t) {
      if (at > 0 && queries[at - 1] >= t) {
        at = static_cast<std::size_t>(std::lower_bound(queries.begin(), queries.end(), t) -
                                      queries.begin());
      }
      while (at < queries.size() && queries[at] < t) ++at;
      return at;
    }
  };
  QueryCursor grid_row{queries};
  for (std::size_t k = 0; k < m.grid.size(); ++k) {
    const std::size_t qi = grid_row(m.grid[k]);
    for (std::size_t c = 0; c < nc; ++c) trace.columns[c][k] = rows[qi * nc + c];
  }
  // Sensors: the channel at t - delay (0 before the delay), then gains in profile order.
  const Model& model = m.dynamics.model();
  for (const Impl::Sensor& s : m.sensors) {
    std::vector<double>& column = trace.columns[s.column];
    QueryCursor delayed_row{queries};
    for (std::size_t k = 0; k < m.grid.size(); ++k) {
      double value = 0.0;
      const double tq = m.grid[k] - s.delay;
      if (tq >= 0) value = rows[delayed_row(tq) * nc + s.column];
      for (std::size_t e : s.effects) {
        value = model.effects()[e]->sensor()->SensorMeasure(
            value, m.params_copy.data() + model.param_offset(e));
      }
      column[k] = value;
    }
  }
  return trace;
}

Trace Simulate(const Model& model, const Excitation& excitation, double sample_rate,
               const SimulationOptions& options, std::span<const double> params,
               SimulationStats* stats) {
  Simulation sim(model, params, excitation, SampleTimes(excitation.duration(), sample_rate),
                 options);
  sim.Run();
  if (stats != nullptr) *stats = sim.stats();
  return sim.Output();
}

}  // namespace epsqc
