#pragma once
/// The effect interface: a physical effect added to the nominal 4-DOF model (docs/model.md §7).
///
/// An effect is a small, immutable object built once from its JSON description. Its numeric
/// parameters do not live inside it: they are a slice of the model's flat parameter vector
/// (`p` below, SI), so fitting code changes a vector and never rebuilds effects, and one `const`
/// model can run in many threads at once. States an effect needs (LuGre z) are declared with
/// `states()` and handed to it as its own slice of the state vector (MuJoCo plugin style).
///
/// Each effect has one role, an interface of its own below:
///  - ForceEffect: adds generalized forces (tau_sw, tau_pg [N*m], f_r [N], tau_em [N*m]) and may
///    integrate its own states (lugre_worm, rack_coulomb, motor_cogging, rack_backlash, ...);
///  - FrictionModifier: scales the worm-gear friction levels (load_dependent_friction);
///  - SensorEffect: transforms one measured output channel (sensor_delay, sensor_gain).

#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/model/parameter.hpp"

namespace epsqc {

class Model;

/// Base parameters of docs/model.md §3 (SI), plus derived constants, as one struct for the hot
/// loop.
struct BaseParams {
  double J_sw, h_sw, k_tb, J_pg, h_pg, r_worm, gamma, i, J_em, h_em, m_r, k_r, h_r, r;
  // Derived once per run, so the hot loop multiplies instead of dividing:
  double cos_gamma;   ///< cos(gamma)
  double worm_speed;  ///< r_worm * i / cos(gamma) [m/rad]: sliding speed v per omega_pg
  double worm_arm;    ///< r_worm / cos(gamma) [m]: worm torque per friction force
  double inv_J_sw, inv_J_pg, inv_m_r, inv_J_em;  ///< 1/inertia
  double inv_r;                                  ///< 1/r [rad/m]
};

/// What an effect may read at one instant: time, input and the 8 mechanical states.
struct Kinematics {
  double t;                                  ///< [s]
  double T_in;                               ///< assist torque at the motor shaft [N*m]
  double theta_sw, theta_pg, x_r, theta_em;  ///< [rad], [rad], [m], [rad]
  double omega_sw, omega_pg, v_r, omega_em;  ///< [rad/s], [rad/s], [m/s], [rad/s]
  /// Multiplier of the worm gear's Coulomb and stiction levels (product of all friction
  /// modifiers; 1 without any).
  double worm_friction_factor;
  const BaseParams* base;
  /// The whole state vector (mechanical states, then every effect's), for effects that read
  /// other effects' states (expression).
  const double* x = nullptr;
};

/// Generalized forces accumulated by all effects: Q of docs/model.md §2 beyond the nominal terms.
struct GeneralizedForce {
  double tau_sw = 0.0;  ///< on the steering wheel [N*m]
  double tau_pg = 0.0;  ///< on the pinion/gearbox [N*m]
  double f_r = 0.0;     ///< on the rack [N]
  double tau_em = 0.0;  ///< on the motor [N*m]
};

/// Per-run mutable scratch an effect may need (e.g. a muParser instance bound to its variables).
/// Owned by the run, never shared between threads.
class EffectScratch {
 public:
  virtual ~EffectScratch() = default;
};

class ForceEffect;
class FrictionModifier;
class SensorEffect;

/// What every effect has: a type, an instance name, parameters, a JSON form, and one role.
/// The role is one of the three interfaces below; the simulator asks each effect for its role
/// once (force(), friction_modifier(), sensor(): exactly one is not null) and keeps typed lists.
class Effect {
 public:
  virtual ~Effect() = default;

  /// Registry name, e.g. "lugre_worm".
  virtual std::string_view type() const = 0;
  /// Instance name, used to address parameters as NAME.PARAM; defaults to the type.
  const std::string& name() const { return name_; }
  /// Parameter declarations with this instance's configured values as defaults.
  const std::vector<ParamSpec>& params() const { return params_; }

  /// The role: this effect as a force effect, friction modifier or sensor, else null.
  virtual const ForceEffect* force() const { return nullptr; }
  virtual const FrictionModifier* friction_modifier() const { return nullptr; }
  virtual const SensorEffect* sensor() const { return nullptr; }

  /// Names of other effect types this one needs in the same model (load_dependent_friction
  /// needs lugre_worm).
  virtual std::vector<std::string> requires_effects() const { return {}; }
  /// Empty if the effect fits `model` (the model it is part of), else what is wrong; checked
  /// when the model is built (expression: the other effects' states it reads exist).
  virtual std::string CheckInModel(const Model& /*model*/) const { return {}; }

  /// JSON description with parameter values `p` (round-trips through the registry).
  virtual nlohmann::json ToJson(const double* p) const;

 protected:
  Effect(std::string name, std::vector<ParamSpec> params)
      : name_(std::move(name)), params_(std::move(params)) {}

 private:
  std::string name_;
  std::vector<ParamSpec> params_;
};

/// A force effect adds generalized forces to the equations of motion (tau_sw, tau_pg [N*m],
/// f_r [N], tau_em [N*m]) and may integrate states of its own (LuGre z).
class ForceEffect : public Effect {
 public:
  const ForceEffect* force() const final { return this; }

  /// States this effect integrates; their initial value is 0.
  virtual std::vector<StateSpec> states() const { return {}; }
  /// Output channels it computes (e.g. "z", "F_f", "T_f"), in the order Outputs() writes them.
  virtual std::vector<std::string> output_channels() const { return {}; }

  /// Bit k set: the forces or own-state derivatives depend on mechanical state k (built with
  /// Depends(kVr, ...) from MechanicalState). The stiff integrator differentiates only along
  /// these (own states always count), so a missing bit is a wrong Jacobian: no default.
  virtual unsigned mechanical_dependencies() const = 0;
  /// True if the forces depend on T_in or t directly; the stiff integrator then differentiates
  /// them in time too.
  virtual bool reads_input() const { return false; }

  /// Adds generalized forces to `f` and writes the derivatives of own states to `xdot`.
  /// `x`, `xdot` point to this effect's slice of the state vector; `p` to its parameters.
  virtual void AddForces(const Kinematics& k, const double* p, const double* x, double* xdot,
                         GeneralizedForce& f, EffectScratch* s) const = 0;
  /// Writes output_channels() values.
  virtual void Outputs(const Kinematics& /*k*/, const double* /*p*/, const double* /*x*/,
                       double* /*out*/, EffectScratch* /*s*/) const {}
  /// True if own states are physically plausible; else false, with a sentence saying what
  /// diverged in `problem`. Runs every step: must not allocate when it returns true.
  virtual bool CheckState(const Kinematics& /*k*/, const double* /*p*/, const double* /*x*/,
                          std::string* /*problem*/) const {
    return true;
  }
  /// Largest decay rate [1/s] of this effect's own state dynamics, i.e. |eigenvalue| of
  /// d(xdot)/dx for its states (LuGre: |v|/g(v)); 0 if it has no stiff state. Fixed-step
  /// integrators compare h * rate with their stability limit.
  virtual double StiffRate(const Kinematics& /*k*/, const double* /*p*/,
                           const double* /*x*/) const {
    return 0.0;
  }
  /// Scratch for one run of `model`.
  virtual std::unique_ptr<EffectScratch> MakeScratch(const Model& /*model*/) const {
    return nullptr;
  }

 protected:
  using Effect::Effect;
};

/// A friction modifier scales the worm gear's Coulomb and stiction levels (the factors of all
/// modifiers multiply: Kinematics::worm_friction_factor). It has no states and adds no forces.
class FrictionModifier : public Effect {
 public:
  const FrictionModifier* friction_modifier() const final { return this; }

  /// Factor on the worm gear's friction levels at `k` [-].
  virtual double WormFrictionFactor(const Kinematics& k, const double* p) const = 0;
  /// As ForceEffect::mechanical_dependencies(), for the factor.
  virtual unsigned mechanical_dependencies() const = 0;
  /// True if the factor depends on T_in or t.
  virtual bool reads_input() const { return false; }

 protected:
  using Effect::Effect;
};

/// A sensor effect transforms one measured output channel after the simulation: what a station
/// measures differs from the model's channel. It has no states and adds no forces.
class SensorEffect : public Effect {
 public:
  const SensorEffect* sensor() const final { return this; }

  /// The channel it acts on (e.g. "T_tb").
  virtual std::string_view sensed_channel() const = 0;
  /// Delay [s]: measured(t) = model(t - delay); 0 for sensors that do not delay.
  virtual double SensorDelay(const double* /*p*/) const { return 0.0; }
  /// measured = f(model value), after the delay; the identity for sensors that only delay.
  virtual double SensorMeasure(double model_value, const double* /*p*/) const {
    return model_value;
  }

 protected:
  using Effect::Effect;
};

/// States and output channels of any effect (only force effects have them).
std::vector<StateSpec> EffectStates(const Effect& effect);
std::vector<std::string> EffectOutputChannels(const Effect& effect);
/// The channel a sensor effect acts on; empty for other effects.
std::string_view SensedChannel(const Effect& effect);

}  // namespace epsqc
