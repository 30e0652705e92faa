#pragma once
/// The model against measurements: simulate a model (with any parameter values) on every
/// measured trace's test at that trace's sample times, and the residual statistics built on it.
///
/// residual = measured - model, per channel, on the measured samples. The noise level of each
/// channel is estimated from the measured data alone (EstimateNoise), so "the model explains the
/// data down to the noise" means: residual RMS / noise ~ 1.

#include <map>
#include <span>
#include <string>
#include <vector>

#include "core/ident/measurements.hpp"
#include "core/sim/simulator.hpp"

namespace epsqc {

/// Simulation settings of the lab: the accurate integrator at a tolerance well below any sensor
/// noise (1e-8 of a radian) but cheaper than the reference-grade default.
SimulationOptions LabSimulationOptions();

/// Simulation settings of a screening or a global search, where only chi2 values are compared
/// (no finite differences): 1e-7, whose error (~1e-6 rad) is far below a station's noise
/// (5e-4 rad) and which takes about a third of the steps of 1e-8 on a chirp.
SimulationOptions ScreeningSimulationOptions();

/// Simulates one model on a fixed set of measurements. Thread-safe: Simulate() is const and each
/// call owns its runs, so candidates can be evaluated in parallel on one Evaluator.
class Evaluator {
 public:
  Evaluator(const Model& model, const Profile& profile, const std::vector<Measurement>& runs,
            SimulationOptions options = LabSimulationOptions());
  const Model& model() const { return model_; }
  const std::vector<Measurement>& runs() const { return *runs_; }
  /// Model output (sensor effects applied) at each run's sample times, one Trace per run, in run
  /// order. Throws NumericalError when a simulation diverges.
  /// horizon < 1: only the samples with t <= horizon * (the run's last sample time), so the
  /// simulation stops there (the traces are that much shorter).
  std::vector<Trace> Simulate(std::span<const double> params, double horizon = 1.0) const;

 private:
  Model model_;
  const std::vector<Measurement>* runs_;
  std::vector<Excitation> excitations_;
  std::vector<std::vector<double>> sample_times_;
  SimulationOptions options_;
};

/// White measurement noise standard deviation of a uniformly sampled signal, estimated from the
/// data alone: the 4th-order difference d_k = y_k - 4y_{k+1} + 6y_{k+2} - 4y_{k+3} + y_{k+4}
/// removes a smooth signal (its contribution is h^4 y'''' ~ 1e-12 * (2 pi f)^4 * A at 1 kHz) and
/// multiplies white noise variance by C(8,4) = 70; a median (x 1.4826 for a Gaussian) makes it
/// robust to the few samples at kinks (pulse edges, stick-slip). Returns 0 for < 20 samples.
double EstimateNoise(std::span<const double> y);

/// Noise per compared channel, pooled over runs (the median of all runs' differences).
std::map<std::string, double> EstimateNoise(const std::vector<Measurement>& runs);

/// Deviation of the model from the measurement on one channel (over one run or pooled).
struct ChannelDeviation {
  std::size_t samples = 0;
  double rms = 0;          ///< RMS of measured - model [channel unit, SI]
  double max_abs = 0;      ///< largest |measured - model|
  double t_max = 0;        ///< time of the largest deviation [s] (per run only)
  double fit_percent = 0;  ///< NRMSE fit: 100 * (1 - ||y - y_model|| / ||y - mean(y)||)
  double noise = 0;        ///< estimated noise level of the channel (EstimateNoise)
  double ratio = 0;        ///< rms / noise (1 means: down to the noise)
};

/// Deviation statistics of every compared channel, per run and pooled over runs.
struct Deviations {
  std::vector<std::map<std::string, ChannelDeviation>> per_run;
  std::map<std::string, ChannelDeviation> pooled;
};

Deviations ComputeDeviations(const std::vector<Measurement>& runs,
                             const std::vector<Trace>& model_outputs,
                             const std::map<std::string, double>& noise);

}  // namespace epsqc
