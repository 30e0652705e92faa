/// Sensor effects: what a station measures differs from the model's channel.
///
///   sensor_delay: measured(t) = model(t - tau) for t >= tau, 0 before        tau [s]
///   sensor_gain:  measured = (1 + gain) * model + offset       gain [-], offset [channel unit]
///
/// Both act on one channel ("channel", default "T_tb"). On one channel, delays add up and
/// gains are applied in profile order after the delay.

#include <nlohmann/json.hpp>

#include "core/effects/registry.hpp"
#include "core/model/units.hpp"

namespace epsqc {
namespace {

std::string SensedChannel(const EffectConfig& c) {
  std::string channel = effect_config::StringOption(c, "channel", "T_tb");
  if (FindChannel(channel) == nullptr || channel == "t") {
    effect_config::Fail(c, "channel", "unknown channel '" + channel + "'");
  }
  return channel;
}

// What both sensors share: the channel they act on, which is kept in their JSON.
class SensorEffect : public Effect {
 public:
  std::string_view sensed_channel() const override { return channel_; }
  unsigned mechanical_dependencies() const override { return 0u; }
  bool adds_forces() const override { return false; }
  nlohmann::json ToJson(const double* p) const override {
    nlohmann::json j = Effect::ToJson(p);
    j["channel"] = channel_;
    return j;
  }

 protected:
  SensorEffect(const EffectConfig& c, std::string_view type, std::vector<ParamSpec> params)
      : Effect(effect_config::InstanceName(c, type),
               effect_config::Params(c, std::move(params), {"channel"})),
        channel_(SensedChannel(c)) {}

 private:
  std::string channel_;
};

class SensorDelayEffect final : public SensorEffect {
 public:
  explicit SensorDelayEffect(const EffectConfig& c)
      : SensorEffect(c, "sensor_delay", {{"tau", "s", "measurement delay", 0.0, 0, 1.0}}) {}
  std::string_view type() const override { return "sensor_delay"; }
  double SensorDelay(const double* p) const override { return p[0]; }
};

class SensorGainEffect final : public SensorEffect {
 public:
  explicit SensorGainEffect(const EffectConfig& c)
      : SensorEffect(c, "sensor_gain",
                     {{"gain", "-", "relative gain error", 0.0, -0.9, 10.0},
                      {"offset", "SI", "offset in the channel's SI unit", 0.0, -1e6, 1e6}}) {}
  std::string_view type() const override { return "sensor_gain"; }
  double SensorMeasure(double model_value, const double* p) const override {
    return (1.0 + p[0]) * model_value + p[1];
  }
};

}  // namespace

std::unique_ptr<Effect> MakeSensorDelay(const EffectConfig& c) {
  return std::make_unique<SensorDelayEffect>(c);
}
std::unique_ptr<Effect> MakeSensorGain(const EffectConfig& c) {
  return std::make_unique<SensorGainEffect>(c);
}

}  // namespace epsqc
