/// expression: a user-written generalized force, no recompiling (muParser).
///
///   {"type": "expression", "name": "centering", "target": "f_r", "expr": "-k * x_r",
///    "params": {"k": 0.0}, "bounds": {"k": [0, 1e8]}}
///
/// The expression is evaluated at every right-hand-side call and added to `target`
/// (tau_sw, tau_pg, tau_em [N*m] or f_r [N]). It may read t [s], T_in [N*m], the mechanical
/// states theta_sw, theta_pg, x_r, theta_em, omega_sw, omega_pg, v_r, omega_em, the torsion bar
/// torque T_tb [N*m], the pinion-rack deflection delta = theta_pg - x_r/r [rad], its own
/// parameters, and muParser's functions (sin, exp, abs, sign, tanh, min, max, ...).

#include <muParser.h>

#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

#include "core/effect_registry.hpp"

namespace epsqc {
namespace {

// Variables an expression can read, in the order of ExpressionScratch::vars.
constexpr std::array<const char*, 12> kVariables = {"t",   "T_in",     "theta_sw", "theta_pg",
                                                    "x_r", "theta_em", "omega_sw", "omega_pg",
                                                    "v_r", "omega_em", "T_tb",     "delta"};

enum class Target { kTauSw, kTauPg, kFr, kTauEm };

struct ExpressionScratch final : EffectScratch {
  mu::Parser parser;
  std::array<double, kVariables.size()> vars{};
  std::vector<double> params;
};

class Expression final : public Effect {
 public:
  explicit Expression(const EffectConfig& c)
      : Effect(effect_config::InstanceName(c, "expression"),
               effect_config::Params(c, DeclaredParams(c), {"target", "expr"})),
        expr_(effect_config::StringOption(c, "expr", "")),
        target_name_(effect_config::StringOption(c, "target", "")) {
    if (target_name_ == "tau_sw") {
      target_ = Target::kTauSw;
    } else if (target_name_ == "tau_pg") {
      target_ = Target::kTauPg;
    } else if (target_name_ == "f_r") {
      target_ = Target::kFr;
    } else if (target_name_ == "tau_em") {
      target_ = Target::kTauEm;
    } else {
      effect_config::Fail(c, "target",
                          "must be one of tau_sw, tau_pg, f_r, tau_em, got '" + target_name_ + "'");
    }
    if (expr_.empty()) effect_config::Fail(c, "expr", "missing or empty expression");
    for (const ParamSpec& s : params()) {
      for (const char* v : kVariables) {
        if (s.name == v) {
          effect_config::Fail(c, "params." + s.name,
                              "parameter name clashes with the variable '" + s.name + "'");
        }
      }
    }
    // Compile once now so that syntax errors and unknown names are input errors.
    try {
      auto scratch = MakeScratch();
      static_cast<ExpressionScratch&>(*scratch).parser.Eval();
    } catch (const mu::Parser::exception_type& e) {
      effect_config::Fail(c, "expr",
                          "cannot parse '" + expr_ + "' at position " + std::to_string(e.GetPos()) +
                              ": " + e.GetMsg());
    }
  }

  std::string_view type() const override { return "expression"; }
  bool reads_input() const override { return true; }  // may use t and T_in

  std::unique_ptr<EffectScratch> MakeScratch() const override {
    auto s = std::make_unique<ExpressionScratch>();
    s->params.resize(params().size());
    for (std::size_t i = 0; i < kVariables.size(); ++i)
      s->parser.DefineVar(kVariables[i], &s->vars[i]);
    for (std::size_t i = 0; i < params().size(); ++i) {
      s->parser.DefineVar(params()[i].name, &s->params[i]);
    }
    s->parser.SetExpr(expr_);
    // muParser compiles to bytecode on the first Eval(); do it now, outside the stepping loop.
    try {
      s->parser.Eval();
    } catch (const mu::Parser::exception_type&) {
      // Reported by the constructor's compile check; a scratch is only made for valid ones.
    }
    return s;
  }

  void AddForces(const Kinematics& k, const double* p, const double*, double*, GeneralizedForce& f,
                 EffectScratch* scratch) const override {
    auto& s = static_cast<ExpressionScratch&>(*scratch);
    const BaseParams& b = *k.base;
    s.vars = {k.t,
              k.T_in,
              k.theta_sw,
              k.theta_pg,
              k.x_r,
              k.theta_em,
              k.omega_sw,
              k.omega_pg,
              k.v_r,
              k.omega_em,
              b.k_tb * (k.theta_sw - k.theta_pg),
              k.theta_pg - k.x_r / b.r};
    for (std::size_t i = 0; i < s.params.size(); ++i) s.params[i] = p[i];
    const double value = s.parser.Eval();
    switch (target_) {
      case Target::kTauSw:
        f.tau_sw += value;
        break;
      case Target::kTauPg:
        f.tau_pg += value;
        break;
      case Target::kFr:
        f.f_r += value;
        break;
      case Target::kTauEm:
        f.tau_em += value;
        break;
    }
  }

  nlohmann::json ToJson(const double* p) const override {
    nlohmann::json j = Effect::ToJson(p);
    j["target"] = target_name_;
    j["expr"] = expr_;
    nlohmann::json bounds = nlohmann::json::object();
    for (const ParamSpec& s : params()) bounds[s.name] = {s.lower, s.upper};
    j["bounds"] = bounds;
    return j;
  }

 private:
  // The parameters are the user's: names from "params", bounds from "bounds" (default
  // unbounded).
  static std::vector<ParamSpec> DeclaredParams(const EffectConfig& c) {
    std::vector<ParamSpec> specs;
    if (!c.json.contains("params")) return specs;
    if (!c.json["params"].is_object()) effect_config::Fail(c, "params", "must be an object");
    for (const auto& [name, value] : c.json["params"].items()) {
      const bool identifier =
          !name.empty() && (std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_');
      if (!identifier) effect_config::Fail(c, "params." + name, "not a valid parameter name");
      specs.push_back({name, "SI", "expression parameter", 0.0});
    }
    return specs;
  }

  std::string expr_;
  std::string target_name_;
  Target target_ = Target::kFr;
};

}  // namespace

std::unique_ptr<Effect> MakeExpression(const EffectConfig& c) {
  return std::make_unique<Expression>(c);
}

}  // namespace epsqc
