/// lugre_worm: LuGre friction in the worm gear (paper eq. 1-4, docs/model.md §4).
///
///   v    = r_worm * i * omega_pg / cos(gamma)                 sliding velocity [m/s]
///   g(v) = (F_C + (F_S - F_C) * exp(-(v/v_S)^2)) / sigma0     [m]
///   dz/dt = v - |v| * z / g(v)                                bristle deflection z [m]
///   F_f  = sigma0*z + sigma1*dz/dt + sigma2*v                 [N]
///   T_f  = F_f * r_worm / cos(gamma)                          [N*m], so i*T_f*omega_pg = F_f*v
///   tau_pg -= i * T_f
///
/// F_C and F_S are scaled by the model's worm friction factor (load_dependent_friction).

#include <cmath>

#include "core/effects/builtin.hpp"

namespace epsqc {
namespace {

class LugreWorm final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "lugre_worm";
  enum Param : int { kSigma0, kSigma1, kSigma2, kFC, kFS, kVS, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kSigma0, "sigma0", "N/m", "bristle stiffness", 1e5, 0, 1e12, true},
      // sqrt(1e5), the paper's critical damping of the bristles (std::sqrt is not constexpr).
      {kSigma1, "sigma1", "N*s/m", "bristle micro-damping", 316.22776601683796, 0, 1e9},
      {kSigma2, "sigma2", "N*s/m", "viscous friction", 0.4, 0, 1e9},
      {kFC, "F_C", "N", "Coulomb friction force", 1.0, 0, 1e6, true},
      {kFS, "F_S", "N", "stiction force", 1.5, 0, 1e6, true},
      {kVS, "v_S", "m/s", "Stribeck velocity", 1e-3, 0, 1e3, true},
  }};
  static_assert(InOrder(kParams));

  explicit LugreWorm(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams)) {}

  std::string_view type() const override { return kType; }
  // z is ~F_C/sigma0 = 1e-5 m, but its errors relax within g/|v| and reach the outputs only
  // through the friction torque i*sigma0*r_worm/cos(gamma)*z ~ 2e4 N*m/m * z. A 5 mm scale makes
  // a tolerated z error cost about as much torque as a tolerated angle error does through the
  // torsion bar (k_tb ~ 149 N*m/rad), so the error control weighs both alike.
  std::vector<StateSpec> states() const override { return {{"z", "m", 5e-3}}; }
  std::vector<std::string> output_channels() const override { return {"z", "F_f", "T_f"}; }
  unsigned mechanical_dependencies() const override { return Depends(kOmegaPg); }

  void AddForces(const Kinematics& k, const double* p, const double* x, double* xdot,
                 GeneralizedForce& f, EffectScratch*) const override {
    const Friction fr = Evaluate(k, p, x[0]);
    xdot[0] = fr.z_dot;
    f.tau_pg -= k.base->i * fr.T_f;
  }

  void Outputs(const Kinematics& k, const double* p, const double* x, double* out,
               EffectScratch*) const override {
    const Friction fr = Evaluate(k, p, x[0]);
    out[0] = x[0];
    out[1] = fr.F_f;
    out[2] = fr.T_f;
  }

  // dz/dt = v - |v| z / g(v): for frozen v the bristle state relaxes at rate |v|/g(v).
  double StiffRate(const Kinematics& k, const double* p, const double*) const override {
    const Friction fr = Evaluate(k, p, 0.0);
    return std::abs(fr.v) / fr.g;
  }

  // For the exact ODE |z| never exceeds max g = F_S/sigma0 (from z = 0); far beyond it the
  // integrator is unstable (explicit steps on the bristle eigenvalue -|v|/g).
  bool CheckState(const Kinematics& k, const double* p, const double* x,
                  std::string* problem) const override {
    const ParamView<Param> q(p);
    const double g_max = k.worm_friction_factor * std::max(q[kFC], q[kFS]) / q[kSigma0];
    if (std::abs(x[0]) <= 10.0 * g_max) return true;
    *problem = "LuGre bristle deflection z = " + std::to_string(x[0]) +
               " m is more than 10x its physical bound F_S/sigma0 = " + std::to_string(g_max) +
               " m";
    return false;
  }

 private:
  struct Friction {
    double z_dot, F_f, T_f, v, g;
  };

  static Friction Evaluate(const Kinematics& k, const double* p, double z) {
    const ParamView<Param> q(p);
    const BaseParams& b = *k.base;
    const double v = b.worm_speed * k.omega_pg;
    const double F_C = q[kFC] * k.worm_friction_factor;
    const double F_S = q[kFS] * k.worm_friction_factor;
    const double inv_v_S = 1.0 / q[kVS];  // off the dependency chain of the state
    const double ratio2 = (v * inv_v_S) * (v * inv_v_S);
    // Stribeck term; for |v| > 7.1 v_S it is below 2e-22 of F_S - F_C, under the rounding of F_C
    // unless F_S > 1e5 F_C, so the exp() is skipped (most of the time while sliding).
    const double stribeck = ratio2 < 50.0 ? std::exp(-ratio2) : 0.0;
    // g = G / sigma0 with G the friction level [N]; one division on the chain.
    const double G = F_C + (F_S - F_C) * stribeck;
    const double g = G / q[kSigma0];
    const double z_dot = v - std::abs(v) * z * q[kSigma0] / G;
    const double F_f = q[kSigma0] * z + q[kSigma1] * z_dot + q[kSigma2] * v;
    return {z_dot, F_f, F_f * b.worm_arm, v, g};
  }
};

}  // namespace

extern constinit const EffectType kLugreWormType =
    BuiltinEffectType<LugreWorm>("LuGre friction in the worm gear (the paper's model)", R"({})");

}  // namespace epsqc
