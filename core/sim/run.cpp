#include "core/sim/run.hpp"

#include <string>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc::sim {

void RunContext::CheckDeadline(double t) {
  if (options.cancel != nullptr && options.cancel->load(std::memory_order_relaxed)) {
    throw Cancelled("simulation stopped at t = " + FormatNumber(t, 6) + " s: cancelled");
  }
  if (options.deadline != std::chrono::steady_clock::time_point::max() &&
      std::chrono::steady_clock::now() >= options.deadline) {
    throw DeadlineExceeded("simulation stopped at t = " + FormatNumber(t, 6) +
                           " s: deadline reached");
  }
  if (options.work != nullptr && ChargeWork() > options.work->limit) {
    throw WorkBudgetExceeded("simulation stopped at t = " + FormatNumber(t, 6) +
                             " s: work budget of " + std::to_string(options.work->limit) +
                             " steps reached");
  }
}

long RunContext::ChargeWork() {
  if (options.work == nullptr) return 0;
  const long done = stats.steps + stats.rejected_steps +
                    (kRosenbrockStepWork - 1) * stats.jacobians;  // a RODAS4 step is a step too
  const long delta = done - charged_work;
  charged_work = done;
  return options.work->used.fetch_add(delta) + delta;
}

}  // namespace epsqc::sim
