#pragma once
/// One run's bookkeeping, what an integrator is given besides the right-hand side: the query
/// times and their output rows, the statistics, and the caller's limits (stop flag, deadline,
/// work budget). Internal to core/sim: Simulation owns one, the integrators fill it.

#include <cstddef>
#include <vector>

#include "core/sim/dynamics.hpp"
#include "core/sim/simulator.hpp"

namespace epsqc::sim {

struct RunContext {
  RunContext(Dynamics& run_dynamics, const SimulationOptions& run_options)
      : dynamics(run_dynamics), options(run_options) {}

  // Records the output row of query q at time t.
  void Record(std::size_t q, double t, const double* x) {
    dynamics.Channels(t, x, rows.data() + q * row_width);
  }

  // Throws Cancelled once the caller's stop flag is set, DeadlineExceeded once its wall-clock
  // budget is spent, WorkBudgetExceeded once its work budget is (after charging the steps done
  // since the last call).
  void CheckDeadline(double t);

  // Adds the work done since the last charge to options.work; returns its total (0 without one).
  long ChargeWork();

  Dynamics& dynamics;
  const SimulationOptions& options;
  std::vector<double> queries;  // increasing times to output; a run ends at the last
  std::vector<double> rows;     // queries.size() rows of row_width channels
  std::size_t row_width = 0;
  SimulationStats stats;
  long charged_work = 0;  // of this run's work, what ChargeWork has added to options.work
  long next_check = 0;    // auto: attempted steps at which CheckDeadline runs next
};

}  // namespace epsqc::sim
