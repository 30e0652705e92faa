#pragma once
/// The effect interface: a physical effect added to the nominal 4-DOF model (docs/model.md §7).
///
/// An effect is a small, immutable object built once from its JSON description. Its numeric
/// parameters do not live inside it: they are a slice of the model's flat parameter vector
/// (`p` below, SI), so fitting code changes a vector and never rebuilds effects, and one `const`
/// model can run in many threads at once. States an effect needs (LuGre z) are declared with
/// `states()` and handed to it as its own slice of the state vector (MuJoCo plugin style).
///
/// Kinds of effect:
///  - force effects add generalized forces (tau_sw, tau_pg [N*m], f_r [N], tau_em [N*m]) and may
///    integrate their own states;
///  - friction modifiers scale the worm-gear friction level (load_dependent_friction);
///  - sensor effects transform one measured output channel (delay, gain/offset).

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

class Effect {
 public:
  virtual ~Effect() = default;

  /// Registry name, e.g. "lugre_worm".
  virtual std::string_view type() const = 0;
  /// Instance name, used to address parameters as NAME.PARAM; defaults to the type.
  const std::string& name() const { return name_; }
  /// Parameter declarations with this instance's configured values as defaults.
  const std::vector<ParamSpec>& params() const { return params_; }
  /// States this effect integrates; their initial value is 0.
  virtual std::vector<StateSpec> states() const { return {}; }
  /// Output channels it computes (e.g. "z", "F_f", "T_f"), in the order Outputs() writes them.
  virtual std::vector<std::string> output_channels() const { return {}; }

  /// True for friction modifiers (their WormFrictionFactor() is used).
  virtual bool modifies_worm_friction() const { return false; }
  /// False for effects that add no forces and have no states (sensors, modifiers).
  virtual bool adds_forces() const { return true; }

  /// Factor on the worm gear's friction levels (friction modifiers only).
  virtual double WormFrictionFactor(const Kinematics& /*k*/, const double* /*p*/) const {
    return 1.0;
  }
  /// Adds generalized forces to `f` and writes the derivatives of own states to `xdot`.
  /// `x`, `xdot` point to this effect's slice of the state vector.
  virtual void AddForces(const Kinematics& /*k*/, const double* /*p*/, const double* /*x*/,
                         double* /*xdot*/, GeneralizedForce& /*f*/, EffectScratch* /*s*/) const {}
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

  /// Sensor effects: the channel they act on (empty for others).
  virtual std::string_view sensed_channel() const { return {}; }
  /// Sensor delay [s] (sensor_delay only).
  virtual double SensorDelay(const double* /*p*/) const { return 0.0; }
  /// measured = f(model value) for gain/offset sensors.
  virtual double SensorMeasure(double model_value, const double* /*p*/) const {
    return model_value;
  }

  /// Bit k set: the forces or own-state derivatives depend on mechanical state k (order of
  /// MechanicalState: theta_sw, theta_pg, x_r, theta_em, omega_sw, omega_pg, v_r, omega_em).
  /// The stiff integrator differentiates only along these (own states always count).
  virtual unsigned mechanical_dependencies() const { return 0xFFu; }
  /// True if the forces depend on T_in or t directly (or on the worm friction factor's
  /// dependence on T_in); the stiff integrator then differentiates them in time too.
  virtual bool reads_input() const { return false; }

  /// Names of other effect types this one needs in the same model (load_dependent_friction
  /// needs lugre_worm).
  virtual std::vector<std::string> requires_effects() const { return {}; }

  /// Empty if the effect fits `model` (the model it is part of), else what is wrong; checked
  /// when the model is built (expression: the other effects' states it reads exist).
  virtual std::string CheckInModel(const Model& /*model*/) const { return {}; }

  /// Scratch for one run of `model`.
  virtual std::unique_ptr<EffectScratch> MakeScratch(const Model& /*model*/) const {
    return nullptr;
  }

  /// JSON description with parameter values `p` (round-trips through the registry).
  virtual nlohmann::json ToJson(const double* p) const;

 protected:
  Effect(std::string name, std::vector<ParamSpec> params)
      : name_(std::move(name)), params_(std::move(params)) {}

 private:
  std::string name_;
  std::vector<ParamSpec> params_;
};

}  // namespace epsqc
