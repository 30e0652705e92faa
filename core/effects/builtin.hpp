#pragma once
/// What a built-in effect's file (core/effects/*.cpp) writes its class with: the type name
/// once (kType, used by type(), the instance name and the registry's descriptor); parameters
/// declared once, next to the enum that names them, and read through a typed view; dependency
/// masks built from MechanicalState. Costs nothing at run time: the view is a pointer, an
/// access is p[index] with a compile-time index.
///
///   class RackCoulomb final : public ForceEffect {   // or FrictionModifier, SensorEffect
///    public:
///     static constexpr std::string_view kType = "rack_coulomb";
///     enum Param : int { kF, kVEps, kNumParams };
///     static constexpr ParamTable<Param, kNumParams> kParams = {{
///         {kF, "F", "N", "Coulomb friction force on the rack", 0.0, 0, 1e5},
///         {kVEps, "v_eps", "m/s", "smoothing velocity", 1e-4, 0, 1.0, true},
///     }};
///     static_assert(InOrder(kParams));  // entry k declares index k: list, names cannot drift
///     explicit RackCoulomb(const EffectConfig& c)
///         : ForceEffect(effect_config::InstanceName(c, kType), effect_config::Params(c, kParams))
///         {}
///     std::string_view type() const override { return kType; }
///     unsigned mechanical_dependencies() const override { return Depends(kVr); }
///     void AddForces(const Kinematics& k, const double* p, ...) const override {
///       const ParamView<Param> q(p);
///       f.f_r -= q[kF] * std::tanh(k.v_r / q[kVEps]);
///     }
///   };
///   // The descriptor registry.cpp lists (one line there):
///   extern constinit const EffectType kRackCoulombType = BuiltinEffectType<RackCoulomb>(
///       "Coulomb friction force on the rack", R"({"params": {"F": 40.0}})");

#include <array>
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/effects/registry.hpp"
#include "core/model/model.hpp"

namespace epsqc {

/// One parameter of a built-in effect, as ParamSpec but constexpr, with the index naming it.
template <class Index>
struct ParamDecl {
  Index index{};
  const char* name = nullptr;
  const char* unit = nullptr;
  const char* doc = nullptr;
  double default_value = 0.0;
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  bool lower_open = false;
  bool integer = false;
};

/// A built-in effect's parameter list: entry k declares the parameter of index k.
template <class Index, std::size_t N>
using ParamTable = std::array<ParamDecl<Index>, N>;

/// True if entry k of `table` declares index k and has a name (a missing entry would not).
template <class Index, std::size_t N>
constexpr bool InOrder(const ParamTable<Index, N>& table) {
  for (std::size_t k = 0; k < N; ++k) {
    if (static_cast<std::size_t>(table[k].index) != k || table[k].name == nullptr) return false;
  }
  return true;
}

/// The ParamSpec list of `table`, in index order.
template <class Index, std::size_t N>
std::vector<ParamSpec> ParamSpecs(const ParamTable<Index, N>& table) {
  std::vector<ParamSpec> specs;
  specs.reserve(N);
  for (const ParamDecl<Index>& d : table) {
    specs.push_back(
        {d.name, d.unit, d.doc, d.default_value, d.lower, d.upper, d.lower_open, d.integer});
  }
  return specs;
}

/// An effect's parameter slice `p`, read by its Index enum only (q[kF], not p[0]).
template <class Index>
class ParamView {
 public:
  explicit constexpr ParamView(const double* p) : p_(p) {}
  constexpr double operator[](Index i) const { return p_[static_cast<std::size_t>(i)]; }

 private:
  const double* p_;
};

/// The mechanical_dependencies() mask of the given states: bit s for MechanicalState s.
template <class... States>
constexpr unsigned Depends(States... states) {
  static_assert((std::is_same_v<States, MechanicalState> && ...),
                "Depends() takes MechanicalState values");
  return ((1u << static_cast<unsigned>(states)) | ... | 0u);
}

/// The factory of a built-in effect class E (constructible from an EffectConfig).
template <class E>
std::unique_ptr<Effect> MakeBuiltinEffect(const EffectConfig& c) {
  return std::make_unique<E>(c);
}

/// The registry descriptor of a built-in effect class E: its E::kType, its factory, a one-line
/// summary and an example description without "type" (EffectType::example).
template <class E>
constexpr EffectType BuiltinEffectType(std::string_view summary, std::string_view example) {
  return {E::kType, MakeBuiltinEffect<E>, summary, example};
}

namespace effect_config {
/// Params() of a built-in effect's table.
template <class Index, std::size_t N>
std::vector<ParamSpec> Params(const EffectConfig& c, const ParamTable<Index, N>& table,
                              const std::vector<std::string>& extra_keys = {}) {
  return Params(c, ParamSpecs(table), extra_keys);
}
}  // namespace effect_config

}  // namespace epsqc
