#pragma once
/// The SP-EPS model: the nominal 4-DOF system of docs/model.md §2-3 plus a list of effects (§7).
///
///   M q'' + D q' + K q = Q,   q = (theta_sw, theta_pg, x_r, theta_em)
///
/// A Model is a value: its structure (base parameter table, effects) is immutable once built and
/// shared between copies; its nominal parameter values form one flat vector, base parameters
/// first, then each effect's in effect order. Every parameter is addressed by one name: a bare
/// base name ("h_pg") or EFFECT.PARAM ("rack_backlash.b"), so fitting code reads and writes any
/// of them through ParameterIndex().

#include <cstddef>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/effects/effect.hpp"

namespace epsqc {

/// Mechanical states: q then q' (docs/model.md §1). Effect states follow from index 8.
enum MechanicalState : int {
  kThetaSw,
  kThetaPg,
  kXr,
  kThetaEm,
  kOmegaSw,
  kOmegaPg,
  kVr,
  kOmegaEm,
  kNumMechanicalStates
};

/// Upper bound on the state dimension, so integrator workspaces live on the stack.
inline constexpr int kMaxStates = 32;
/// Effects in one model, and the length and parameters of one expression effect: a profile
/// or a draft from the network cannot make one right-hand-side call arbitrarily expensive.
inline constexpr std::size_t kMaxEffects = 16;
inline constexpr std::size_t kMaxExpressionLength = 1000;  ///< [characters]
inline constexpr std::size_t kMaxExpressionParams = 16;

/// The base parameters of docs/model.md §3 with the paper's values as defaults, in BaseParams
/// order.
const std::vector<ParamSpec>& BaseParamSpecs();

/// Builds BaseParams (with derived cos(gamma)) from the first BaseParamSpecs().size() entries.
BaseParams MakeBaseParams(std::span<const double> values);

class Model {
 public:
  /// The paper's model: default base parameters and lugre_worm with the paper's values.
  static Model Paper();

  /// Parses {"parameters": {...}, "effects": [...]}; missing base parameters take the paper's
  /// values. Throws InputError naming `source` and the field path (prefix `where`).
  static Model FromJson(const nlohmann::json& j, const std::string& source,
                        const std::string& where = "model");
  /// JSON of the model with the given parameter values (nominal by default).
  nlohmann::json ToJson() const;
  nlohmann::json ToJson(std::span<const double> values) const;

  /// Nominal parameter values (SI).
  const std::vector<double>& nominal() const { return nominal_; }
  std::size_t num_parameters() const { return nominal_.size(); }
  /// Index of a parameter by address, or -1.
  int FindParameter(std::string_view address) const;
  /// Index of a parameter; throws InputError(source, field, "unknown parameter ... (known: ...)").
  std::size_t ParameterIndex(std::string_view address, const std::string& source = "",
                             const std::string& field = "") const;
  /// Address ("h_pg", "rack_backlash.b") and declaration of parameter `index`.
  std::string ParameterName(std::size_t index) const;
  const ParamSpec& ParameterSpec(std::size_t index) const;
  /// Sets a nominal value, checking its bounds (throws InputError naming the parameter).
  void SetParameter(std::size_t index, double value);

  const std::vector<std::shared_ptr<const Effect>>& effects() const { return effects_; }
  /// Offset of effect e's parameters in the parameter vector and of its states in the state
  /// vector.
  std::size_t param_offset(std::size_t e) const { return param_offset_[e]; }
  int state_offset(std::size_t e) const { return state_offset_[e]; }
  int num_states() const { return num_states_; }
  /// "theta_sw", ..., "omega_em", then "EFFECT.STATE" (e.g. "lugre_worm.z").
  std::string StateName(int index) const;
  /// Typical magnitude of each state, for error control.
  std::vector<double> StateScales() const;

  /// Index of the effect with that instance name, or else the only one of that type; -1 if none.
  int FindEffect(std::string_view name_or_type) const;
  /// The model without that effect (by instance name or type); throws InputError if absent.
  Model Without(std::string_view name_or_type) const;
  /// The model with one more effect; throws InputError on a duplicate name or missing
  /// prerequisite.
  Model With(std::shared_ptr<const Effect> effect) const;

 private:
  Model() = default;
  void Finish(const std::string& source, const std::string& where);

  std::vector<std::shared_ptr<const Effect>> effects_;
  std::vector<double> nominal_;
  std::vector<std::size_t> param_offset_;
  std::vector<int> state_offset_;
  int num_states_ = kNumMechanicalStates;
};

}  // namespace epsqc
