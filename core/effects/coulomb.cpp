/// Smoothed Coulomb friction on the rack and on the steering column.
///
///   rack_coulomb:   f_r    -= F * tanh(v_r / v_eps)        F [N], v_eps [m/s]
///   column_coulomb: tau_sw -= T * tanh(omega_sw / w_eps)   T [N*m], w_eps [rad/s]
///
/// tanh replaces sign() so the right-hand side stays smooth; v_eps, w_eps set the width of the
/// transition and should stay well below the velocities of the test.

#include <cmath>

#include "core/effects/builtin.hpp"

namespace epsqc {
namespace {

class RackCoulomb final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "rack_coulomb";
  enum Param : int { kF, kVEps, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kF, "F", "N", "Coulomb friction force on the rack", 0.0, 0, 1e5},
      {kVEps, "v_eps", "m/s", "smoothing velocity", 1e-4, 0, 1.0, true},
  }};
  static_assert(InOrder(kParams));

  explicit RackCoulomb(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {}
  std::string_view type() const override { return kType; }
  unsigned mechanical_dependencies() const override { return Depends(kVr); }
  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    const ParamView<Param> q(p);
    f.f_r -= q[kF] * std::tanh(k.v_r / q[kVEps]);
  }
};

class ColumnCoulomb final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "column_coulomb";
  enum Param : int { kT, kWEps, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kT, "T", "N*m", "Coulomb friction torque on the steering column", 0.0, 0, 100},
      {kWEps, "w_eps", "rad/s", "smoothing angular velocity", 1e-3, 0, 10.0, true},
  }};
  static_assert(InOrder(kParams));

  explicit ColumnCoulomb(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {}
  std::string_view type() const override { return kType; }
  unsigned mechanical_dependencies() const override { return Depends(kOmegaSw); }
  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    const ParamView<Param> q(p);
    f.tau_sw -= q[kT] * std::tanh(k.omega_sw / q[kWEps]);
  }
};

}  // namespace

extern constinit const EffectType kRackCoulombType = BuiltinEffectType<RackCoulomb>(
    "Coulomb friction force on the rack", R"({"params": {"F": 40.0}})");
extern constinit const EffectType kColumnCoulombType = BuiltinEffectType<ColumnCoulomb>(
    "Coulomb friction torque on the steering column", R"({"params": {"T": 0.2}})");

}  // namespace epsqc
