#pragma once
/// Diagnosis: which physical effect (or which drifted base parameter) the model is missing.
///
/// Candidates are every library effect not yet in the profile (sensor effects once per measured
/// channel) and every base parameter (core/ident/screening.hpp). The search runs in stages, all
/// within one wall-clock deadline (DiagnoseOptions::deadline_seconds, default 30 s):
///
///  1. screening: every candidate gets a cheap first look over its whole search box (a coarse
///     design, the cogging orders by linear probes), all in parallel (Screen);
///  2. global fit of the promising ones (up to kFullFits): from each of the best distinct screened
///     points (basins), a bounded local search over the box in the search coordinates (log(p)
///     for magnitudes; in 1-D a scan refined three times on the bracket between the neighbouring
///     design points, robust to a chi2 that jumps (backlash, stick-slip); NLopt's BOBYQA in 2-D, a
///     phase left free to wrap), then Levenberg-Marquardt at the lab's tolerance for the standard
///     errors, with the parameters of earlier lab changes free too (a joint refit: an effect
///     accepted in round 1 cannot keep absorbing part of the next);
///  3. self-check: a decisive best candidate that is not down to the noise is compared with what
///     its own model says the noise should give (chi2 ~ n +- sqrt(2n)) and searched again from
///     every screened point (a structurally right but under-fitted candidate must not read as
///     "unexplained"); if still above, a look-ahead screens the library again on top of it to
///     tell a second library effect (partly_explained) from one outside the library.
///
/// Candidates are ranked by the Bayesian information criterion
///
///   BIC = chi2 + k * ln(n)      (chi2 noise-weighted, k fitted parameters, n residuals)
///
/// so an extra parameter must lower chi2 by ln(n) ~ 10 to pay for itself. Verdict:
///   adequate          the profile's model is within kAdequateRatio of the noise on every trace
///                     and channel, and no candidate lowers BIC decisively;
///   explained         the best candidate is decisive and brings every trace and channel within
///                     kExplainedRatio of the noise;
///   partly_explained  the best candidate is decisive and removes most of the error but not all,
///                     and a second library effect on top of it reaches the noise (or, when the
///                     deadline left no time to look, it removes kPartlyExplainedShare of the
///                     excess): apply it and diagnose again;
///   unexplained       no library candidate explains the data: write an expression effect.
/// When the deadline is reached, the answer is the best found so far with `partial` set and the
/// candidates not tried (or not fully fitted) named.

#include <atomic>
#include <functional>
#include <iosfwd>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/ident/evaluation.hpp"
#include "core/ident/fit.hpp"
#include "core/ident/screening.hpp"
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
/// Candidates that get the full global fit after screening (the best by screened chi2).
inline constexpr int kFullFits = 6;
/// Work budget of one candidate's full fit, in evaluations of the profile model (counted in
/// integrator steps, WorkMeter; the self-check gets twice it).
inline constexpr long kFitWork = 150;
/// Without a look-ahead (deadline), the share of the excess chi2 over the noise a decisive
/// candidate must remove to be reported as partly explaining the data.
inline constexpr double kPartlyExplainedShare = 0.75;

/// How far a candidate got: the full global fit, or only the screening's first look (the
/// deadline or the ranking left it there). Written as "fitted" / "screened".
enum class CandidateStage { kFitted, kScreened };
NLOHMANN_JSON_SERIALIZE_ENUM(CandidateStage, {{CandidateStage::kFitted, "fitted"},
                                              {CandidateStage::kScreened, "screened"}})

struct CandidateOutcome {
  CandidateKind kind = CandidateKind::kEffect;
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
  CandidateStage stage = CandidateStage::kFitted;
  double explained = 0;           ///< share of the profile model's excess chi2 it removes
  /// Self-check: chi2 against what the candidate's own model says the noise gives, in standard
  /// deviations of chi2 under pure noise: z = (chi2 - n) / sqrt(2 n).
  double noise_z = 0;
  std::string evidence;           ///< one sentence a person can check against the compare plots
  /// The wall-clock deadline (not its deterministic work budget) may have cut its fit short:
  /// the diagnosis is then partial, as a rerun on an idle machine may go further.
  bool cut_by_deadline = false;
};

/// A second library effect fitted on top of the best candidate (the look-ahead of stage 3).
struct LookAhead {
  std::string label, channel;
  /// The candidate it was fitted on top of, as named in the summary (the best, or a runner-up
  /// whose pair reaches a lower chi2): "load_dependent_friction", "sensor_gain on theta_sw".
  std::string on_top_of;
  std::map<std::string, double> params;  ///< bare names
  double worst_ratio = 0;                ///< both together, residual / noise
  bool reaches_noise = false;            ///< worst_ratio <= kExplainedRatio
  /// share of what the first leaves over the noise that the pair removes:
  /// (chi2_first - chi2_pair) / (chi2_first - n), in [0, 1]
  double explained_of_rest = 0;
};

/// What a diagnosis concludes; written as its string (interface.md, `epsqc diagnose --json`).
enum class DiagnosisVerdict {
  kAdequate,         ///< "adequate": the profile's model explains the data within the noise
  kExplained,        ///< "explained": a candidate (or a pair) brings the residual to the noise
  kPartlyExplained,  ///< "partly_explained": a decisive candidate explains part of it
  kUnexplained,      ///< "unexplained": no candidate removes a significant part
  kUndetermined,     ///< "undetermined": the deadline came before the profile's model ran
};
NLOHMANN_JSON_SERIALIZE_ENUM(DiagnosisVerdict,
                             {{DiagnosisVerdict::kAdequate, "adequate"},
                              {DiagnosisVerdict::kExplained, "explained"},
                              {DiagnosisVerdict::kPartlyExplained, "partly_explained"},
                              {DiagnosisVerdict::kUnexplained, "unexplained"},
                              {DiagnosisVerdict::kUndetermined, "undetermined"}})
/// "adequate", "explained", ...: the string the JSON carries.
std::string ToString(DiagnosisVerdict verdict);
std::ostream& operator<<(std::ostream& out, DiagnosisVerdict verdict);

struct Diagnosis {
  DiagnosisVerdict verdict = DiagnosisVerdict::kUndetermined;
  std::string summary;  ///< one sentence
  std::map<std::string, double> noise;
  Deviations baseline;
  double baseline_worst_ratio = 0;
  double baseline_chi2 = 0, baseline_bic = 0;
  std::size_t residuals = 0;
  std::vector<CandidateOutcome> candidates;  ///< best first (ok ones by BIC, then the others)
  int evaluations = 0;                       ///< model evaluations spent
  bool partial = false;                      ///< the deadline stopped the search
  std::vector<std::string> not_tried;        ///< candidates the deadline left out, and how far
  double elapsed_seconds = 0;                ///< wall clock
  double deadline_seconds = 0;               ///< the deadline it ran under
  std::optional<LookAhead> look_ahead;       ///< partly_explained: what else is missing
};

struct DiagnoseProgress {
  int done = 0, total = 0;
  std::string last;  ///< label of the candidate just finished
  std::string best;  ///< best so far, in words
  std::string stage;  ///< "screening", "fitting", "self-check"
};

/// Longest deadline a caller may ask for (CLI and HTTP): no input makes a diagnosis run longer.
inline constexpr double kMaxDiagnoseDeadline = 600.0;

struct DiagnoseOptions {
  int threads = 0;                                        ///< 0: all hardware threads
  double deadline_seconds = 30.0;  ///< whole diagnosis, wall clock, in (0, kMaxDiagnoseDeadline]
  bool parameters = true;                                 ///< also try every base parameter
  std::function<void(const DiagnoseProgress&)> progress;  ///< called after each candidate
  /// Optional stop flag (not owned): once set, every simulation of the diagnosis stops with
  /// Cancelled, which its stages treat as their deadline; the result is then partial and its
  /// caller throws it away. How a running lab job is cancelled.
  const std::atomic<bool>* cancel = nullptr;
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
