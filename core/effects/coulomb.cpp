/// Smoothed Coulomb friction on the rack and on the steering column.
///
///   rack_coulomb:   f_r    -= F * tanh(v_r / v_eps)        F [N], v_eps [m/s]
///   column_coulomb: tau_sw -= T * tanh(omega_sw / w_eps)   T [N*m], w_eps [rad/s]
///
/// tanh replaces sign() so the right-hand side stays smooth; v_eps, w_eps set the width of the
/// transition and should stay well below the velocities of the test.

#include <cmath>

#include "core/effects/registry.hpp"

namespace epsqc {
namespace {

class RackCoulomb final : public Effect {
 public:
  explicit RackCoulomb(const EffectConfig& c)
      : Effect(effect_config::InstanceName(c, "rack_coulomb"),
               effect_config::Params(
                   c, {{"F", "N", "Coulomb friction force on the rack", 0.0, 0, 1e5},
                       {"v_eps", "m/s", "smoothing velocity", 1e-4, 0, 1.0, true}})) {}
  std::string_view type() const override { return "rack_coulomb"; }
  unsigned mechanical_dependencies() const override { return 1u << 6; }  // v_r
  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    f.f_r -= p[0] * std::tanh(k.v_r / p[1]);
  }
};

class ColumnCoulomb final : public Effect {
 public:
  explicit ColumnCoulomb(const EffectConfig& c)
      : Effect(effect_config::InstanceName(c, "column_coulomb"),
               effect_config::Params(
                   c, {{"T", "N*m", "Coulomb friction torque on the steering column", 0.0, 0, 100},
                       {"w_eps", "rad/s", "smoothing angular velocity", 1e-3, 0, 10.0, true}})) {}
  std::string_view type() const override { return "column_coulomb"; }
  unsigned mechanical_dependencies() const override { return 1u << 4; }  // omega_sw
  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    f.tau_sw -= p[0] * std::tanh(k.omega_sw / p[1]);
  }
};

}  // namespace

std::unique_ptr<Effect> MakeRackCoulomb(const EffectConfig& c) {
  return std::make_unique<RackCoulomb>(c);
}
std::unique_ptr<Effect> MakeColumnCoulomb(const EffectConfig& c) {
  return std::make_unique<ColumnCoulomb>(c);
}

}  // namespace epsqc
