#pragma once
/// `epsqc compare`: where the profile's model fails on measured traces, as numbers.
///
/// The model (nominal parameters) is simulated at every measured trace's sample times
/// (Evaluator); the residual r = measured - model of every compared channel (T_tb, theta_sw, ...)
/// is summarised (RMS, largest deviation and its time, NRMSE fit, r / noise) and searched for
/// the signatures of core/lab/signatures.hpp, each against the model quantity the physics acts
/// on: pinion and rack velocity (omega_pg, v_r) and motor angle i * theta_pg from the model's own
/// output, the chirp's instantaneous frequency from the excitation. Nothing here reads files or
/// knows about HTML; the CLI and the report renderer (server/report) take the CompareReport.

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/ident/evaluation.hpp"
#include "core/ident/measurements.hpp"
#include "core/lab/signatures.hpp"
#include "core/model/profile.hpp"

namespace epsqc {

struct CompareOptions {
  double window = 0.05;         ///< [s] length of the worst-residual windows
  std::size_t top_windows = 5;  ///< how many of them
  VelocitySignatureOptions velocity;
  int max_order = 30;  ///< highest motor order of the order spectrum
  ChirpOptions chirp;
  std::size_t max_lag = 20;        ///< [samples] autocorrelation / cross-correlation lags
  std::size_t loop_points = 2000;  ///< decimation of the hysteresis loop for plots
  SimulationOptions simulation = LabSimulationOptions();  ///< of the model run (its deadline)
};

/// One compared channel of one trace.
struct ChannelComparison {
  std::string channel;  ///< e.g. "T_tb"
  std::string unit;     ///< SI unit of the channel, e.g. "N*m"
  ChannelDeviation deviation;
  std::vector<ResidualWindow> worst_windows;
  VelocitySignature vs_omega_pg;       ///< residual against model pinion velocity [rad/s]
  VelocitySignature vs_v_r;            ///< residual against model rack velocity [m/s]
  OrderSpectrum motor_orders;          ///< residual against motor angle i * theta_pg (model)
  Whiteness whiteness;                 ///< of the residual; cross-correlation with T_in
  std::optional<ChirpResponse> chirp;  ///< chirp tests only
};

/// One measured trace against the model.
struct TraceComparison {
  std::string source;      ///< file name
  std::string test;        ///< profile test
  std::string excitation;  ///< its type: pulse, chirp, measured
  Trace measured;          ///< as checked (SI)
  Trace model;             ///< model output at the same times (all model channels)
  std::vector<ChannelComparison> channels;
  /// T_tb [N*m] against theta_sw [rad]; area [J] on all samples.
  HysteresisLoop loop_measured, loop_model;
};

struct CompareReport {
  std::string profile;                  ///< profile name
  std::vector<std::string> effects;     ///< effect names of the profile's model
  double gear_ratio = 0;                ///< base parameter i [-] (motor angle = i * theta_pg)
  std::map<std::string, double> noise;  ///< per channel, pooled over traces (EstimateNoise)
  std::map<std::string, ChannelDeviation> pooled;  ///< per channel, over all traces
  std::vector<TraceComparison> traces;             ///< in the order given
};

/// Compares the profile's model (nominal parameters) with checked measurements (at least one;
/// see CheckMeasurement). Throws NumericalError if a simulation diverges.
CompareReport RunCompare(const Profile& profile, const std::vector<Measurement>& runs,
                         const CompareOptions& options = {});

/// The report as JSON (schema "epsqc.compare/1", SI units, documented in docs/model-lab.md):
///
///   {"schema": "epsqc.compare/1", "profile": ..., "effects": [...], "gear_ratio": 24,
///    "noise": {"T_tb": ..., "theta_sw": ...},
///    "pooled": {"T_tb": {"samples", "rms", "max_abs", "fit_percent", "noise", "ratio"}, ...},
///    "traces": [{"source", "test", "excitation", "samples", "duration",
///                "channels": {"T_tb": {"unit", "samples", "rms", "max_abs", "t_max",
///                                      "fit_percent", "noise", "ratio",
///                                      "worst_windows": [{"t_start", "t_end", "rms"}],
///                                      "velocity": {"omega_pg": {...}, "v_r": {...}},
///                                      "motor_orders": {...}, "whiteness": {...},
///                                      "chirp": {...} | null}, ...},
///                "hysteresis": {"x": "theta_sw", "y": "T_tb", "unit": "J",
///                               "area_measured", "area_model"}}]}
///
/// Raw series (traces, loop points) are not in it: they belong to the HTML report.
nlohmann::json CompareToJson(const CompareReport& report);

/// A readable summary for a terminal: one table of deviations per trace and the signatures
/// that matter, in plain text, lines below 100 columns.
std::string CompareToText(const CompareReport& report);

}  // namespace epsqc
