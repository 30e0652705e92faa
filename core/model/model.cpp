#include "core/model/model.hpp"

#include <cmath>
#include <numbers>

#include "core/common/error.hpp"
#include "core/effects/registry.hpp"

namespace epsqc {

const std::vector<ParamSpec>& BaseParamSpecs() {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // Paper tables 2-4 converted to SI (docs/model.md §3). Bounds are physical limits.
  static const std::vector<ParamSpec> kSpecs = {
      {"J_sw", "kg*m^2", "steering wheel moment of inertia", 0.03, 0, kInf, true},
      {"h_sw", "N*m*s/rad", "steering wheel viscous damping", 0.072, 0, kInf},
      {"k_tb", "N*m/rad", "torsion bar stiffness (2.6 N*m/deg)", 2.6 * 180.0 / std::numbers::pi, 0,
       kInf, true},
      {"J_pg", "kg*m^2", "pinion-gearbox moment of inertia", 0.5, 0, kInf, true},
      {"h_pg", "N*m*s/rad", "pinion-gearbox viscous damping", 0.5, 0, kInf},
      {"r_worm", "m", "worm shaft radius", 0.008, 0, kInf, true},
      {"gamma", "rad", "worm thread lead angle", 0.33161, 0, std::numbers::pi / 2, true},
      {"i", "-", "worm gear ratio", 24.0, 0, kInf, true},
      {"J_em", "kg*m^2", "motor moment of inertia", 7.6e-3, 0, kInf, true},
      {"h_em", "N*m*s/rad", "motor viscous damping", 0.05, 0, kInf},
      {"m_r", "kg", "rack mass (incl. reflected front axle)", 1000.0, 0, kInf, true},
      {"k_r", "N*m/rad", "pinion-rack stiffness (suspension and rack)", 4000.0, 0, kInf, true},
      {"h_r", "N*s/m", "rack viscous damping", 35000.0, 0, kInf},
      {"r", "m/rad", "pinion-rack C-factor (55 mm/rev)", 0.055 / (2 * std::numbers::pi), 0, kInf,
       true},
  };
  return kSpecs;
}

BaseParams MakeBaseParams(std::span<const double> v) {
  BaseParams b{};
  b.J_sw = v[0], b.h_sw = v[1], b.k_tb = v[2], b.J_pg = v[3], b.h_pg = v[4], b.r_worm = v[5];
  b.gamma = v[6], b.i = v[7], b.J_em = v[8], b.h_em = v[9], b.m_r = v[10], b.k_r = v[11];
  b.h_r = v[12], b.r = v[13];
  b.cos_gamma = std::cos(b.gamma);
  b.worm_speed = b.r_worm * b.i / b.cos_gamma;
  b.worm_arm = b.r_worm / b.cos_gamma;
  b.inv_J_sw = 1.0 / b.J_sw;
  b.inv_J_pg = 1.0 / b.J_pg;
  b.inv_m_r = 1.0 / b.m_r;
  b.inv_J_em = 1.0 / b.J_em;
  b.inv_r = 1.0 / b.r;
  return b;
}

Model Model::Paper() {
  nlohmann::json j = {{"parameters", nlohmann::json::object()},
                      {"effects", nlohmann::json::array({{{"type", "lugre_worm"}}})}};
  return FromJson(j, "built-in paper model");
}

Model Model::FromJson(const nlohmann::json& j, const std::string& source,
                      const std::string& where) {
  if (!j.is_object()) throw InputError(source, "field " + where, "must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key != "parameters" && key != "effects") {
      throw InputError(source, "field " + where + "." + key,
                       "unknown key (expected parameters, effects)");
    }
  }
  Model m;
  const auto& specs = BaseParamSpecs();
  for (const ParamSpec& s : specs) m.nominal_.push_back(s.default_value);
  if (j.contains("parameters")) {
    const auto& params = j["parameters"];
    if (!params.is_object()) {
      throw InputError(source, "field " + where + ".parameters", "must be an object");
    }
    for (const auto& [name, value] : params.items()) {
      const std::string field = "field " + where + ".parameters." + name;
      std::size_t k = 0;
      while (k < specs.size() && specs[k].name != name) ++k;
      if (k == specs.size()) {
        std::string known;
        for (const ParamSpec& s : specs) known += (known.empty() ? "" : ", ") + s.name;
        throw InputError(source, field,
                         "unknown base parameter '" + name + "' (known: " + known + ")");
      }
      if (!value.is_number()) {
        throw InputError(source, field, "must be a number, got " + value.dump());
      }
      const double x = value.get<double>();
      const std::string problem = CheckParamValue(specs[k], x);
      if (!problem.empty()) throw InputError(source, field, problem);
      m.nominal_[k] = x;
    }
  }
  if (j.contains("effects")) {
    const auto& effects = j["effects"];
    if (!effects.is_array()) {
      throw InputError(source, "field " + where + ".effects", "must be an array");
    }
    if (effects.size() > kMaxEffects) {
      throw InputError(source, "field " + where + ".effects",
                       "has " + std::to_string(effects.size()) + " effects; at most " +
                           std::to_string(kMaxEffects) + " are allowed in one model");
    }
    for (std::size_t e = 0; e < effects.size(); ++e) {
      EffectConfig config{effects[e], where + ".effects[" + std::to_string(e) + "]", source};
      std::shared_ptr<const Effect> effect = MakeEffect(config);
      for (const ParamSpec& s : effect->params()) m.nominal_.push_back(s.default_value);
      m.effects_.push_back(std::move(effect));
    }
  }
  m.Finish(source, where);
  return m;
}

void Model::Finish(const std::string& source, const std::string& where) {
  param_offset_.clear();
  state_offset_.clear();
  std::size_t p = BaseParamSpecs().size();
  int s = kNumMechanicalStates;
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    const Effect& effect = *effects_[e];
    for (std::size_t other = 0; other < e; ++other) {
      if (effects_[other]->name() == effect.name()) {
        throw InputError(
            source, "field " + where + ".effects[" + std::to_string(e) + "]",
            "duplicate effect name '" + effect.name() + "' (give one of them a \"name\")");
      }
    }
    for (const std::string& needed : effect.requires_effects()) {
      bool found = false;
      for (const auto& other : effects_) found |= other->type() == needed;
      if (!found) {
        throw InputError(source, "field " + where + ".effects[" + std::to_string(e) + "]",
                         "effect " + std::string(effect.type()) + " needs a " + needed +
                             " effect in the same model");
      }
    }
    param_offset_.push_back(p);
    state_offset_.push_back(s);
    p += effect.params().size();
    s += static_cast<int>(EffectStates(effect).size());
  }
  if (s > kMaxStates) {
    throw InputError(source, "field " + where + ".effects",
                     "the model has " + std::to_string(s) + " states; at most " +
                         std::to_string(kMaxStates) + " are supported");
  }
  num_states_ = s;
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    const std::string problem = effects_[e]->CheckInModel(*this);
    if (!problem.empty()) {
      throw InputError(source, "field " + where + ".effects[" + std::to_string(e) + "]", problem);
    }
  }
}

nlohmann::json Model::ToJson() const { return ToJson(nominal_); }

nlohmann::json Model::ToJson(std::span<const double> values) const {
  nlohmann::json params = nlohmann::json::object();
  const auto& specs = BaseParamSpecs();
  for (std::size_t k = 0; k < specs.size(); ++k) params[specs[k].name] = values[k];
  nlohmann::json effects = nlohmann::json::array();
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    effects.push_back(effects_[e]->ToJson(values.data() + param_offset_[e]));
  }
  return {{"parameters", params}, {"effects", effects}};
}

int Model::FindParameter(std::string_view address) const {
  const auto& specs = BaseParamSpecs();
  const std::size_t dot = address.find('.');
  if (dot == std::string_view::npos) {
    for (std::size_t k = 0; k < specs.size(); ++k) {
      if (specs[k].name == address) return static_cast<int>(k);
    }
    return -1;
  }
  const std::string_view effect_name = address.substr(0, dot);
  const std::string_view param = address.substr(dot + 1);
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    if (effects_[e]->name() != effect_name) continue;
    const auto& ps = effects_[e]->params();
    for (std::size_t k = 0; k < ps.size(); ++k) {
      if (ps[k].name == param) return static_cast<int>(param_offset_[e] + k);
    }
  }
  return -1;
}

std::size_t Model::ParameterIndex(std::string_view address, const std::string& source,
                                  const std::string& field) const {
  const int k = FindParameter(address);
  if (k >= 0) return static_cast<std::size_t>(k);
  std::string known;
  for (std::size_t n = 0; n < num_parameters(); ++n) {
    known += (known.empty() ? "" : ", ") + ParameterName(n);
  }
  throw InputError(source, field,
                   "unknown parameter '" + std::string(address) + "' (known: " + known + ")");
}

std::string Model::ParameterName(std::size_t index) const {
  const auto& specs = BaseParamSpecs();
  if (index < specs.size()) return specs[index].name;
  for (std::size_t e = effects_.size(); e-- > 0;) {
    if (index >= param_offset_[e]) {
      return effects_[e]->name() + "." + effects_[e]->params()[index - param_offset_[e]].name;
    }
  }
  return {};
}

const ParamSpec& Model::ParameterSpec(std::size_t index) const {
  const auto& specs = BaseParamSpecs();
  if (index < specs.size()) return specs[index];
  std::size_t e = effects_.size();
  while (e-- > 0 && index < param_offset_[e]) {
  }
  return effects_[e]->params()[index - param_offset_[e]];
}

void Model::SetParameter(std::size_t index, double value) {
  const std::string problem = CheckParamValue(ParameterSpec(index), value);
  if (!problem.empty()) throw InputError("", "parameter " + ParameterName(index), problem);
  nominal_[index] = value;
}

std::string Model::StateName(int index) const {
  static const char* kNames[] = {"theta_sw", "theta_pg", "x_r", "theta_em",
                                 "omega_sw", "omega_pg", "v_r", "omega_em"};
  if (index < kNumMechanicalStates) return kNames[index];
  for (std::size_t e = effects_.size(); e-- > 0;) {
    if (index >= state_offset_[e]) {
      return effects_[e]->name() + "." + EffectStates(*effects_[e])[index - state_offset_[e]].name;
    }
  }
  return "?";
}

std::vector<double> Model::StateScales() const {
  // Angles ~1 rad, rack travel ~ r per rad of pinion, velocities ~1 rad/s: a tolerance `tol`
  // then means tol rad on every angle.
  const double r = nominal_[13];
  std::vector<double> scales = {1.0, 1.0, r, 1.0, 1.0, 1.0, r, 1.0};
  for (const auto& e : effects_) {
    for (const StateSpec& s : EffectStates(*e)) scales.push_back(s.scale);
  }
  return scales;
}

int Model::FindEffect(std::string_view name_or_type) const {
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    if (effects_[e]->name() == name_or_type) return static_cast<int>(e);
  }
  int found = -1;
  for (std::size_t e = 0; e < effects_.size(); ++e) {
    if (effects_[e]->type() == name_or_type) {
      if (found >= 0) return -1;  // ambiguous: several of that type
      found = static_cast<int>(e);
    }
  }
  return found;
}

Model Model::Without(std::string_view name_or_type) const {
  const int e = FindEffect(name_or_type);
  if (e < 0) {
    std::string names;
    for (const auto& effect : effects_) names += (names.empty() ? "" : ", ") + effect->name();
    throw InputError("", "--without " + std::string(name_or_type),
                     "the model has no effect of that name (it has: " +
                         (names.empty() ? std::string("none") : names) + ")");
  }
  Model m = *this;
  const std::size_t begin = param_offset_[e];
  m.nominal_.erase(m.nominal_.begin() + begin,
                   m.nominal_.begin() + begin + effects_[e]->params().size());
  m.effects_.erase(m.effects_.begin() + e);
  m.Finish("", "model");
  return m;
}

Model Model::With(std::shared_ptr<const Effect> effect) const {
  Model m = *this;
  for (const ParamSpec& s : effect->params()) m.nominal_.push_back(s.default_value);
  m.effects_.push_back(std::move(effect));
  m.Finish("", "model");
  return m;
}

}  // namespace epsqc
