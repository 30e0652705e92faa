#pragma once
/// The right-hand side x' = f(t, x) of one run and its Jacobian (docs/model.md §2). Internal to
/// core/sim: the integrators and Simulation include it, nothing outside does.
///
/// What every integrator stage calls (Derivatives, Torque, MakeKinematics, EffectForces) is
/// defined here, inline, so that it stays inlinable into the integrators' loops; what runs once
/// a step or less (the Jacobian, the checks, the output channels) is in dynamics.cpp.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/model/excitation.hpp"
#include "core/model/model.hpp"

namespace epsqc::sim {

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
inline constexpr const char* kBaseChannelNames[kNumBaseChannels] = {
    "t",        "T_in",     "T_tb",     "theta_sw", "theta_pg", "x_r",
    "theta_em", "omega_sw", "omega_pg", "v_r",      "omega_em", "alpha_sw"};

// Dynamics: the right-hand side x' = f(t, x) of docs/model.md §2, paper eq. 5-6 with all effects,
// for one run.
class Dynamics {
 public:
  Dynamics(const Model& model, std::span<const double> params, const Excitation& excitation);

  int size() const { return n_; }
  const Model& model() const { return model_; }
  const Excitation& excitation() const { return excitation_; }

  Kinematics MakeKinematics(double t, double T_in, const double* x) const {
    Kinematics k{t,      T_in,        x[kThetaSw], x[kThetaPg],
                 x[kXr], x[kThetaEm], x[kOmegaSw], x[kOmegaPg],
                 x[kVr], x[kOmegaEm], 1.0,         &base_,
                 x};
    for (const ModifierTerm& m : modifier_terms_) {
      k.worm_friction_factor *= m.effect->WormFrictionFactor(k, m.params);
    }
    return k;
  }

  // Generalized forces of all effects, and effect-state derivatives into xdot.
  GeneralizedForce EffectForces(const Kinematics& k, const double* x, double* xdot) const {
    GeneralizedForce f;
    for (const ForceTerm& a : force_terms_) {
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
  void Jacobian(double t, std::size_t segment, const double* x, double* J);

  // df/dt at frozen x. T_in enters the nominal model only as i*T_in on the pinion, so
  // df/dt = e_omega_pg * i/J_pg * dT_in/dt exactly, unless an effect reads T_in or t itself;
  // then a central difference within the segment.
  void TimeDerivative(double t, std::size_t segment, const double* x, double* dfdt);

  // Each state's typical magnitude (Model::StateScales): the Jacobian's difference steps and the
  // auto integrator's error weights.
  void set_state_scale(const std::vector<double>& s);
  const State& state_scale() const { return state_scale_; }

  // Output channels at t (right-continuous T_in).
  void Channels(double t, const double* x, double* row);

  // Throws NumericalError if a state is not finite.
  void CheckFinite(double t, const double* x, double fixed_step) const;

  // After each accepted step: throws NumericalError if a state is non-finite or physically
  // impossible, or (fixed step h > 0) if the step is past RK4's stability limit on a stiff
  // effect state. Classic RK4 is stable on a real eigenvalue -rate only while
  // h * rate <= 2.785 (docs/model.md §4: the LuGre bristles at sliding speeds above ~0.28 m/s for
  // h = 1e-4 s); past it the numerical solution is an artefact even if it stays bounded.
  // Returns the stiffest effect rate at (t, x) [1/s] (Effect::StiffRate; the nominal model's
  // own modes are below ~250 rad/s) if `want_rate` or `fixed_step` > 0, else 0.
  double CheckStep(double t, std::size_t segment, const double* x, double fixed_step,
                   bool want_rate);

  long rhs_evaluations() const { return rhs_evaluations_; }

 private:
  static std::string Advice(double fixed_step);

  // The effects' part of f: their forces divided by the inertias, and their state derivatives.
  void EffectTerms(double t, double T_in, const State& x, State& g);

  const Model& model_;
  std::vector<double> params_;
  BaseParams base_;
  const Excitation& excitation_;
  int n_;
  std::vector<std::unique_ptr<EffectScratch>> scratch_;  // the force effects'
  std::vector<int> effect_columns_;  // states the effects' terms depend on
  struct ForceTerm {
    const ForceEffect* effect;
    const double* params;  // its slice of params_
    int state_offset;
    EffectScratch* scratch;
    int output_count;  // its output_channels().size()
    bool has_states;
  };
  struct ModifierTerm {
    const FrictionModifier* effect;
    const double* params;  // its slice of params_
  };
  std::vector<ForceTerm> force_terms_;
  std::vector<ModifierTerm> modifier_terms_;
  bool any_effect_states_ = false;
  bool effects_read_input_ = false;
  double cached_t_ = std::numeric_limits<double>::quiet_NaN(), cached_T_in_ = 0.0;
  std::size_t cached_segment_ = 0;
  Matrix base_jacobian_;
  State state_scale_;
  long rhs_evaluations_ = 0;
};

}  // namespace epsqc::sim
