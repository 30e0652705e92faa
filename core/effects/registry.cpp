#include "core/effects/registry.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

#include "core/common/error.hpp"

namespace epsqc {

// The built-in effect types: one line per file of core/effects/, naming the descriptor
// (type name, factory, summary, example) defined at the end of that file (constant-initialised:
// no initialisation order to mind). Alphabetical by type name (effects_test checks).
#define EPSQC_BUILTIN_EFFECT_TYPES(X) \
  X(kColumnCoulombType)               \
  X(kExpressionType)                  \
  X(kLoadDependentFrictionType)       \
  X(kLugreWormType)                   \
  X(kMotorCoggingType)                \
  X(kRackBacklashType)                \
  X(kRackCoulombType)                 \
  X(kSensorDelayType)                 \
  X(kSensorGainType)

#define EPSQC_DECLARE_EFFECT_TYPE(descriptor) extern const EffectType descriptor;
EPSQC_BUILTIN_EFFECT_TYPES(EPSQC_DECLARE_EFFECT_TYPE)
#undef EPSQC_DECLARE_EFFECT_TYPE

const std::vector<EffectType>& EffectTypes() {
#define EPSQC_LIST_EFFECT_TYPE(descriptor) descriptor,
  static const std::vector<EffectType> kTypes = {
      EPSQC_BUILTIN_EFFECT_TYPES(EPSQC_LIST_EFFECT_TYPE)};
#undef EPSQC_LIST_EFFECT_TYPE
  return kTypes;
}

nlohmann::json ExampleJson(const EffectType& type) {
  nlohmann::json j = nlohmann::json::parse(type.example);
  j["type"] = std::string(type.name);
  return j;
}

std::unique_ptr<Effect> MakeEffect(const EffectConfig& config) {
  if (!config.json.is_object()) {
    throw InputError(config.source, "field " + config.where, "an effect must be a JSON object");
  }
  if (!config.json.contains("type") || !config.json["type"].is_string()) {
    throw InputError(config.source, "field " + config.where + ".type",
                     "missing effect type (a string)");
  }
  const std::string type = config.json["type"].get<std::string>();
  for (const EffectType& t : EffectTypes()) {
    if (t.name == type) return t.make(config);
  }
  std::string known;
  for (const EffectType& t : EffectTypes())
    known += (known.empty() ? "" : ", ") + std::string(t.name);
  throw InputError(config.source, "field " + config.where + ".type",
                   "unknown effect '" + type + "' (known: " + known + ")");
}

std::string CheckParamValue(const ParamSpec& spec, double value) {
  std::ostringstream out;
  out.precision(10);
  if (!std::isfinite(value)) {
    out << "must be a finite number, got " << value;
  } else if (spec.lower_open && !(value > spec.lower)) {
    out << "must be > " << spec.lower << ", got " << value;
  } else if (value < spec.lower) {
    out << "must be >= " << spec.lower << ", got " << value;
  } else if (value > spec.upper) {
    out << "must be <= " << spec.upper << ", got " << value;
  } else if (spec.integer && value != std::round(value)) {
    out << "must be a whole number, got " << value;
  }
  return out.str();
}

std::vector<StateSpec> EffectStates(const Effect& effect) {
  const ForceEffect* f = effect.force();
  return f != nullptr ? f->states() : std::vector<StateSpec>{};
}

std::vector<std::string> EffectOutputChannels(const Effect& effect) {
  const ForceEffect* f = effect.force();
  return f != nullptr ? f->output_channels() : std::vector<std::string>{};
}

std::string_view SensedChannel(const Effect& effect) {
  const SensorEffect* s = effect.sensor();
  return s != nullptr ? s->sensed_channel() : std::string_view{};
}

nlohmann::json Effect::ToJson(const double* p) const {
  nlohmann::json j;
  j["type"] = std::string(type());
  if (name() != type()) j["name"] = name();
  nlohmann::json params = nlohmann::json::object();
  for (std::size_t i = 0; i < params_.size(); ++i) params[params_[i].name] = p[i];
  j["params"] = params;
  return j;
}

namespace effect_config {

void Fail(const EffectConfig& c, const std::string& field, const std::string& what) {
  throw InputError(c.source, "field " + c.where + "." + field, what);
}

std::string InstanceName(const EffectConfig& c, std::string_view type) {
  if (!c.json.contains("name")) return std::string(type);
  if (!c.json["name"].is_string()) Fail(c, "name", "must be a string");
  const std::string name = c.json["name"].get<std::string>();
  const bool ok = !name.empty() && !std::isdigit(static_cast<unsigned char>(name[0])) &&
                  std::all_of(name.begin(), name.end(), [](char ch) {
                    return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_';
                  });
  if (!ok) Fail(c, "name", "must be an identifier (letters, digits, _), got '" + name + "'");
  return name;
}

namespace {
double NumberAt(const EffectConfig& c, const nlohmann::json& v, const std::string& field) {
  if (!v.is_number()) Fail(c, field, "must be a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x)) Fail(c, field, "must be finite");
  return x;
}
}  // namespace

std::vector<ParamSpec> Params(const EffectConfig& c, std::vector<ParamSpec> specs,
                              const std::vector<std::string>& extra_keys) {
  // Keys of the effect object itself.
  for (const auto& [key, value] : c.json.items()) {
    static const std::vector<std::string> kCommon = {"type", "name", "params", "bounds"};
    if (std::find(kCommon.begin(), kCommon.end(), key) == kCommon.end() &&
        std::find(extra_keys.begin(), extra_keys.end(), key) == extra_keys.end()) {
      Fail(c, key, "unknown key for effect " + c.json["type"].get<std::string>());
    }
  }
  auto find = [&](const std::string& name, const std::string& field) -> ParamSpec& {
    for (ParamSpec& s : specs) {
      if (s.name == name) return s;
    }
    std::string known;
    for (const ParamSpec& s : specs) known += (known.empty() ? "" : ", ") + s.name;
    Fail(c, field,
         "unknown parameter '" + name + "' of effect " + c.json["type"].get<std::string>() +
             " (known: " + (known.empty() ? "none" : known) + ")");
  };
  if (c.json.contains("bounds")) {
    if (!c.json["bounds"].is_object()) Fail(c, "bounds", "must be an object");
    for (const auto& [name, range] : c.json["bounds"].items()) {
      const std::string field = "bounds." + name;
      ParamSpec& s = find(name, field);
      if (!range.is_array() || range.size() != 2) Fail(c, field, "must be [lower, upper]");
      const double lo = NumberAt(c, range[0], field + "[0]");
      const double hi = NumberAt(c, range[1], field + "[1]");
      if (!(lo <= hi)) Fail(c, field, "lower bound exceeds upper bound");
      // Built-in bounds are physical limits: a user may narrow them, not widen them.
      s.lower = std::max(s.lower, lo);
      s.upper = std::min(s.upper, hi);
      if (s.lower > s.upper) Fail(c, field, "bounds outside the parameter's physical range");
    }
  }
  if (c.json.contains("params")) {
    if (!c.json["params"].is_object()) Fail(c, "params", "must be an object");
    for (const auto& [name, value] : c.json["params"].items()) {
      const std::string field = "params." + name;
      ParamSpec& s = find(name, field);
      s.default_value = NumberAt(c, value, field);
      const std::string problem = CheckParamValue(s, s.default_value);
      if (!problem.empty()) Fail(c, field, problem);
    }
  }
  for (const ParamSpec& s : specs) {
    const std::string problem = CheckParamValue(s, s.default_value);
    if (!problem.empty()) Fail(c, "params." + s.name, problem);
  }
  return specs;
}

std::string StringOption(const EffectConfig& c, const std::string& key,
                         const std::string& fallback) {
  if (!c.json.contains(key)) return fallback;
  if (!c.json[key].is_string()) Fail(c, key, "must be a string");
  return c.json[key].get<std::string>();
}

}  // namespace effect_config
}  // namespace epsqc
