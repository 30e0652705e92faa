/// Sensor effects: what a station measures differs from the model's channel.
///
///   sensor_delay: measured(t) = model(t - tau) for t >= tau, 0 before        tau [s]
///   sensor_gain:  measured = (1 + gain) * model + offset       gain [-], offset [channel unit]
///
/// Both act on one channel ("channel", default "T_tb"). On one channel, delays add up and
/// gains are applied in profile order after the delay.

#include <nlohmann/json.hpp>

#include "core/effects/builtin.hpp"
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
class ChannelSensor : public SensorEffect {
 public:
  std::string_view sensed_channel() const override { return channel_; }
  nlohmann::json ToJson(const double* p) const override {
    nlohmann::json j = Effect::ToJson(p);
    j["channel"] = channel_;
    return j;
  }

 protected:
  template <class Index, std::size_t N>
  ChannelSensor(const EffectConfig& c, std::string_view type, const ParamTable<Index, N>& params)
      : SensorEffect(effect_config::InstanceName(c, type),
                     effect_config::Params(c, params, {"channel"})),
        channel_(SensedChannel(c)) {}

 private:
  std::string channel_;
};

class SensorDelayEffect final : public ChannelSensor {
 public:
  static constexpr std::string_view kType = "sensor_delay";
  enum Param : int { kTau, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kTau, "tau", "s", "measurement delay", 0.0, 0, 1.0},
  }};
  static_assert(InOrder(kParams));

  explicit SensorDelayEffect(const EffectConfig& c) : ChannelSensor(c, kType, kParams) {}
  std::string_view type() const override { return kType; }
  double SensorDelay(const double* p) const override { return ParamView<Param>(p)[kTau]; }
};

class SensorGainEffect final : public ChannelSensor {
 public:
  static constexpr std::string_view kType = "sensor_gain";
  enum Param : int { kGain, kOffset, kNumParams };
  static constexpr ParamTable<Param, kNumParams> kParams = {{
      {kGain, "gain", "-", "relative gain error", 0.0, -0.9, 10.0},
      {kOffset, "offset", "SI", "offset in the channel's SI unit", 0.0, -1e6, 1e6},
  }};
  static_assert(InOrder(kParams));

  explicit SensorGainEffect(const EffectConfig& c) : ChannelSensor(c, kType, kParams) {}
  std::string_view type() const override { return kType; }
  double SensorMeasure(double model_value, const double* p) const override {
    const ParamView<Param> q(p);
    return (1.0 + q[kGain]) * model_value + q[kOffset];
  }
};

}  // namespace

extern constinit const EffectType kSensorDelayType = BuiltinEffectType<SensorDelayEffect>(
    "a measured channel lags the model by tau", R"({"params": {"tau": 0.005}, "channel": "T_tb"})");
extern constinit const EffectType kSensorGainType = BuiltinEffectType<SensorGainEffect>(
    "a measured channel has gain and offset errors",
    R"({"params": {"gain": 0.02, "offset": 0.001}, "channel": "theta_sw"})");

}  // namespace epsqc
