#pragma once
/// Excitations: the assist torque T_in(t) [N*m] at the motor shaft (docs/model.md §5).
///
///   pulse    T_in = amplitude for t_on <= t < t_on + width, else 0
///   chirp    T_in = amplitude * sin(2*pi * (a*t) * t)          (paper eq. 7, taken literally)
///   measured T_in = the trace's own T_in channel, linearly interpolated
///
/// T_in is smooth on segments between breakpoints (pulse edges, measured samples). Integrators
/// never step across a breakpoint and evaluate T_in with the formula of the segment they are in,
/// so a stage at the end of a segment sees the left limit (the paper's fixed-step RK4 does not,
/// which costs it accuracy at the pulse edges).

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace epsqc {

class Excitation {
 public:
  enum class Type { kPulse, kChirp, kMeasured };

  static Excitation Pulse(double amplitude, double t_on, double width, double duration);
  static Excitation Chirp(double amplitude, double a, double duration);
  /// T_in samples on strictly increasing times t (at least 2); duration = t.back() - t.front()
  /// and time is shifted so the excitation starts at t = 0.
  static Excitation Measured(std::vector<double> t, std::vector<double> T_in);

  /// Parses {"type": "pulse"|"chirp"|"measured", ...}; defaults of docs/model.md §5 for missing
  /// keys. `measured` needs the trace, so FromJson accepts it only as a declaration (use
  /// Measured() with the data). Throws InputError naming the field.
  static Excitation FromJson(const nlohmann::json& j, const std::string& source,
                             const std::string& where);
  nlohmann::json ToJson() const;

  Type type() const { return type_; }
  std::string type_name() const;
  double duration() const { return duration_; }
  double amplitude() const { return amplitude_; }

  /// Breakpoints in (0, duration): where T_in or its slope jumps. Segment k is
  /// [breakpoint k-1, breakpoint k] with breakpoint -1 = 0 and breakpoint n = duration.
  const std::vector<double>& breakpoints() const { return breakpoints_; }
  std::size_t num_segments() const { return breakpoints_.size() + 1; }
  /// Segment index containing t, right-continuous (a breakpoint belongs to the segment it
  /// starts). O(1) for pulse/chirp, O(log n) for measured.
  std::size_t SegmentAt(double t) const;

  /// T_in [N*m] by the formula of `segment` (valid on its closed interval).
  double Torque(double t, std::size_t segment) const {
    switch (type_) {
      case Type::kPulse:
        return segment == 1 ? amplitude_ : 0.0;
      case Type::kChirp:
        return ChirpTorque(t);
      case Type::kMeasured:
        return MeasuredTorque(t, segment);
    }
    return 0.0;
  }
  /// dT_in/dt [N*m/s] by the formula of `segment`.
  double TorqueRate(double t, std::size_t segment) const;
  /// T_in at t, right-continuous (the value a sampled output shows).
  double Torque(double t) const { return Torque(t, SegmentAt(t)); }

 private:
  double ChirpTorque(double t) const;
  double MeasuredTorque(double t, std::size_t segment) const;

  Type type_ = Type::kPulse;
  double amplitude_ = 0.1, t_on_ = 0.1, width_ = 0.5, a_ = 0.9, duration_ = 2.0;
  std::vector<double> breakpoints_;
  std::shared_ptr<const std::vector<double>> t_, T_in_;  // measured only
};

}  // namespace epsqc
