#pragma once
/// Diagnosis: which physical effect (or which drifted base parameter) the model is missing.
///
/// Candidates are every library effect not yet in the profile (sensor effects once per measured
/// channel) and every base parameter. Each is fitted to all given traces by bounded
/// Levenberg-Marquardt (core/lab/fit.hpp) from start values found in the data (a search over a
/// grid of magnitudes; the cogging order N from the residual's order spectrum against motor
/// angle), then ranked by the Bayesian information criterion
///
///   BIC = chi2 + k * ln(n)      (chi2 noise-weighted, k fitted parameters, n residuals)
///
/// so an extra parameter must lower chi2 by ln(n) ~ 10 to pay for itself. Verdict:
///   adequate     the profile's model is within kAdequateRatio of the noise on every trace and
///                channel, and no candidate lowers BIC decisively (by more than kDecisiveBic and
///                kMaterialChi2Fraction of chi2);
///   explained    the best candidate brings every trace and channel within kExplainedRatio of
///                the noise;
///   unexplained  none does (the output says how far the best gets).

#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/lab/evaluation.hpp"
#include "core/lab/fit.hpp"
#include "core/lab/history.hpp"

namespace epsqc {

/// Residual RMS / noise below which a trace's channel counts as "down to the noise". The ratio
/// of pure noise scatters by ~1/sqrt(2n) (1.6 % at 2000 samples) plus the noise estimate's own
/// error (~1-2 %), so 1.10 is far outside chance while a missing effect of one noise level RMS
/// already shows as sqrt(2) = 1.41.
inline constexpr double kAdequateRatio = 1.10;
inline constexpr double kExplainedRatio = 1.25;
/// A BIC drop larger than this is decisive evidence (Kass & Raftery: > 10).
inline constexpr double kDecisiveBic = 10.0;
/// ...and it must also be material: at least this fraction of the profile model's chi2 (2 %,
/// i.e. 1 % of the residual RMS). The residual of a model with stick-slip or a dead zone depends
/// non-smoothly on its parameters, so a tiny change of any parameter can flip it onto a slightly
/// better branch and "win" by a few tens of BIC units without meaning anything physical.
inline constexpr double kMaterialChi2Fraction = 0.02;

struct CandidateOutcome {
  std::string kind;              ///< "effect" or "parameter"
  std::string label;             ///< effect type ("rack_backlash") or parameter name ("h_pg")
  std::string instance;          ///< effect instance name in the model (effects only)
  std::string channel;           ///< sensed channel of a sensor effect, else ""
  Model model = Model::Paper();  ///< the profile's model with the candidate, fitted values nominal
  FitResult fit;
  std::vector<std::string> free;  ///< fitted parameter addresses
  std::vector<double> original;   ///< their values in the profile (an added effect: defaults)
  /// Parameters of earlier lab changes refitted together with this candidate (LabParameters).
  std::vector<std::string> refitted;
  std::map<std::string, double> discrete;  ///< searched discrete values, e.g. {"N": 6}
  Deviations after;
  double worst_ratio = 0;         ///< largest residual/noise over traces and channels after the fit
  double bic = 0, delta_bic = 0;  ///< BIC, and BIC minus the profile model's BIC
  bool ok = false;                ///< fit ran and every fitted parameter is identifiable
  std::string evidence;           ///< one sentence a person can check against the compare plots
};

struct Diagnosis {
  std::string verdict;  ///< "adequate", "explained" or "unexplained"
  std::string summary;  ///< one sentence
  std::map<std::string, double> noise;
  Deviations baseline;
  double baseline_worst_ratio = 0;
  double baseline_chi2 = 0, baseline_bic = 0;
  std::size_t residuals = 0;
  std::vector<CandidateOutcome> candidates;  ///< best first (ok ones by BIC, then the others)
  int evaluations = 0;                       ///< model evaluations spent
};

struct DiagnoseProgress {
  int done = 0, total = 0;
  std::string last;  ///< label of the candidate just finished
  std::string best;  ///< best so far, in words
};

struct DiagnoseOptions {
  int threads = 0;                                        ///< 0: all hardware threads
  bool parameters = true;                                 ///< also try every base parameter
  std::function<void(const DiagnoseProgress&)> progress;  ///< called after each candidate
};

/// Diagnoses the profile's model against the measurements (see the file comment). Numerical
/// trouble in a candidate is that candidate's reported outcome, never an exception; an input
/// problem (a channel whose noise cannot be estimated) throws InputError.
Diagnosis Diagnose(const Profile& profile, const std::vector<Measurement>& runs,
                   const DiagnoseOptions& options = {});

/// True if the candidate lowers BIC decisively: by more than max(kDecisiveBic,
/// kMaterialChi2Fraction * chi2 of the profile model). Only such a candidate is applied.
bool IsDecisive(const Diagnosis& d, const CandidateOutcome& o);

/// Largest residual/noise over the runs and channels of a Deviations.
double WorstRatio(const Deviations& d);

/// JSON of interface.md (`verdict`, `noise`, `baseline`, `candidates` best first, each with
/// kind, effect, params, after, evidence) plus standard errors, BIC and warnings.
nlohmann::json DiagnosisToJson(const Diagnosis& d);

/// The change a candidate makes, in words, e.g. "added rack_backlash (b = 0.00098 rad)".
std::string CandidateChange(const CandidateOutcome& o);

/// Applies a candidate: the profile's model becomes the candidate's fitted model, and the change
/// is recorded in the profile's model history with the errors before and after.
void ApplyCandidate(Profile& profile, const Diagnosis& d, const CandidateOutcome& o,
                    const std::vector<Measurement>& runs);

/// Text summary for a terminal.
std::string DiagnosisText(const Diagnosis& d);

}  // namespace epsqc
