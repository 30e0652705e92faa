#pragma once
/// The auto integrator: error-controlled Dormand-Prince 5(4) and RODAS4 steps with stiffness
/// switching, segment by segment between the excitation's breakpoints. Internal to core/sim.

#include "core/sim/run.hpp"

namespace epsqc::sim {

// Integrates from rest at t = 0 to the last query time at the local tolerance
// run.options.tolerance with steps up to run.options.max_step; no step crosses a breakpoint of
// the excitation, so every discontinuity of T_in is a step boundary.
void RunAuto(RunContext& run);

}  // namespace epsqc::sim
