#pragma once
// Synthetic measurements for the model-lab tests: a "truth" model (the profile's model plus
// hidden effects or changed parameters) simulated on the profile's tests at 1 kHz, with seeded
// Gaussian noise on the measured channels, as a station would record it.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/effects/registry.hpp"
#include "core/eol/check.hpp"
#include "core/ident/measurements.hpp"
#include "core/sim/simulator.hpp"
#include "core/trace/trace.hpp"

namespace epsqc::testing {

// Noise of the hidden-effect tests: 0.005 N*m on T_tb, 0.0005 rad on theta_sw.
struct StationNoise {
  double T_tb = 0.005;
  double theta_sw = 0.0005;
};

// Whether a check result has a violation of this kind and name.
inline bool HasViolation(const CheckResult& r, ViolationKind kind, const std::string& name) {
  for (const Violation& v : r.violations) {
    if (v.kind == kind && v.name == name) return true;
  }
  return false;
}

// `model` with one more effect, from its JSON description (as in a profile).
inline Model WithEffect(const Model& model, const nlohmann::json& effect) {
  return model.With(std::shared_ptr<const Effect>(MakeEffect({effect, "test effect", ""})));
}

// `model` with base or effect parameter `name` set to `value`.
inline Model WithParameter(Model model, const std::string& name, double value) {
  model.SetParameter(model.ParameterIndex(name), value);
  return model;
}

// The station channels of `truth` simulated on test `test` of `profile` at its sample rate,
// with seeded Gaussian noise added to T_tb and theta_sw (T_in is the clean excitation).
inline Measurement SyntheticMeasurement(const Profile& profile, const Model& truth,
                                        const std::string& test, std::uint64_t seed,
                                        StationNoise noise = {}) {
  const TestSpec& spec = profile.Test(test);
  SimulationOptions options;
  options.tolerance = 1e-9;
  const Trace sim = Simulate(truth, spec.excitation, spec.sample_rate, options);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Trace measured;
  measured.set_meta("test", test);
  measured.set_meta("serial", "SYN-" + std::to_string(seed));
  measured.set_meta("profile", profile.name);
  measured.set_channel("t", sim.channel("t"));
  measured.set_channel("T_in", sim.channel("T_in"));
  std::vector<double> T_tb = sim.channel("T_tb"), theta_sw = sim.channel("theta_sw");
  for (double& v : T_tb) v += noise.T_tb * gauss(rng);
  for (double& v : theta_sw) v += noise.theta_sw * gauss(rng);
  measured.set_channel("T_tb", std::move(T_tb));
  measured.set_channel("theta_sw", std::move(theta_sw));
  return Measurement{test + "-" + std::to_string(seed) + ".csv", test, std::move(measured)};
}

// Both tests of the paper profile (pulse, chirp) of one synthetic unit.
inline std::vector<Measurement> SyntheticUnit(const Profile& profile, const Model& truth,
                                              std::uint64_t seed, StationNoise noise = {}) {
  return {SyntheticMeasurement(profile, truth, "pulse", seed, noise),
          SyntheticMeasurement(profile, truth, "chirp", seed + 1, noise)};
}

// Largest RMS difference over runs and station channels (T_tb, theta_sw) between two sets of
// runs of the same unit, in units of that channel's noise sigma: how far apart two simulations
// are against what a station can see. Non-finite (a diverged run) counts as infinite.
inline double WorstRmsInNoise(const std::vector<Measurement>& a, const std::vector<Measurement>& b,
                              StationNoise noise = {}) {
  double worst = 0;
  for (std::size_t r = 0; r < a.size() && r < b.size(); ++r) {
    for (const auto& [channel, sigma] :
         {std::pair{"T_tb", noise.T_tb}, std::pair{"theta_sw", noise.theta_sw}}) {
      const auto& ya = a[r].trace.channel(channel);
      const auto& yb = b[r].trace.channel(channel);
      double ss = 0;
      for (std::size_t k = 0; k < ya.size(); ++k) ss += (ya[k] - yb[k]) * (ya[k] - yb[k]);
      const double v = std::sqrt(ss / static_cast<double>(ya.size())) / sigma;
      worst = std::max(worst, std::isfinite(v) ? v : INFINITY);
    }
  }
  return worst;
}

// Writes the measurements as CSV files into `dir` (created); returns their paths.
inline std::vector<std::string> WriteMeasurements(const std::vector<Measurement>& runs,
                                                  const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  std::vector<std::string> paths;
  for (const Measurement& m : runs) {
    paths.push_back((dir / m.source).string());
    WriteTraceCsvFile(m.trace, paths.back());
  }
  return paths;
}

}  // namespace epsqc::testing
