#pragma once
/// The one explicit table of effect types by name (Drake's simulator_config_functions style: no
/// static-initialisation registration). Adding a built-in effect = one file in core/effects/
/// (ending with its EffectType descriptor, see core/effects/builtin.hpp) and one entry in the
/// table of registry.cpp.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/effects/effect.hpp"

namespace epsqc {

/// The JSON description of one effect and where it came from, for error messages.
struct EffectConfig {
  const nlohmann::json& json;  ///< {"type": ..., "name"?: ..., "params"?: {...}, ...}
  std::string where;           ///< field path, e.g. "model.effects[2]"
  std::string source;          ///< file name, may be empty
};

using EffectFactory = std::unique_ptr<Effect> (*)(const EffectConfig&);

struct EffectType {
  std::string_view name;
  EffectFactory make;
  std::string_view summary;  ///< one line, for `--help` and docs
  /// A typical instance's JSON description without its "type" (e.g. {"params": {"b": 0.01}}),
  /// with nonzero amplitudes: what tests that mean "every effect" build (ExampleJson()).
  std::string_view example;
};

/// All effect types, alphabetical.
const std::vector<EffectType>& EffectTypes();

/// The example of `type` as a whole description: its `example` with "type" set.
nlohmann::json ExampleJson(const EffectType& type);

/// Builds an effect from its JSON description; throws InputError naming the field for an
/// unknown type (listing the known ones), an unknown parameter or option, or a bad value.
std::unique_ptr<Effect> MakeEffect(const EffectConfig& config);

/// Helpers for effect factories (core/effects/*.cpp).
namespace effect_config {
/// The instance name: "name" if given (an identifier), else the type.
std::string InstanceName(const EffectConfig& c, std::string_view type);
/// Copies `specs` with default values replaced by "params" and bounds narrowed by "bounds";
/// rejects unknown keys of `allowed_keys` plus type/name/params/bounds.
std::vector<ParamSpec> Params(const EffectConfig& c, std::vector<ParamSpec> specs,
                              const std::vector<std::string>& extra_keys = {});
/// A string option with a default, e.g. "channel".
std::string StringOption(const EffectConfig& c, const std::string& key,
                         const std::string& fallback);
/// InputError for field `where.key`.
[[noreturn]] void Fail(const EffectConfig& c, const std::string& field, const std::string& what);
}  // namespace effect_config

}  // namespace epsqc
