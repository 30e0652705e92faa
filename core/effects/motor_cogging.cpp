/// motor_cogging: cogging torque of the assist motor, reflected to the pinion.
///
/// The motor angle is i*theta_pg; a cogging torque A*sin(N*theta_em + phi) with N cycles per
/// motor revolution, reflected through the worm gear, gives
///   tau_pg += i * A * sin(N * i * theta_pg + phi).

#include <cmath>
#include <numbers>

#include "core/effects/registry.hpp"

namespace epsqc {
namespace {

enum : int { kA, kN, kPhi };

class MotorCogging final : public Effect {
 public:
  explicit MotorCogging(const EffectConfig& c)
      : Effect(
            effect_config::InstanceName(c, "motor_cogging"),
            effect_config::Params(
                c, {{"A", "N*m", "cogging torque amplitude at the motor shaft", 0.0, -10, 10},
                    {"N", "1/rev", "cogging cycles per motor revolution", 6, 1, 200, false, true},
                    {"phi", "rad", "cogging phase", 0.0, -std::numbers::pi, std::numbers::pi}})) {}

  std::string_view type() const override { return "motor_cogging"; }
  unsigned mechanical_dependencies() const override { return 1u << 1; }  // theta_pg

  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    const double i = k.base->i;
    f.tau_pg += i * p[kA] * std::sin(p[kN] * i * k.theta_pg + p[kPhi]);
  }
};

}  // namespace

std::unique_ptr<Effect> MakeMotorCogging(const EffectConfig& c) {
  return std::make_unique<MotorCogging>(c);
}

}  // namespace epsqc
