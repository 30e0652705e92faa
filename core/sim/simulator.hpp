#pragma once
/// Simulation of a model under one excitation: integrators and sampled output.
///
/// Integrators:
///  - rk4: classic fixed-step Runge-Kutta (the paper's method; default h = 1e-4 s). It evaluates
///    T_in right-continuously at every stage, like the paper, and steps across pulse edges.
///  - auto (default): error-controlled and stiffness-switching, integrating segment by segment so
///    that every discontinuity of T_in is a step boundary. Steps are explicit Dormand-Prince 5(4)
///    (Boost.Odeint) while the stiffest effect state (the LuGre bristles, eigenvalue
///    ~ -1e5*|v| 1/s) keeps them stable, and L-stable Rosenbrock RODAS4 steps when it would not,
///    so it is stable at any sliding speed and cheap where the pinion creeps.
/// Either stops with NumericalError (time and state named) when a state becomes non-finite or
/// physically impossible, or the step size collapses: no output is ever produced from a
/// diverged run.

#include <atomic>
#include <chrono>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "core/model/excitation.hpp"
#include "core/model/model.hpp"
#include "core/trace/trace.hpp"

namespace epsqc {

enum class IntegratorKind { kRk4, kAuto };

/// "rk4" or "auto"; throws InputError(source "--integrator") otherwise.
IntegratorKind ParseIntegrator(const std::string& name);

/// A deterministic work budget shared by the runs of one piece of work (a candidate's fit in the
/// lab): every run adds the work it does, in integrator steps (accepted and rejected; a RODAS4
/// step, with its Jacobian and LU factorisation, counts kRosenbrockStepWork), and the run that
/// takes the total past `limit` stops with WorkBudgetExceeded. Unlike a wall-clock deadline,
/// where it stops does not depend on the machine's load: the same input gives the same answer.
struct WorkMeter {
  explicit WorkMeter(long limit_steps = std::numeric_limits<long>::max()) : limit(limit_steps) {}
  std::atomic<long> used{0};  ///< steps charged so far (all runs; checked every 64 steps)
  long limit;                 ///< steps after which a run stops
  /// Nothing more should start: the budget is used up (a run past it has stopped or will).
  bool spent() const { return used >= limit; }
};

/// Cost of one RODAS4 step (Jacobian, LU of the reduced system, six stages) in explicit
/// Dormand-Prince steps, for WorkMeter. Measured on the paper's model with friction (pulse and
/// chirp; rack mass, stiffness and worm friction varied): ~0.5 us an attempted step plus ~0.75
/// us a Jacobian, i.e. ~2.4 steps; rounded down.
inline constexpr long kRosenbrockStepWork = 2;

struct SimulationOptions {
  IntegratorKind integrator = IntegratorKind::kAuto;
  double step = 1e-4;  ///< rk4: fixed step [s]
  /// auto: local error tolerance, relative to each state's typical magnitude (1 rad for
  /// angles; RODAS4 steps use 30x this, as their error estimate is more pessimistic). The
  /// default keeps the paper's tests within 2e-7 rad and 3e-6 N*m of the references.
  double tolerance = 3e-9;
  double max_step = 5e-3;  ///< auto: largest step [s]
  /// Wall-clock time after which Run() stops with DeadlineExceeded (checked every 64 steps, so
  /// within ~50 us of it). A stiff or runaway model cannot hold a core past its caller's budget.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  /// Optional deterministic work budget (not owned; it must outlive the run).
  WorkMeter* work = nullptr;
  /// Optional stop flag (not owned; it must outlive the run): once another thread sets it, Run()
  /// stops with Cancelled at its next deadline check (every 64 steps).
  const std::atomic<bool>* cancel = nullptr;
};

struct SimulationStats {
  long steps = 0;            ///< accepted steps
  long rejected_steps = 0;   ///< auto: steps rejected by the error control
  long rhs_evaluations = 0;  ///< full right-hand-side evaluations
  long jacobians = 0;        ///< auto: Jacobian evaluations (= RODAS4 steps attempted)
};

/// Sample times k/rate for k = 0..floor(duration*rate) [s].
std::vector<double> SampleTimes(double duration, double sample_rate);

/// Channels of a simulation's output, in column order: t, T_in, T_tb, theta_sw, theta_pg, x_r,
/// theta_em, omega_sw, omega_pg, v_r, omega_em, alpha_sw, then the effects' outputs (z, F_f,
/// T_f for lugre_worm).
std::vector<std::string> OutputChannels(const Model& model);

/// One run: owns its state and workspace (a const Model can run in many threads at once).
/// Construction allocates everything; Run() does not touch the heap.
class Simulation {
 public:
  /// @param params  parameter values (size model.num_parameters()), e.g. model.nominal().
  /// @param sample_times  increasing times in [0, excitation.duration()] to output.
  Simulation(const Model& model, std::span<const double> params, const Excitation& excitation,
             const std::vector<double>& sample_times, const SimulationOptions& options);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  /// Integrates from rest at t = 0 to the last sample time. Throws NumericalError.
  void Run();
  /// Output at the sample times, sensor effects applied ("what a station would measure").
  Trace Output() const;
  const SimulationStats& stats() const;

 private:
  struct Impl;
  Impl* impl_;
};

/// Convenience: simulate the model (nominal parameters unless `params` is given) on the
/// excitation, sampled at `sample_rate` [Hz].
Trace Simulate(const Model& model, const Excitation& excitation, double sample_rate,
               const SimulationOptions& options = {}, std::span<const double> params = {},
               SimulationStats* stats = nullptr);

}  // namespace epsqc
