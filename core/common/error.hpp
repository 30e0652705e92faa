#pragma once
/// Error types of epsqc. Exceptions are thrown where a problem is found and caught only at the
/// outer boundary (CLI main, HTTP handler), which maps them to exit codes / status codes.

#include <stdexcept>
#include <string>

namespace epsqc {

/// Bad input a user can fix: names the source (file or document), the place in it (line and
/// column, or a JSON field path) and what is wrong. The CLI prints `what()` on one line and
/// exits 2.
class InputError : public std::runtime_error {
 public:
  /// @param source   file name or document name, e.g. "profiles/x.json"; may be empty.
  /// @param location "line 12, column 3 (T_tb)" or "field model.parameters.J_sw"; may be empty.
  /// @param problem  what is wrong, with the offending value, e.g. "must be > 0, got -1".
  InputError(std::string source, std::string location, std::string problem)
      : std::runtime_error(Format(source, location, problem)),
        source_(std::move(source)),
        location_(std::move(location)),
        problem_(std::move(problem)) {}

  const std::string& source() const { return source_; }
  const std::string& location() const { return location_; }
  const std::string& problem() const { return problem_; }

  /// The same error attributed to another source (e.g. a profile's file name, once known).
  InputError WithSource(const std::string& source) const {
    return InputError(source, location_, problem_);
  }

 private:
  static std::string Format(const std::string& source, const std::string& location,
                            const std::string& problem) {
    std::string out;
    if (!source.empty()) out += source + ": ";
    if (!location.empty()) out += location + ": ";
    return out + problem;
  }
  std::string source_, location_, problem_;
};

/// Numerical trouble in a simulation or a fit (divergence, step-size collapse): the run stops
/// and no output is produced. `time()` is the simulated time [s] where it happened.
class NumericalError : public std::runtime_error {
 public:
  NumericalError(double time, std::string state, const std::string& message)
      : std::runtime_error(message), time_(time), state_(std::move(state)) {}
  double time() const { return time_; }
  /// Name of the offending state (e.g. "omega_pg", "lugre_worm.z"), or empty.
  const std::string& state() const { return state_; }

 private:
  double time_;
  std::string state_;
};

/// A piece of work ran past its deadline (SimulationOptions::deadline, a diagnosis's
/// --deadline): not numerical trouble and not bad input. Whoever set the deadline catches it and
/// reports what was finished before it ("partial").
class DeadlineExceeded : public std::runtime_error {
 public:
  explicit DeadlineExceeded(const std::string& what) : std::runtime_error(what) {}
};

/// Somebody stopped the piece of work (SimulationOptions::cancel: a lab job cancelled over HTTP,
/// the daemon stopping). A kind of DeadlineExceeded, so every search unwinds from it as from its
/// deadline; the one who cancelled throws the partial result away.
class Cancelled : public DeadlineExceeded {
 public:
  explicit Cancelled(const std::string& what) : DeadlineExceeded(what) {}
};

/// A piece of work used up its deterministic work budget (SimulationOptions::work). A kind of
/// DeadlineExceeded, so whatever stops at a deadline stops here too; unlike it, where it stops
/// does not depend on the machine's load.
class WorkBudgetExceeded : public DeadlineExceeded {
 public:
  explicit WorkBudgetExceeded(const std::string& what) : DeadlineExceeded(what) {}
};

}  // namespace epsqc
