/// rack_backlash: a dead zone of total width b [rad] in the pinion-rack spring.
///
/// With delta = theta_pg - x_r/r, the spring acts on d(delta) = delta - b/2 (delta > b/2),
/// delta + b/2 (delta < -b/2), 0 otherwise, in both the pinion and the rack equations. The
/// nominal model applies k_r*delta; this effect adds the difference
///   tau_pg += k_r * (delta - d),   f_r -= (k_r/r) * (delta - d).

#include "core/effects/builtin.hpp"

namespace epsqc {
namespace {

class RackBacklash final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "rack_backlash";
  enum Param : int { kB, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kB, "b", "rad", "total backlash between pinion and rack", 0.0, 0, 1.0},
  }};
  static_assert(InOrder(kParams));

  explicit RackBacklash(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {}

  std::string_view type() const override { return kType; }
  unsigned mechanical_dependencies() const override { return Depends(kThetaPg, kXr); }

  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch*) const override {
    const BaseParams& b = *k.base;
    const double half = 0.5 * ParamView<Param>(p)[kB];
    const double delta = k.theta_pg - k.x_r / b.r;
    // delta - d(delta): the part of the deflection taken up by the gap.
    const double gap = delta > half ? half : (delta < -half ? -half : delta);
    f.tau_pg += b.k_r * gap;
    f.f_r -= b.k_r / b.r * gap;
  }
};

}  // namespace

extern constinit const EffectType kRackBacklashType = BuiltinEffectType<RackBacklash>(
    "dead zone in the pinion-rack mesh", R"({"params": {"b": 0.01}})");

}  // namespace epsqc
