/// load_dependent_friction: worm gear friction that grows with the transmitted torque.
///
/// In g(v) of lugre_worm, F_C and F_S are both multiplied by (1 + kappa*|T_in|), kappa in
/// 1/(N*m): a loaded worm mesh presses the flanks harder together.

#include <cmath>

#include "core/effects/registry.hpp"

namespace epsqc {
namespace {

class LoadDependentFriction final : public Effect {
 public:
  explicit LoadDependentFriction(const EffectConfig& c)
      : Effect(effect_config::InstanceName(c, "load_dependent_friction"),
               effect_config::Params(
                   c, {{"kappa", "1/(N*m)", "relative friction increase per N*m of |T_in|", 0.0, 0,
                        1e3}})) {}
  std::string_view type() const override { return "load_dependent_friction"; }
  std::vector<std::string> requires_effects() const override { return {"lugre_worm"}; }
  unsigned mechanical_dependencies() const override { return 0u; }
  bool reads_input() const override { return true; }
  bool modifies_worm_friction() const override { return true; }
  bool adds_forces() const override { return false; }
  double WormFrictionFactor(const Kinematics& k, const double* p) const override {
    return 1.0 + p[0] * std::abs(k.T_in);
  }
};

}  // namespace

std::unique_ptr<Effect> MakeLoadDependentFriction(const EffectConfig& c) {
  return std::make_unique<LoadDependentFriction>(c);
}

}  // namespace epsqc
