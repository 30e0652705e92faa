/// motor_cogging: cogging torque of the assist motor, reflected to the pinion.
///
/// The motor angle is i*theta_pg; a cogging torque A*sin(N*theta_em + phi) with N cycles per
/// motor revolution, reflected through the worm gear, gives
///   tau_pg += i * A * sin(N * i * theta_pg + phi).

#include <cmath>
#include <numbers>

#include "core/effects/builtin.hpp"

namespace epsqc {
namespace {

class MotorCogging final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "motor_cogging";
  enum Param : int { kA, kN, kPhi, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kA, "A", "N*m", "cogging torque amplitude at the motor shaft", 0.0, -10, 10},
      {kN, "N", "1/rev", "cogging cycles per motor revolution", 6, 1, 200, false, true},
      {kPhi, "phi", "rad", "cogging phase", 0.0, -std::numbers::pi, std::numbers::pi},
  }};
  static_assert(InOrder(kParams));

  explicit MotorCogging(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {}

  std::string_view type() const override { return kType; }
  unsigned mechanical_dependencies() const override { return Depends(kThetaPg); }

  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    const ParamView<Param> q(p);
    const double i = k.base->i;
    f.tau_pg += i * q[kA] * std::sin(q[kN] * i * k.theta_pg + q[kPhi]);
  }
};

}  // namespace

extern constinit const EffectType kMotorCoggingType = BuiltinEffectType<MotorCogging>(
    "assist motor cogging torque", R"({"params": {"A": 0.01, "N": 6, "phi": 0.5}})");

}  // namespace epsqc
