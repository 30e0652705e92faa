/// load_dependent_friction: worm gear friction that grows with the transmitted torque.
///
/// In g(v) of lugre_worm, F_C and F_S are both multiplied by (1 + kappa*|T_in|), kappa in
/// 1/(N*m): a loaded worm mesh presses the flanks harder together.

#include <cmath>

#include "core/effects/builtin.hpp"

namespace epsqc {
namespace {

class LoadDependentFriction final : public FrictionModifier {
 public:
  static constexpr std::string_view kType = "load_dependent_friction";
  enum Param : int { kKappa, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kKappa, "kappa", "1/(N*m)", "relative friction increase per N*m of |T_in|", 0.0, 0, 1e3},
  }};
  static_assert(InOrder(kParams));

  explicit LoadDependentFriction(const EffectConfig& c)
      : FrictionModifier(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {
  }
  std::string_view type() const override { return kType; }
  std::vector<std::string> requires_effects() const override { return {"lugre_worm"}; }
  unsigned mechanical_dependencies() const override { return Depends(); }  // T_in only
  bool reads_input() const override { return true; }
  double WormFrictionFactor(const Kinematics& k, const double* p) const override {
    return 1.0 + ParamView<Param>(p)[kKappa] * std::abs(k.T_in);
  }
};

}  // namespace

extern constinit const EffectType kLoadDependentFrictionType =
    BuiltinEffectType<LoadDependentFriction>("worm friction levels grow with |T_in|",
                                             R"({"params": {"kappa": 2.0}})");

}  // namespace epsqc
