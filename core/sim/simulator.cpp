#include "core/sim/simulator.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <boost/numeric/odeint.hpp>
#include <boost/numeric/odeint/external/eigen/eigen.hpp>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc {
namespace {

// Fixed-capacity types: the integrators' workspaces never touch the heap.
using State = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxStates, 1>;
using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxStates, kMaxStates>;

// Base output channels (effects' outputs follow).
enum BaseChannel : int {
  kChT,
  kChTin,
  kChTtb,
  kChThetaSw,
  kChThetaPg,
  kChXr,
  kChThetaEm,
  kChOmegaSw,
  kChOmegaPg,
  kChVr,
  kChOmegaEm,
  kChAlphaSw,
  kNumBaseChannels
};
constexpr const char* kBaseChannelNames[kNumBaseChannels] = {
    "t",        "T_in",     "T_tb",     "theta_sw", "theta_pg", "x_r",
    "theta_em", "omega_sw", "omega_pg", "v_r",      "omega_em", "alpha_sw"};

}  // namespace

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
  std::vector<std::string> names(kBaseChannelNames, kBaseChannelNames + kNumBaseChannels);
  for (const auto& e : model.effects()) {
    for (const std::string& c : e->output_channels()) names.push_back(c);
  }
  return names;
}

// ---------------------------------------------------------------------------------------------
// Dynamics: the right-hand side x' = f(t, x) of docs/model.md §2, paper eq. 5-6 with all effects,
// for one run.
class Dynamics {
 public:
  Dynamics(const Model& model, std::span<const double> params, const Excitation& excitation)
      : model_(model),
        params_(params.begin(), params.end()),
        base_(MakeBaseParams(params_)),
        excitation_(excitation),
        n_(model.num_states()) {
    unsigned mechanical = 0;
    for (std::size_t e = 0; e < model.effects().size(); ++e) {
      const Effect& effect = *model.effects()[e];
      scratch_.push_back(effect.MakeScratch(model));
      output_count_.push_back(static_cast<int>(effect.output_channels().size()));
      mechanical |= effect.mechanical_dependencies();
      effects_read_input_ |= effect.reads_input();
      // Role lists, so the hot loop calls only the effects that take part in each stage, with
      // everything it passes them resolved once.
      const Term term{&effect, params_.data() + model.param_offset(e), model.state_offset(e),
                      scratch_.back().get()};
      if (effect.modifies_worm_friction()) modifier_terms_.push_back(term);
      if (effect.adds_forces()) force_terms_.push_back(term);
      if (!effect.states().empty()) stateful_effects_.push_back(e);
    }
    // States the effects' terms depend on: their mechanical dependencies and their own states.
    for (int j = 0; j < kNumMechanicalStates; ++j) {
      if (mechanical & (1u << j)) effect_columns_.push_back(j);
    }
    for (int j = kNumMechanicalStates; j < n_; ++j) effect_columns_.push_back(j);
    // Jacobian of the nominal (linear) part: accelerations = M^-1 (-D q' - K q).
    base_jacobian_ = Matrix::Zero(n_, n_);
    for (int k = 0; k < 4; ++k) base_jacobian_(k, 4 + k) = 1.0;
    const BaseParams& b = base_;
    const double kr_r = b.k_r / b.r, kr_r2 = b.k_r / (b.r * b.r);
    base_jacobian_(kOmegaSw, kThetaSw) = -b.k_tb / b.J_sw;
    base_jacobian_(kOmegaSw, kThetaPg) = b.k_tb / b.J_sw;
    base_jacobian_(kOmegaSw, kOmegaSw) = -b.h_sw / b.J_sw;
    base_jacobian_(kOmegaPg, kThetaSw) = b.k_tb / b.J_pg;
    base_jacobian_(kOmegaPg, kThetaPg) = -(b.k_tb + b.k_r) / b.J_pg;
    base_jacobian_(kOmegaPg, kXr) = kr_r / b.J_pg;
    base_jacobian_(kOmegaPg, kOmegaPg) = -b.h_pg / b.J_pg;
    base_jacobian_(kVr, kThetaPg) = kr_r / b.m_r;
    base_jacobian_(kVr, kXr) = -kr_r2 / b.m_r;
    base_jacobian_(kVr, kVr) = -b.h_r / b.m_r;
    base_jacobian_(kOmegaEm, kOmegaEm) = -b.h_em / b.J_em;
  }

  int size() const { return n_; }
  const Model& model() const { return model_; }
  const Excitation& excitation() const { return excitation_; }

  Kinematics MakeKinematics(double t, double T_in, const double* x) const {
    Kinematics k{t,      T_in,        x[kThetaSw], x[kThetaPg],
                 x[kXr], x[kThetaEm], x[kOmegaSw], x[kOmegaPg],
                 x[kVr], x[kOmegaEm], 1.0,         &base_,
                 x};
    for (const Term& m : modifier_terms_) {
      k.worm_friction_factor *= m.effect->WormFrictionFactor(k, m.params);
    }
    return k;
  }

  // Generalized forces of all effects, and effect-state derivatives into xdot.
  GeneralizedForce EffectForces(const Kinematics& k, const double* x, double* xdot) const {
    GeneralizedForce f;
    for (const Term& a : force_terms_) {
      a.effect->AddForces(k, a.params, x + a.state_offset, xdot + a.state_offset, f, a.scratch);
    }
    return f;
  }

  // T_in(t) on a segment, remembering the last value: RK4 evaluates each stage time twice and
  // the chirp's sin() is a third of a right-hand side.
  double Torque(double t, std::size_t segment) {
    if (t != cached_t_ || segment != cached_segment_) {
      cached_t_ = t;
      cached_segment_ = segment;
      cached_T_in_ = excitation_.Torque(t, segment);
    }
    return cached_T_in_;
  }

  // x' = f(t, x) with T_in from excitation segment `segment`.
  void Derivatives(double t, std::size_t segment, const double* x, double* xdot) {
    ++rhs_evaluations_;
    const Kinematics k = MakeKinematics(t, Torque(t, segment), x);
    const GeneralizedForce f = EffectForces(k, x, xdot);
    const BaseParams& b = base_;
    const double T_tb = b.k_tb * (x[kThetaSw] - x[kThetaPg]);  // torsion bar torque [N*m]
    const double delta = x[kThetaPg] - x[kXr] * b.inv_r;       // pinion-rack deflection [rad]
    // Q of eq. 6 on the isolated bench: T_dr = 0, F = 0, T_em = T_in.
    const double tau_sw = -b.h_sw * x[kOmegaSw] - T_tb + f.tau_sw;
    const double tau_pg = b.i * k.T_in - b.h_pg * x[kOmegaPg] + T_tb - b.k_r * delta + f.tau_pg;
    const double f_r = -b.h_r * x[kVr] + b.k_r * b.inv_r * delta + f.f_r;
    const double tau_em = -b.h_em * x[kOmegaEm] + f.tau_em;
    xdot[kThetaSw] = x[kOmegaSw];
    xdot[kThetaPg] = x[kOmegaPg];
    xdot[kXr] = x[kVr];
    xdot[kThetaEm] = x[kOmegaEm];
    xdot[kOmegaSw] = tau_sw * b.inv_J_sw;
    xdot[kOmegaPg] = tau_pg * b.inv_J_pg;
    xdot[kVr] = f_r * b.inv_m_r;
    xdot[kOmegaEm] = tau_em * b.inv_J_em;
  }

  // J = df/dx: the constant nominal part plus a forward difference of the effects' terms along
  // the states they depend on (the effects are cheap, and the expression effect has no
  // analytic derivative).
  // J is n x n, column-major.
  void Jacobian(double t, std::size_t segment, const double* x, double* J) {
    Eigen::Map<Eigen::MatrixXd> jac(J, n_, n_);
    jac = base_jacobian_;
    if (model_.effects().empty()) return;
    const double T_in = Torque(t, segment);
    State xp = State::Map(x, n_);
    State g0(n_), g1(n_);
    EffectTerms(t, T_in, xp, g0);
    for (int j : effect_columns_) {
      const double dx = 1e-7 * (std::abs(x[j]) + state_scale_[j]);
      xp[j] = x[j] + dx;
      EffectTerms(t, T_in, xp, g1);
      xp[j] = x[j];
      jac.col(j) += (g1 - g0) / dx;
    }
  }

  // df/dt at frozen x. T_in enters the nominal model only as i*T_in on the pinion, so
  // df/dt = e_omega_pg * i/J_pg * dT_in/dt exactly, unless an effect reads T_in or t itself;
  // then a central difference within the segment.
  void TimeDerivative(double t, std::size_t segment, const double* x, double* dfdt) {
    if (!effects_read_input_) {
      std::fill(dfdt, dfdt + n_, 0.0);
      dfdt[kOmegaPg] = base_.i / base_.J_pg * excitation_.TorqueRate(t, segment);
      return;
    }
    const double dt = 1e-6 * std::max(1.0, std::abs(t));
    State f1(n_), f2(n_);
    Derivatives(t + dt, segment, x, f1.data());
    Derivatives(t - dt, segment, x, f2.data());
    for (int j = 0; j < n_; ++j) dfdt[j] = (f1[j] - f2[j]) / (2 * dt);
  }

  void set_state_scale(const std::vector<double>& s) {
    state_scale_ = State::Map(s.data(), static_cast<Eigen::Index>(s.size()));
  }

  // Output channels at t (right-continuous T_in).
  void Channels(double t, const double* x, double* row) {
    const std::size_t segment = excitation_.SegmentAt(t);
    State xdot(n_);
    Derivatives(t, segment, x, xdot.data());
    const double T_in = Torque(t, segment);
    row[kChT] = t;
    row[kChTin] = T_in;
    row[kChTtb] = base_.k_tb * (x[kThetaSw] - x[kThetaPg]);
    row[kChThetaSw] = x[kThetaSw];
    row[kChThetaPg] = x[kThetaPg];
    row[kChXr] = x[kXr];
    row[kChThetaEm] = x[kThetaEm];
    row[kChOmegaSw] = x[kOmegaSw];
    row[kChOmegaPg] = x[kOmegaPg];
    row[kChVr] = x[kVr];
    row[kChOmegaEm] = x[kOmegaEm];
    row[kChAlphaSw] = xdot[kOmegaSw];
    const Kinematics k = MakeKinematics(t, T_in, x);
    int c = kNumBaseChannels;
    const auto& effects = model_.effects();
    for (std::size_t e = 0; e < effects.size(); ++e) {
      effects[e]->Outputs(k, EffectParams(e), x + model_.state_offset(e), row + c,
                          scratch_[e].get());
      c += output_count_[e];
    }
  }

  // Throws NumericalError if a state is not finite.
  void CheckFinite(double t, const double* x, double fixed_step) const {
    for (int j = 0; j < n_; ++j) {
      if (!std::isfinite(x[j])) {
        throw NumericalError(t, model_.StateName(j),
                             "simulation diverged at t = " + FormatNumber(t, 6) + " s: state " +
                                 model_.StateName(j) + " is not finite" + Advice(fixed_step));
      }
    }
  }

  // After each accepted step: throws NumericalError if a state is non-finite or physically
  // impossible, or (fixed step h > 0) if the step is past RK4's stability limit on a stiff
  // effect state. Classic RK4 is stable on a real eigenvalue -rate only while
  // h * rate <= 2.785 (docs/model.md §4: the LuGre bristles at sliding speeds above ~0.28 m/s for
  // h = 1e-4 s); past it the numerical solution is an artefact even if it stays bounded.
  // Returns the stiffest effect rate at (t, x) [1/s] (Effect::StiffRate; the nominal model's
  // own modes are below ~250 rad/s) if `want_rate` or `fixed_step` > 0, else 0.
  double CheckStep(double t, std::size_t segment, const double* x, double fixed_step,
                   bool want_rate) {
    CheckFinite(t, x, fixed_step);
    const auto& effects = model_.effects();
    if (stateful_effects_.empty()) return 0.0;
    const Kinematics k = MakeKinematics(t, Torque(t, segment), x);
    double max_rate = 0.0;
    for (std::size_t e : stateful_effects_) {
      const double* xe = x + model_.state_offset(e);
      // Names are built only on failure: this runs every step and must not allocate.
      auto state_name = [&] { return model_.StateName(model_.state_offset(e)); };
      std::string problem;
      if (!effects[e]->CheckState(k, EffectParams(e), xe, &problem)) {
        const std::string state = state_name();
        throw NumericalError(t, state,
                             "simulation diverged at t = " + FormatNumber(t, 6) + " s: state " +
                                 state + ": " + problem + Advice(fixed_step));
      }
      if (!want_rate && fixed_step <= 0) continue;
      const double rate = effects[e]->StiffRate(k, EffectParams(e), xe);
      max_rate = std::max(max_rate, rate);
      if (fixed_step > 0) {
        constexpr double kRk4RealStabilityLimit = 2.785;
        if (fixed_step * rate > kRk4RealStabilityLimit) {
          const std::string state = state_name();
          throw NumericalError(
              t, state,
              "simulation diverged at t = " + FormatNumber(t, 6) + " s: rk4 with step " +
                  FormatNumber(fixed_step, 6) + " s is unstable on state " + state +
                  " (decay rate " + FormatNumber(rate, 6) +
                  " 1/s, h*rate = " + FormatNumber(fixed_step * rate, 6) + " > " +
                  FormatNumber(kRk4RealStabilityLimit, 6) + ")" + Advice(fixed_step));
        }
      }
    }
    return max_rate;
  }

  long rhs_evaluations() const { return rhs_evaluations_; }

 private:
  static std::string Advice(double fixed_step) {
    if (fixed_step > 0) {
      return " (fixed-step rk4 is unstable on the stiff LuGre bristle dynamics at high sliding "
             "speed: use --integrator auto, or a smaller --step)";
    }
    return "";
  }

  const double* EffectParams(std::size_t e) const {
    return params_.data() + model_.param_offset(e);
  }

  // The effects' part of f: their forces divided by the inertias, and their state derivatives.
  void EffectTerms(double t, double T_in, const State& x, State& g) {
    g.setZero();
    const Kinematics k = MakeKinematics(t, T_in, x.data());
    const GeneralizedForce f = EffectForces(k, x.data(), g.data());
    g[kOmegaSw] = f.tau_sw / base_.J_sw;
    g[kOmegaPg] = f.tau_pg / base_.J_pg;
    g[kVr] = f.f_r / base_.m_r;
    g[kOmegaEm] = f.tau_em / base_.J_em;
  }

  const Model& model_;
  std::vector<double> params_;
  BaseParams base_;
  const Excitation& excitation_;
  int n_;
  std::vector<std::unique_ptr<EffectScratch>> scratch_;
  std::vector<int> output_count_;
  std::vector<int> effect_columns_;  // states the effects' terms depend on
  struct Term {
    const Effect* effect;
    const double* params;  // its slice of params_
    int state_offset;
    EffectScratch* scratch;
  };
  std::vector<Term> modifier_terms_, force_terms_;
  std::vector<std::size_t> stateful_effects_;
  bool effects_read_input_ = false;
  double cached_t_ = std::numeric_limits<double>::quiet_NaN(), cached_T_in_ = 0.0;
  std::size_t cached_segment_ = 0;
  Matrix base_jacobian_;
  State state_scale_;
  long rhs_evaluations_ = 0;
};

// Calls f(std::integral_constant<int, N>) with N = n for the common state counts, so the
// integrator kernels run on fixed-size Eigen types (the 9-state nominal model: unrolled 5x5 LU),
// and N = Eigen::Dynamic (fixed capacity kMaxStates) otherwise.
template <class F>
void WithStateCount(int n, F&& f) {
#ifdef EPSQC_SANITIZE_BUILD
  // The sanitizer build instantiates the nominal 9-state kernel and the dynamic one only: the
  // 8-, 10- and 11-state kernels are the same template code, and five instantiations under
  // ASan+UBSan are the longest compile of the whole suite.
  if (n == 9) return f(std::integral_constant<int, 9>{});
  return f(std::integral_constant<int, Eigen::Dynamic>{});
#else
  switch (n) {
    case 8:
      return f(std::integral_constant<int, 8>{});
    case 9:
      return f(std::integral_constant<int, 9>{});
    case 10:
      return f(std::integral_constant<int, 10>{});
    case 11:
      return f(std::integral_constant<int, 11>{});
    default:
      return f(std::integral_constant<int, Eigen::Dynamic>{});
  }
#endif
}

// ---------------------------------------------------------------------------------------------
struct Simulation::Impl {
  Impl(const Model& model, std::span<const double> params, const Excitation& excitation,
       const std::vector<double>& sample_times, const SimulationOptions& opts)
      : dynamics(model, params.empty() ? std::span<const double>(model.nominal()) : params,
                 excitation),
        options(opts),
        channel_names(OutputChannels(model)) {
    if (!params.empty() && params.size() != model.num_parameters()) {
      throw std::invalid_argument("Simulation: parameter vector has the wrong size");
    }
    state_scales = model.StateScales();
    dynamics.set_state_scale(state_scales);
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
      const std::string_view c = effects[e]->sensed_channel();
      if (c.empty()) continue;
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
      sensor->delay += effects[e]->SensorDelay(values.data() + model.param_offset(e));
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
    rows.assign(queries.size() * channel_names.size(), 0.0);
    params_copy.assign(values.begin(), values.end());
  }

  struct Sensor {
    std::string channel;
    double delay;
    std::vector<std::size_t> effects;
    int column = 0;
  };

  // Throws Cancelled once the caller's stop flag is set, DeadlineExceeded once its wall-clock
  // budget is spent, WorkBudgetExceeded once its work budget is (after charging the steps done
  // since the last call).
  void CheckDeadline(double t) {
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

  // Adds the work done since the last charge to options.work; returns its total (0 without one).
  long ChargeWork() {
    if (options.work == nullptr) return 0;
    const long done = stats.steps + stats.rejected_steps +
                      (kRosenbrockStepWork - 1) * stats.jacobians;  // a RODAS4 step is a step too
    const long delta = done - charged_work;
    charged_work = done;
    return options.work->used.fetch_add(delta) + delta;
  }
  long charged_work = 0;  // of this run's work, what ChargeWork has added to options.work
  long next_check = 0;    // auto: attempted steps at which CheckDeadline runs next

  // Records the output row of query q at time t.
  void Record(std::size_t q, double t, const double* x) {
    dynamics.Channels(t, x, rows.data() + q * channel_names.size());
  }

  void RunRk4();
  void RunAuto();
  template <int N>
  void RunAutoSized();
  template <int N>
  void RunRk4Sized();

  Dynamics dynamics;
  SimulationOptions options;
  std::vector<std::string> channel_names;
  std::vector<double> grid, queries, rows, params_copy, state_scales;
  std::vector<Sensor> sensors;
  SimulationStats stats;
};

// The paper's method: classic RK4 (Boost.Odeint's runge_kutta4) at a fixed step, T_in evaluated
// right-continuously at each stage time, output by cubic Hermite interpolation between steps.
void Simulation::Impl::RunRk4() {
  WithStateCount(dynamics.size(), [this](auto size) { RunRk4Sized<decltype(size)::value>(); });
}

template <int N>
void Simulation::Impl::RunRk4Sized() {
  namespace odeint = boost::numeric::odeint;
  using Vec = Eigen::Matrix<double, N, 1, 0, N == Eigen::Dynamic ? kMaxStates : N, 1>;
  using Stepper = odeint::runge_kutta4<Vec, double, Vec, double, odeint::vector_space_algebra>;
  Dynamics& dyn = dynamics;
  const Excitation& exc = dyn.excitation();
  const int n = dyn.size();
  const double h = options.step;
  if (!(h > 0) || !std::isfinite(h)) {
    throw InputError("", "--step",
                     "must be a positive number of seconds, got " + FormatNumber(h, 6));
  }
  const double t_end = queries.empty() ? 0.0 : queries.back();
  auto system = [&](const Vec& x, Vec& dxdt, double t) {
    dyn.Derivatives(t, exc.SegmentAt(t), x.data(), dxdt.data());
  };
  Stepper stepper;
  Vec x = Vec::Zero(n), x1(n), f0(n), f1(n), xq(n);
  system(x, f0, 0.0);
  std::size_t q = 0;
  while (q < queries.size() && queries[q] <= 0.0) Record(q++, 0.0, x.data());
  const long steps = static_cast<long>(std::ceil(t_end / h - 1e-9));
  for (long k = 0; k < steps; ++k) {
    if (k % 64 == 0) CheckDeadline(k * h);
    const double t0 = k * h;  // times from the step count: no drift
    const double t1 = std::min((k + 1) * h, t_end);
    const double hk = t1 - t0;
    stepper.do_step(system, x, f0, t0, x1, hk);
    // The effect checks (physical range, stability limit) run every 8 steps: the rate varies
    // smoothly over 0.8 ms and costs an exp(). A blow-up in between is caught at the next
    // check, or by the finite check that runs every step.
    if (k % 8 == 0) {
      dyn.CheckStep(t1, exc.SegmentAt(t1), x1.data(), h, false);
    } else {
      dyn.CheckFinite(t1, x1.data(), h);
    }
    system(x1, f1, t1);  // also the first stage of the next step
    while (q < queries.size() && queries[q] <= t1 + 1e-12 * t1) {
      const double s = (queries[q] - t0) / hk;
      if (s >= 1.0 - 1e-12) {
        Record(q, queries[q], x1.data());
      } else {
        // Cubic Hermite from the states and slopes at both ends.
        const double s2 = s * s, s3 = s2 * s;
        xq = (2 * s3 - 3 * s2 + 1) * x + ((s3 - 2 * s2 + s) * hk) * f0 + (-2 * s3 + 3 * s2) * x1 +
             ((s3 - s2) * hk) * f1;
        Record(q, queries[q], xq.data());
      }
      ++q;
    }
    x = x1;
    f0 = f1;
    ++stats.steps;
  }
}

void Simulation::Impl::RunAuto() {
  WithStateCount(dynamics.size(), [this](auto size) { RunAutoSized<decltype(size)::value>(); });
}

// The auto integrator: Dormand-Prince 5(4) and RODAS4 steps with stiffness switching (below).
// RODAS4 (Hairer & Wanner, Solving ODEs II, §IV.7) is in the form and with the coefficients of
// Boost.Odeint's rosenbrock4 (boost/numeric/odeint/stepper/rosenbrock4.hpp), except d4: odeint
// has +0.0362, Hairer's RODAS -0.0362; with odeint's sign, non-autonomous problems (the chirp)
// lose an order and needed 14x more steps here. Written on Eigen fixed-size types instead of
// calling odeint's uBLAS version, so that the stepping loop does no heap allocation, uses
// Eigen's LU, and can exploit q' = v (the reduced system below).
template <int N>
void Simulation::Impl::RunAutoSized() {
  constexpr int kCap = N == Eigen::Dynamic ? kMaxStates : N;
  constexpr int M = N == Eigen::Dynamic ? Eigen::Dynamic : N - 4;
  constexpr int kCapM = N == Eigen::Dynamic ? kMaxStates : N - 4;
  using Vec = Eigen::Matrix<double, N, 1, 0, kCap, 1>;
  using VecM = Eigen::Matrix<double, M, 1, 0, kCapM, 1>;
  using MatN = Eigen::Matrix<double, N, N, 0, kCap, kCap>;
  using MatM = Eigen::Matrix<double, M, M, 0, kCapM, kCapM>;
  // Coefficients (odeint default_rosenbrock_coefficients).
  constexpr double gamma = 0.25, d1 = 0.25, d2 = -0.1043, d3 = 0.1035, d4 = -0.3620000000000023e-01,
                   c2 = 0.386, c3 = 0.21, c4 = 0.63;
  constexpr double c21 = -0.5668800000000000e+01, a21 = 0.1544000000000000e+01,
                   c31 = -0.2430093356833875e+01, c32 = -0.2063599157091915e+00,
                   a31 = 0.9466785280815826e+00, a32 = 0.2557011698983284e+00,
                   c41 = -0.1073529058151375e+00, c42 = -0.9594562251023355e+01,
                   c43 = -0.2047028614809616e+02, a41 = 0.3314825187068521e+01,
                   a42 = 0.2896124015972201e+01, a43 = 0.9986419139977817e+00,
                   c51 = 0.7496443313967647e+01, c52 = -0.1024680431464352e+02,
                   c53 = -0.3399990352819905e+02, c54 = 0.1170890893206160e+02,
                   a51 = 0.1221224509226641e+01, a52 = 0.6019134481288629e+01,
                   a53 = 0.1253708332932087e+02, a54 = -0.6878860361058950e+00,
                   c61 = 0.8083246795921522e+01, c62 = -0.7981132988064893e+01,
                   c63 = -0.3152159432874371e+02, c64 = 0.1631930543123136e+02,
                   c65 = -0.6058818238834054e+01;
  constexpr double d21 = 0.1012623508344586e+02, d22 = -0.7487995877610167e+01,
                   d23 = -0.3480091861555747e+02, d24 = -0.7992771707568823e+01,
                   d25 = 0.1025137723295662e+01, d31 = -0.6762803392801253e+00,
                   d32 = 0.6087714651680015e+01, d33 = 0.1643084320892478e+02,
                   d34 = 0.2476722511418386e+02, d35 = -0.6594389125716872e+01;

  Dynamics& dyn = dynamics;
  const Excitation& exc = dyn.excitation();
  const int n = dyn.size();
  const double tol = options.tolerance;
  if (!(tol > 0) || !(tol < 1)) {
    throw InputError("", "--tolerance", "must be in (0, 1), got " + FormatNumber(tol, 6));
  }
  // `tol` is the explicit method's local tolerance. RODAS4's error estimate is of order 3 and
  // its global error at a given local tolerance is ~30x smaller on the paper's tests, so it
  // runs at 30 tol for the same accuracy (calibrated on tests/core/sim/reference_test.cpp).
  const Vec atol_explicit = tol * Vec::Map(state_scales.data(), n);
  const Vec atol_rosenbrock = 30.0 * atol_explicit;
  const double t_end = queries.empty() ? 0.0 : queries.back();

  Vec x = Vec::Zero(n), x_new(n), f0(n), f_new(n), dfdt(n), fs(n), xs(n), err(n);
  Vec g1(n), g2(n), g3(n), g4(n), g5(n), cont3(n), cont4(n), xq(n), rhs(n);
  MatN J(n, n);
  // The stage equations (I/(gamma h) - J) u = r have the rows q' = v exactly (J_qq = 0,
  // J_qv = I): u_q = (r_q + u_v)/sigma with sigma = 1/(gamma h). Eliminating u_q leaves the
  // (n-4) x (n-4) system S u_R = r_R + J_Rq r_q / sigma over R = (velocities, effect states),
  // S = sigma I - J_RR - J_Rq P / sigma (P picks the velocities out of R).
  const int m = n - 4;
  MatM S(m, m);
  Eigen::PartialPivLU<MatM> lu(m);
  VecM u_R(m), r_R(m);
  double sigma = 0.0;
  // Blocks of compile-time size where N is fixed.
  auto rest = [&](auto& v) -> decltype(auto) {
    if constexpr (N == Eigen::Dynamic) {
      return v.tail(m);
    } else {
      return v.template tail<M>();
    }
  };
  auto J_Rq = [&]() -> decltype(auto) {
    if constexpr (N == Eigen::Dynamic) {
      return J.bottomLeftCorner(m, 4);
    } else {
      return J.template bottomLeftCorner<M, 4>();
    }
  };
  auto J_RR = [&]() -> decltype(auto) {
    if constexpr (N == Eigen::Dynamic) {
      return J.bottomRightCorner(m, m);
    } else {
      return J.template bottomRightCorner<M, M>();
    }
  };
  auto solve = [&](const Vec& r, Vec& u) {
    r_R = rest(r) + (1.0 / sigma) * (J_Rq() * r.template head<4>());
    u_R = lu.solve(r_R);
    rest(u) = u_R;
    u.template head<4>() = (r.template head<4>() + u_R.template head<4>()) / sigma;
  };

  // The explicit partner: Dormand-Prince 5(4) from Boost.Odeint, first-same-as-last, with its
  // continuous output.
  namespace odeint = boost::numeric::odeint;
  using Dopri5 = odeint::runge_kutta_dopri5<Vec, double, Vec, double, odeint::vector_space_algebra>;
  Dopri5 dopri5;
  std::size_t segment = 0;
  auto system = [&](const Vec& xi, Vec& dxdt, double ti) {
    dyn.Derivatives(ti, segment, xi.data(), dxdt.data());
  };

  // Stiffness switching, in the manner of LSODA: explicit steps while the stiffest effect
  // state (LuGre: rate |v|/g ~ 1e5 |v| 1/s) leaves the step inside Dormand-Prince's stability
  // region (~3.3 on the negative real axis), RODAS4 steps when it would not; the hysteresis
  // between 1 and 2.5 avoids thrashing. On the paper's chirp the pinion mostly creeps
  // (|v| < 1 cm/s) and ~85% of the steps are explicit, each ~4x cheaper than a RODAS4 step
  // (no Jacobian, LU or solves); on the pulse the bristles are stiff for 0.5 s and RODAS4 takes
  // steps several times longer than an explicit method could.
  constexpr double kToRosenbrock = 2.5, kToExplicit = 1.0;
  bool rosenbrock = false;

  std::size_t q = 0;
  while (q < queries.size() && queries[q] <= 0.0) Record(q++, 0.0, x.data());

  // Segment boundaries: 0, the breakpoints inside (0, t_end), t_end.
  const std::vector<double>& bp = exc.breakpoints();
  std::size_t next_bp = 0;
  while (next_bp < bp.size() && bp[next_bp] <= 0.0) ++next_bp;

  double t = 0.0;
  double h = std::min(1e-5, options.max_step);
  double h_accepted = 0.0, err_accepted = 1.0;  // previous accepted step, for the controller
  double rate = 0.0;
  while (t < t_end) {
    const double seg_end = (next_bp < bp.size() && bp[next_bp] < t_end) ? bp[next_bp] : t_end;
    segment = exc.SegmentAt(0.5 * (t + seg_end));
    bool f0_valid = false;    // f(t, x) on this segment
    bool rate_valid = false;  // stiffest effect rate at (t, x)
    while (t < seg_end) {
      if (stats.steps + stats.rejected_steps >= next_check) {  // every 64 attempted steps
        CheckDeadline(t);
        next_check = stats.steps + stats.rejected_steps + 64;
      }
      const double span = seg_end - t;
      h = std::min(h, options.max_step);
      // Land exactly on the segment end rather than leave a sliver.
      if (h >= span * (1 - 1e-12) || span - h < 0.1 * h) h = span;
      if (!f0_valid) dyn.Derivatives(t, segment, x.data(), f0.data());
      if (!rate_valid) rate = dyn.CheckStep(t, segment, x.data(), 0.0, true);
      if (!rosenbrock && rate * h > kToRosenbrock) rosenbrock = true;
      if (rosenbrock && rate * h < kToExplicit) rosenbrock = false;
      if (rosenbrock) {
        dyn.Jacobian(t, segment, x.data(), J.data());
        dyn.TimeDerivative(t, segment, x.data(), dfdt.data());
        ++stats.jacobians;
      }
      bool rejected = false;
      for (;;) {
        const bool last = (h == span);  // re-evaluated: a rejected step is no longer the last
        if (rosenbrock) {
          // Stages g_k = (I/(gamma h) - J)^-1 (...), by the reduced system above.
          sigma = 1.0 / (gamma * h);
          S = -J_RR();
          S.diagonal().array() += sigma;
          S.template leftCols<4>() -= (1.0 / sigma) * J_Rq();
          lu.compute(S);
          rhs = f0 + (h * d1) * dfdt;
          solve(rhs, g1);
          xs = x + a21 * g1;
          dyn.Derivatives(t + c2 * h, segment, xs.data(), fs.data());
          rhs = fs + (h * d2) * dfdt + (c21 / h) * g1;
          solve(rhs, g2);
          xs = x + a31 * g1 + a32 * g2;
          dyn.Derivatives(t + c3 * h, segment, xs.data(), fs.data());
          rhs = fs + (h * d3) * dfdt + (1.0 / h) * (c31 * g1 + c32 * g2);
          solve(rhs, g3);
          xs = x + a41 * g1 + a42 * g2 + a43 * g3;
          dyn.Derivatives(t + c4 * h, segment, xs.data(), fs.data());
          rhs = fs + (h * d4) * dfdt + (1.0 / h) * (c41 * g1 + c42 * g2 + c43 * g3);
          solve(rhs, g4);
          xs = x + a51 * g1 + a52 * g2 + a53 * g3 + a54 * g4;
          dyn.Derivatives(t + h, segment, xs.data(), fs.data());
          rhs = fs + (1.0 / h) * (c51 * g1 + c52 * g2 + c53 * g3 + c54 * g4);
          solve(rhs, g5);
          xs += g5;
          dyn.Derivatives(t + h, segment, xs.data(), fs.data());
          rhs = fs + (1.0 / h) * (c61 * g1 + c62 * g2 + c63 * g3 + c64 * g4 + c65 * g5);
          solve(rhs, err);
          x_new = xs + err;
        } else {
          dopri5.do_step(system, x, f0, t, x_new, f_new, h, err);
        }

        // Error norm (RMS over states) relative to tol * (scale + |x|).
        const Vec& atol = rosenbrock ? atol_rosenbrock : atol_explicit;
        const double rtol = rosenbrock ? 30.0 * tol : tol;
        double sum = 0.0;
        bool finite = true;
        for (int j = 0; j < n; ++j) {
          const double sc = atol[j] + rtol * std::max(std::abs(x[j]), std::abs(x_new[j]));
          const double e = err[j] / sc;
          finite &= std::isfinite(x_new[j]);
          sum += e * e;
        }
        const double norm = finite ? std::sqrt(sum / n) : std::numeric_limits<double>::infinity();
        // Local error ~ h^(p+1) of the embedded (lower) order p: 3 for RODAS4, 4 for DOPRI5.
        const double exponent = rosenbrock ? 0.25 : 0.2;
        if (norm <= 1.0) {
          rate = dyn.CheckStep(t + h, segment, x_new.data(), 0.0, true);
          rate_valid = true;
          // Continuous output on (t, t + h].
          const double t_new = last ? seg_end : t + h;
          if (rosenbrock) {
            cont3 = d21 * g1 + d22 * g2 + d23 * g3 + d24 * g4 + d25 * g5;
            cont4 = d31 * g1 + d32 * g2 + d33 * g3 + d34 * g4 + d35 * g5;
          }
          while (q < queries.size() && queries[q] <= t_new + 1e-12 * t_new) {
            const double s = std::min(1.0, (queries[q] - t) / h);
            if (s >= 1.0) {
              xq = x_new;
            } else if (rosenbrock) {
              const double s1 = 1.0 - s;
              xq = x * s1 + s * (x_new + s1 * (cont3 + s * cont4));
            } else {
              dopri5.calc_state(t + s * h, xq, x, f0, t, x_new, f_new, t + h);
            }
            Record(q, queries[q], xq.data());
            ++q;
          }
          t = t_new;
          x = x_new;
          if (rosenbrock) {
            f0_valid = false;
          } else {
            f0 = f_new;  // first same as last
            f0_valid = true;
          }
          ++stats.steps;
          // Step size control of Hairer & Wanner: h_new = h / fac with
          // fac = err^(1/(p+1)) / 0.9 limited to [1/6, 5], and Gustafsson's predictive
          // correction from the previous accepted step (fewer rejections on smooth stretches).
          double fac = std::clamp(std::pow(norm, exponent) / 0.9, 1.0 / 6.0, 5.0);
          if (h_accepted > 0) {
            const double gus =
                std::clamp(h_accepted / h * std::pow(norm * norm / err_accepted, exponent) / 0.9,
                           1.0 / 6.0, 5.0);
            fac = std::max(fac, gus);
          }
          h_accepted = h;
          err_accepted = std::max(1e-2, norm);
          double h_next = h / fac;
          if (rejected) h_next = std::min(h_next, h);  // no growth right after a rejection
          h = h_next;
          break;
        }
        ++stats.rejected_steps;
        rejected = true;
        h /= std::isfinite(norm) ? std::clamp(std::pow(norm, exponent) / 0.9, 1.0, 5.0) : 10.0;
        if (h < 1e-14 * std::max(1.0, t)) {
          // Name the state with the largest error: that is where the trouble is.
          int worst = 0;
          for (int j = 1; j < n; ++j) {
            if (!(std::abs(err[j]) / atol_explicit[j] <=
                  std::abs(err[worst]) / atol_explicit[worst])) {
              worst = j;
            }
          }
          throw NumericalError(t, dyn.model().StateName(worst),
                               "simulation failed at t = " + FormatNumber(t, 6) +
                                   " s: step size collapsed below " + FormatNumber(h, 6) +
                                   " s (state " + dyn.model().StateName(worst) + ")");
        }
      }
    }
    ++next_bp;
  }
}

Simulation::Simulation(const Model& model, std::span<const double> params,
                       const Excitation& excitation, const std::vector<double>& sample_times,
                       const SimulationOptions& options)
    : impl_(new Impl(model, params, excitation, sample_times, options)) {}

Simulation::~Simulation() { delete impl_; }

void Simulation::Run() {
  if (impl_->options.integrator == IntegratorKind::kRk4) {
    impl_->RunRk4();
  } else {
    impl_->RunAuto();
  }
  impl_->ChargeWork();
  impl_->stats.rhs_evaluations = impl_->dynamics.rhs_evaluations();
}

const SimulationStats& Simulation::stats() const { return impl_->stats; }

Trace Simulation::Output() const {
  const Impl& m = *impl_;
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
  QueryCursor grid_row{m.queries};
  for (std::size_t k = 0; k < m.grid.size(); ++k) {
    const std::size_t qi = grid_row(m.grid[k]);
    for (std::size_t c = 0; c < nc; ++c) trace.columns[c][k] = m.rows[qi * nc + c];
  }
  // Sensors: the channel at t - delay (0 before the delay), then gains in profile order.
  const Model& model = m.dynamics.model();
  for (const Impl::Sensor& s : m.sensors) {
    std::vector<double>& column = trace.columns[s.column];
    QueryCursor delayed_row{m.queries};
    for (std::size_t k = 0; k < m.grid.size(); ++k) {
      double value = 0.0;
      const double tq = m.grid[k] - s.delay;
      if (tq >= 0) value = m.rows[delayed_row(tq) * nc + s.column];
      for (std::size_t e : s.effects) {
        value =
            model.effects()[e]->SensorMeasure(value, m.params_copy.data() + model.param_offset(e));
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
