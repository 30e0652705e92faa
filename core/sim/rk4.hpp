#pragma once
/// The fixed-step integrator: classic RK4, the paper's method. Internal to core/sim.

#include "core/sim/run.hpp"

namespace epsqc::sim {

// The paper's method: classic RK4 (Boost.Odeint's runge_kutta4) at the fixed step
// run.options.step, T_in evaluated right-continuously at each stage time, output by cubic
// Hermite interpolation between steps. Integrates from rest at t = 0 to the last query time.
void RunRk4(RunContext& run);

}  // namespace epsqc::sim
