#include "core/model/excitation.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/common/error.hpp"

namespace epsqc {

Excitation Excitation::Pulse(double amplitude, double t_on, double width, double duration) {
  Excitation e;
  e.type_ = Type::kPulse;
  e.amplitude_ = amplitude;
  e.t_on_ = t_on;
  e.width_ = width;
  e.duration_ = duration;
  // Segments: [0, t_on] off, [t_on, t_on+width] on, [t_on+width, duration] off. Edges outside
  // (0, duration) are kept so that segment 1 is always "on"; integration simply ends earlier.
  e.breakpoints_ = {t_on, t_on + width};
  return e;
}

Excitation Excitation::Chirp(double amplitude, double a, double duration) {
  Excitation e;
  e.type_ = Type::kChirp;
  e.amplitude_ = amplitude;
  e.a_ = a;
  e.duration_ = duration;
  return e;
}

Excitation Excitation::Measured(std::vector<double> t, std::vector<double> T_in) {
  Excitation e;
  e.type_ = Type::kMeasured;
  const double t0 = t.front();
  for (double& x : t) x -= t0;
  e.duration_ = t.back();
  e.breakpoints_.assign(t.begin() + 1, t.end() - 1);
  e.amplitude_ = 0.0;
  for (double x : T_in) e.amplitude_ = std::max(e.amplitude_, std::abs(x));
  e.t_ = std::make_shared<const std::vector<double>>(std::move(t));
  e.T_in_ = std::make_shared<const std::vector<double>>(std::move(T_in));
  return e;
}

namespace {
double Number(const nlohmann::json& j, const char* key, double fallback, const std::string& source,
              const std::string& where, bool positive) {
  if (!j.contains(key)) return fallback;
  const auto& v = j[key];
  const std::string field = "field " + where + "." + key;
  if (!v.is_number()) throw InputError(source, field, "must be a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x)) throw InputError(source, field, "must be finite");
  if (positive && !(x > 0)) throw InputError(source, field, "must be > 0, got " + v.dump());
  if (!positive && x < 0) throw InputError(source, field, "must be >= 0, got " + v.dump());
  return x;
}
}  // namespace

Excitation Excitation::FromJson(const nlohmann::json& j, const std::string& source,
                                const std::string& where) {
  if (!j.is_object()) throw InputError(source, "field " + where, "must be a JSON object");
  if (!j.contains("type") || !j["type"].is_string()) {
    throw InputError(source, "field " + where + ".type",
                     "missing excitation type (pulse, chirp or measured)");
  }
  const std::string type = j["type"].get<std::string>();
  auto check_keys = [&](std::initializer_list<const char*> keys) {
    for (const auto& item : j.items()) {
      const std::string& key = item.key();
      if (key == "type") continue;
      if (std::none_of(keys.begin(), keys.end(), [&](const char* k) { return key == k; })) {
        throw InputError(source, "field " + where + "." + key,
                         "unknown key for a " + type + " excitation");
      }
    }
  };
  auto amplitude = [&] {
    if (!j.contains("amplitude")) return 0.1;
    const auto& v = j["amplitude"];
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      throw InputError(source, "field " + where + ".amplitude", "must be a finite number");
    }
    return v.get<double>();
  };
  if (type == "pulse") {
    check_keys({"amplitude", "t_on", "width", "duration"});
    return Pulse(amplitude(), Number(j, "t_on", 0.1, source, where, false),
                 Number(j, "width", 0.5, source, where, true),
                 Number(j, "duration", 2.0, source, where, true));
  }
  if (type == "chirp") {
    check_keys({"amplitude", "a", "duration"});
    return Chirp(amplitude(), Number(j, "a", 0.9, source, where, true),
                 Number(j, "duration", 10.0, source, where, true));
  }
  if (type == "measured") {
    check_keys({"duration"});
    Excitation e;
    e.type_ = Type::kMeasured;
    e.duration_ = Number(j, "duration", 0.0, source, where, false);
    return e;
  }
  throw InputError(source, "field " + where + ".type",
                   "unknown excitation type '" + type + "' (known: pulse, chirp, measured)");
}

nlohmann::json Excitation::ToJson() const {
  switch (type_) {
    case Type::kPulse:
      return {{"type", "pulse"},
              {"amplitude", amplitude_},
              {"t_on", t_on_},
              {"width", width_},
              {"duration", duration_}};
    case Type::kChirp:
      return {{"type", "chirp"}, {"amplitude", amplitude_}, {"a", a_}, {"duration", duration_}};
    case Type::kMeasured:
      return {{"type", "measured"}, {"duration", duration_}};
  }
  return {};
}

std::string Excitation::type_name() const {
  switch (type_) {
    case Type::kPulse:
      return "pulse";
    case Type::kChirp:
      return "chirp";
    case Type::kMeasured:
      return "measured";
  }
  return "?";
}

std::size_t Excitation::SegmentAt(double t) const {
  switch (type_) {
    case Type::kPulse:
      return t < t_on_ ? 0 : (t < t_on_ + width_ ? 1 : 2);
    case Type::kChirp:
      return 0;
    case Type::kMeasured:
      return static_cast<std::size_t>(
          std::upper_bound(breakpoints_.begin(), breakpoints_.end(), t) - breakpoints_.begin());
  }
  return 0;
}

double Excitation::ChirpTorque(double t) const {
  // Paper eq. 7 with f(t) = a*t: the phase is 2*pi*a*t^2 (instantaneous frequency 2*a*t).
  return amplitude_ * std::sin(2.0 * std::numbers::pi * (a_ * t) * t);
}

double Excitation::TorqueRate(double t, std::size_t segment) const {
  switch (type_) {
    case Type::kPulse:
      return 0.0;
    case Type::kChirp: {
      // d/dt [A sin(2 pi a t^2)] = A cos(2 pi a t^2) * 4 pi a t.
      const double phase = 2.0 * std::numbers::pi * a_ * t * t;
      return amplitude_ * std::cos(phase) * 4.0 * std::numbers::pi * a_ * t;
    }
    case Type::kMeasured: {
      if (!t_) return 0.0;
      const std::size_t k = std::min(segment, t_->size() - 2);
      return ((*T_in_)[k + 1] - (*T_in_)[k]) / ((*t_)[k + 1] - (*t_)[k]);
    }
  }
  return 0.0;
}

double Excitation::MeasuredTorque(double t, std::size_t segment) const {
  if (!t_) return 0.0;
  const std::vector<double>& ts = *t_;
  const std::vector<double>& ys = *T_in_;
  const std::size_t k = std::min(segment, ts.size() - 2);
  const double s = (t - ts[k]) / (ts[k + 1] - ts[k]);
  return ys[k] + s * (ys[k + 1] - ys[k]);
}

}  // namespace epsqc
