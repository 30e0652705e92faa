/// expression: a user-written generalized force, no recompiling (muParser).
///
///   {"type": "expression", "name": "centering", "target": "f_r", "expr": "-k * x_r",
///    "params": {"k": 0.0}, "bounds": {"k": [0, 1e8]}}
///
/// The expression is evaluated at every right-hand-side call and added to `target`
/// (tau_sw, tau_pg, tau_em [N*m] or f_r [N]). It may read t [s], T_in [N*m], the mechanical
/// states theta_sw, theta_pg, x_r, theta_em, omega_sw, omega_pg, v_r, omega_em, the torsion bar
/// torque T_tb [N*m], the pinion-rack deflection delta = theta_pg - x_r/r [rad], the states of
/// the model's other effects (by short name, "z", or as EFFECT_STATE, "lugre_worm_z"), its own
/// parameters, and muParser's functions (sin, exp, abs, sign, tanh, min, max, ...).

#include <muParser.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <nlohmann/json.hpp>

#include "core/effects/builtin.hpp"
#include "core/model/model.hpp"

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
  std::vector<double> states;      // other effects' states the expression reads
  std::vector<int> state_indices;  // their indices in the state vector
};

// muParser variable factory for the compile check: any unknown name becomes a variable, so
// that the names an expression reads can be listed (and checked against the model later).
double* CollectVariable(const char* /*name*/, void* pool) {
  return &static_cast<std::deque<double>*>(pool)->emplace_back(0.0);
}

// Index of the effect state called `name` ("z" if unique, or "lugre_worm_z"), or -1 if none,
// -2 if ambiguous.
int FindEffectState(const Model& model, const std::string& name) {
  int found = -1;
  for (int i = kNumMechanicalStates; i < model.num_states(); ++i) {
    std::string full = model.StateName(i);  // "lugre_worm.z"
    const std::string short_name = full.substr(full.find('.') + 1);
    std::replace(full.begin(), full.end(), '.', '_');
    if (full == name) return i;
    if (short_name == name) found = found == -1 ? i : -2;
  }
  return found;
}

class Expression final : public ForceEffect {
 public:
  static constexpr std::string_view kType = "expression";
  explicit Expression(const EffectConfig& c)
      : ForceEffect(effect_config::InstanceName(c, kType),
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
    // muParser compiles to bytecode evaluated at every right-hand-side call: its length bounds
    // the cost of a step (and the parser's work on a hostile draft).
    if (expr_.size() > kMaxExpressionLength) {
      effect_config::Fail(c, "expr",
                          "is " + std::to_string(expr_.size()) + " characters long; at most " +
                              std::to_string(kMaxExpressionLength) + " are allowed");
    }
    if (DeclaredParams(c).size() > kMaxExpressionParams) {
      effect_config::Fail(c, "params",
                          "declares " + std::to_string(DeclaredParams(c).size()) +
                              " parameters; at most " + std::to_string(kMaxExpressionParams) +
                              " are allowed");
    }
    for (const ParamSpec& s : params()) {
      for (const char* v : kVariables) {
        if (s.name == v) {
          effect_config::Fail(c, "params." + s.name,
                              "parameter name clashes with the variable '" + s.name + "'");
        }
      }
    }
    // Compile once now so that syntax errors are input errors, and list the names it reads
    // beyond the fixed variables and its parameters: they must be other effects' states,
    // which CheckInModel() verifies once the model is known.
    try {
      mu::Parser parser;
      std::array<double, kVariables.size()> vars{};
      std::vector<double> values(params().size());
      for (std::size_t i = 0; i < kVariables.size(); ++i) parser.DefineVar(kVariables[i], &vars[i]);
      for (std::size_t i = 0; i < params().size(); ++i) {
        parser.DefineVar(params()[i].name, &values[i]);
      }
      std::deque<double> pool;
      parser.SetVarFactory(CollectVariable, &pool);
      parser.SetExpr(expr_);
      for (const auto& used : parser.GetUsedVar()) {
        const std::string& name = used.first;  // a reference a lambda may capture (C++20 clang 14)
        const bool fixed =
            std::find(kVariables.begin(), kVariables.end(), name) != kVariables.end();
        const bool own = std::any_of(params().begin(), params().end(),
                                     [&](const ParamSpec& p) { return p.name == name; });
        if (!fixed && !own) state_names_.push_back(name);
      }
      parser.Eval();
    } catch (const mu::Parser::exception_type& e) {
      effect_config::Fail(c, "expr",
                          "cannot parse '" + expr_ + "' at position " + std::to_string(e.GetPos()) +
                              ": " + e.GetMsg());
    }
  }

  std::string CheckInModel(const Model& model) const override {
    for (const std::string& name : state_names_) {
      const int index = FindEffectState(model, name);
      if (index >= 0) continue;
      std::string known;
      for (const char* v : kVariables) known += std::string(known.empty() ? "" : ", ") + v;
      for (const ParamSpec& p : params()) known += ", " + p.name;
      for (int i = kNumMechanicalStates; i < model.num_states(); ++i) {
        std::string full = model.StateName(i);
        std::replace(full.begin(), full.end(), '.', '_');
        known += ", " + full;
      }
      return index == -2 ? "expression '" + expr_ + "': '" + name +
                               "' names states of several effects; write EFFECT_STATE"
                         : "expression '" + expr_ + "' reads unknown variable '" + name +
                               "' (it can read: " + known + ")";
    }
    return {};
  }

  std::string_view type() const override { return kType; }
  // Its formula may read any mechanical state, t and T_in.
  unsigned mechanical_dependencies() const override {
    return Depends(kThetaSw, kThetaPg, kXr, kThetaEm, kOmegaSw, kOmegaPg, kVr, kOmegaEm);
  }
  bool reads_input() const override { return true; }

  std::unique_ptr<EffectScratch> MakeScratch(const Model& model) const override {
    auto s = std::make_unique<ExpressionScratch>();
    s->params.resize(params().size());
    s->states.resize(state_names_.size());
    for (std::size_t i = 0; i < state_names_.size(); ++i) {
      s->state_indices.push_back(FindEffectState(model, state_names_[i]));  // checked at build
      s->parser.DefineVar(state_names_[i], &s->states[i]);
    }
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
    for (std::size_t i = 0; i < s.states.size(); ++i) s.states[i] = k.x[s.state_indices[i]];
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
  std::vector<std::string> state_names_;  // other effects' states it reads
  Target target_ = Target::kFr;
};

}  // namespace

extern constinit const EffectType kExpressionType = BuiltinEffectType<Expression>(
    "user-written generalized force (muParser expression)",
    R"({"target": "f_r", "expr": "-k * x_r", "params": {"k": 2000.0}, "bounds": {"k": [0, 1e8]}})");

}  // namespace epsqc
