#pragma once
/// The candidates of a diagnosis and their cheap first look (screening).
///
/// A candidate is a library effect the profile's model does not have yet (a sensor effect once
/// per measured channel) or a base parameter that may have drifted. Each has a documented search
/// box (SearchDim: a plausible physical range, searched in log(p) for magnitudes that span
/// decades, periodically for a phase). Screening evaluates every candidate on a coarse design
/// over its box, all candidates in parallel, and ranks them by the chi2 they reach:
///
///   1-D candidates    a log grid over the box, then one parabolic step in log(p) through the
///                     best grid point and its neighbours;
///   base parameters   the factors 0.5, 0.75, 1.33, 2 of the profile value, then the parabola;
///   motor_cogging     every order N = 1..max_order probed at two small amplitudes (a sin and
///                     a cos probe each; the response is near linear in (A cos phi, A sin phi)
///                     there), each probe predicting (A, phi); every order then simulated at
///                     the predicted phases at 1x and 3x the predicted amplitude (the scan),
///                     the orders ranked by what the scan reaches and by the probes in turn,
///                     the best 2k each given a 12-phase scan and an amplitude scan (0.5..4x),
///                     and the best k by then a short bounded local search (BOBYQA in log A and
///                     phi) from its best point; the orders' work spread over the threads;
///                     when that leaves cogging short of the noise, a phase continuation
///                     (every order's phase found over the first 25 % of the runs, where its
///                     well is wide, and followed by LM as the horizon grows to the whole test);
///   sensor_gain       closed form: the measured channel is (1 + gain) * y + offset, linear in
///                     (gain, offset), so the least-squares values need no simulation.
///
/// The chi2 is noise-weighted (core/ident/fit.hpp), so `explained` = (chi2_0 - chi2) / (chi2_0 - n)
/// is the share of the model's excess over the noise that the candidate removes. Screening is
/// the first stage of the EOL check's probable causes of a failed unit (FindProbableCauses,
/// bounded by a number of model evaluations) and of Diagnose (core/lab/diagnose.hpp), which
/// fits only the promising candidates fully.

#include <chrono>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/ident/fit.hpp"

namespace epsqc {

/// One free parameter of a candidate as the search sees it.
struct SearchDim {
  std::string name;       ///< bare name within the effect ("b"), or a base parameter ("h_pg")
  double lo = 0, hi = 1;  ///< search box [its unit], inside the parameter's bounds
  bool log = false;       ///< searched in log(p): a positive magnitude spanning decades
  bool periodic = false;  ///< an angle: [lo, hi) wraps (the cogging phase)
  double scale = 1;       ///< typical magnitude: the local fit's finite-difference step
};

/// The search box of a dead zone's width (rack_backlash.b [rad] of pinion angle, the gap's total
/// width; log-scaled): its candidate's, and the one a dead zone accepted before is searched in
/// again under a later candidate (core/lab/diagnose.cpp).
SearchDim DeadZoneWidthDim();

/// What a candidate of the diagnosis or of a probable-cause search is: a library effect the
/// model lacks, or a base parameter off its profile value. Written as "effect" / "parameter".
enum class CandidateKind { kEffect, kParameter };
NLOHMANN_JSON_SERIALIZE_ENUM(CandidateKind, {{CandidateKind::kEffect, "effect"},
                                             {CandidateKind::kParameter, "parameter"}})
/// "effect" or "parameter".
inline const char* ToString(CandidateKind kind) {
  return kind == CandidateKind::kEffect ? "effect" : "parameter";
}

/// What a candidate is before it is fitted.
struct CandidateSpec {
  CandidateKind kind = CandidateKind::kEffect;
  std::string label;      ///< effect type or base parameter name
  std::string channel;    ///< sensed channel of a sensor effect, else ""
  nlohmann::json effect;  ///< effects: the JSON description, parameters at their defaults
  std::vector<SearchDim> dims;
  std::vector<std::vector<double>> design;  ///< screening points (a value per dim)
  bool search_orders = false;  ///< motor_cogging: order N searched by linear probes first
  bool linear_gain = false;    ///< sensor_gain: closed-form least squares
  /// A group of parameters moved together (the worm gear's friction level): the one dim is a
  /// factor [-] on the profile's value of each of these addresses (the candidate's `free`
  /// parameters), 1 at the profile.
  std::vector<std::string> scaled;
  std::string Name() const { return label + (channel.empty() ? "" : "@" + channel); }
};

/// Every candidate for the profile's model and these measurements (see the file comment).
/// `parameters` adds the base parameters.
/// `extra_parameters` (addresses such as "lugre_worm.F_C") are candidates too, searched like the
/// base parameters (factors 0.2..5 of the profile's value). `friction_level` adds the worm
/// gear's friction level when the model has a lugre_worm: its F_C and F_S scaled by one factor
/// (factors 0.2..5, searched like a parameter), labelled "<instance>.friction_level"
/// (kFrictionLevel): a worse worm gear raises both.
std::vector<CandidateSpec> BuildCandidates(const Profile& profile,
                                           const std::vector<Measurement>& runs,
                                           const std::map<std::string, double>& noise,
                                           bool parameters,
                                           const std::vector<std::string>& extra_parameters = {},
                                           bool friction_level = false);

/// The label suffix of the worm gear's friction level candidate ("lugre_worm.friction_level").
inline constexpr std::string_view kFrictionLevel = "friction_level";

/// The candidate's model (the profile's, with the effect added at its defaults), the addresses
/// of its free parameters and their indices. `instance` gets the added effect's name.
Model CandidateModel(const CandidateSpec& spec, const Model& base, std::string& instance,
                     std::vector<std::string>& addresses, std::vector<FreeParameter>& free);

/// A screened point of one candidate.
struct ScreenPoint {
  std::vector<double> values;  ///< a value per SearchDim
  int order = 0;               ///< motor_cogging: the order N, else 0
  double chi2 = 0;
  /// chi2 over the first kEarlyHorizon of every run (ChiSquareWithin), from the same simulation
  double early_chi2 = std::numeric_limits<double>::infinity();
};

/// The share of each run over which a point's early chi2 is taken. Over the first fifth of the
/// paper's tests (0.4 s of the pulse, 2 s of the chirp) a dead zone of any width up to 5 mrad
/// has a smooth, single-minimum chi2 whose minimum lies within ~1 % of the width's value over
/// the whole test; the whole test's chi2 is rough on a 0.2 % scale (docs/model-lab.md).
inline constexpr double kEarlyHorizon = 0.2;

struct ScreenedCandidate {
  CandidateSpec spec;
  std::string instance;                ///< effect instance name in the candidate model
  std::vector<std::string> addresses;  ///< full addresses of the free parameters
  std::vector<ScreenPoint> points;     ///< every finite point evaluated, best first
  double chi2 = 0;                     ///< best point's chi2 (infinity: nothing finite)
  double explained = 0;                ///< (chi2_0 - chi2) / (chi2_0 - n), clamped to [0, 1]
  double early_chi2 = 0;         ///< the best point's early chi2 over all points (kEarlyHorizon)
  double early_explained = 0;    ///< the same share over the first kEarlyHorizon of the runs
  bool screened = false;         ///< false: the deadline came first
  bool cut_by_deadline = false;  ///< the deadline stopped its screening part-way (partial)
  std::string problem;           ///< why no finite point (every point diverged), else ""
  int evaluations = 0;
};

struct Screening {
  double baseline_chi2 = 0;                   ///< the profile model's chi2
  std::size_t residuals = 0;                  ///< n
  double baseline_early_chi2 = 0;             ///< over the first kEarlyHorizon of every run
  std::size_t early_residuals = 0;            ///< residuals in that part
  std::vector<ScreenedCandidate> candidates;  ///< screened ones by chi2, then the others
  bool partial = false;                       ///< the deadline stopped it
  int evaluations = 0;
};

struct ScreenOptions {
  int threads = 0;         ///< 0: all hardware threads
  bool parameters = true;  ///< also the base parameters
  int max_cogging_order = 48;
  /// Amplitudes [N*m] of the linear probes of every order, each a (sin, cos) pair and a
  /// predicted (A, phi). The small one stays linear under the worm's stiction; the larger one
  /// sees past it.
  std::vector<double> cogging_probes = {1e-4, 1e-3};
  int cogging_orders_refined = 10;  ///< k: best orders given a local search each (2k: the scans)
  /// simulations of each such search (2x: the best 4); 0: no scan and no search, the best
  /// orders by the probes at their predicted point and 1/3 and 3x its amplitude
  int cogging_refine_evaluations = 10;
  /// While cogging removes > 80 % of the excess but leaves > 1.2 n, refine the next orders too
  bool cogging_extend = true;
  /// When the search leaves cogging removing > 50 % of the excess but > 1.05^2 n, the phase
  /// continuation over growing horizons of the runs (every order, the best 8 to the whole test)
  bool cogging_continuation = true;
  std::vector<std::string> extra_parameters;  ///< more parameter candidates (BuildCandidates)
  bool friction_level = false;  ///< the worm gear's friction level too (BuildCandidates)
  /// Only these candidates (CandidateSpec::Name()), if any: the look-ahead's order search of a
  /// cogging torque again on top of a held second effect (core/lab/diagnose.cpp)
  std::vector<std::string> only;
  /// Addresses the diagnosis refits together with each candidate (the effects accepted in
  /// earlier rounds). Every screened point's chi2 is then the one left after the best linear
  /// readjustment of these (the residual projected off the span of their sensitivities at the
  /// profile's point, one simulation each): a candidate that explains the data only once an
  /// accepted effect gives back what it stood in for (a load-dependent friction under a rack
  /// friction fitted alone) is ranked by what the joint fit will reach, not by the little it
  /// adds on top. The sensor_gain closed form solves for the readjustment with its gain and
  /// offset.
  std::vector<std::string> joint;
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  SimulationOptions simulation = ScreeningSimulationOptions();
};

/// The most model evaluations Screen spends on `spec` under `options` (its design and the
/// parabolic step; for motor_cogging the probes and the predicted points of the line's order
/// search, cogging_refine_evaluations = 0); 0 for the closed-form sensor_gain; -1 when it is not
/// bounded in advance (the diagnosis's cogging order search, which extends while unresolved).
int ScreeningEvaluations(const CandidateSpec& spec, const ScreenOptions& options);

/// Screens every candidate (see the file comment). Never throws for numerical trouble or the
/// deadline (a candidate not reached is `screened = false`, and `partial` is set); InputError
/// if a channel's noise cannot be estimated.
Screening Screen(const Profile& profile, const std::vector<Measurement>& runs,
                 const std::map<std::string, double>& noise, const ScreenOptions& options = {});

/// chi2 of a candidate at one point in its search dims (order > 0 sets the cogging order).
/// With `early`, also the chi2 over the first `horizon` of every run (ChiSquareWithin).
double CandidateChi2(const ResidualFunction& f, const Model& model,
                     const std::vector<FreeParameter>& free, const std::vector<double>& values,
                     std::size_t order_index, int order, double* early = nullptr,
                     double horizon = kEarlyHorizon);

/// chi2 of a candidate over the first `horizon` of every run only (the simulations stop there).
double CandidateChi2Within(const ResidualFunction& f, const Model& model,
                           const std::vector<FreeParameter>& free,
                           const std::vector<double>& values, std::size_t order_index, int order,
                           double horizon);

/// A probable cause of a unit's deviation from its benchmark: an effect the unit has that the
/// profile's model lacks, or a parameter of the unit off its profile value.
struct ProbableCause {
  CandidateKind kind = CandidateKind::kEffect;
  std::string label;                     ///< effect type or parameter address
  std::string channel;                   ///< sensor effects: the channel
  std::map<std::string, double> params;  ///< fitted values by bare name (cogging: N too), SI
  std::map<std::string, std::string> units;
  double explained = 0;       ///< share of the deviation (chi2 excess over the noise) it removes
  double residual_ratio = 0;  ///< residual RMS / noise with it, pooled over the channels
  std::string description;    ///< e.g. "rack_coulomb (F = 52.1 N) explains 97 % of the deviation"
  /// What it is in the line's words ("rack friction", "worm friction Coulomb friction force");
  /// set by the end-of-line check (core/eol/check.cpp), empty when there is nothing to add.
  std::string physics;
};

/// The wall-clock guard of a probable-cause search [s]: about 10x what the default work bound
/// takes on the paper profile's pulse and chirp together on one core. It only stops a search that
/// overran it (a machine far slower or far more loaded than the line's); it never decides a
/// normal answer.
inline constexpr double kDefaultCauseGuardSeconds = 10.0;

/// Model evaluations of a probable-cause search when the profile sets none
/// (`probable_causes.max_evaluations`, Profile::cause_max_evaluations). An evaluation simulates
/// every trace of the search once.
inline constexpr int kDefaultCauseEvaluations = 250;

/// Whether a cause is the worm gear's friction level (label "<instance>.friction_level", params
/// factor, F_C and F_S).
inline bool IsFrictionLevel(const ProbableCause& cause) {
  const std::string_view label = cause.label;
  const std::size_t n = kFrictionLevel.size();
  return cause.kind == CandidateKind::kParameter && label.size() > n + 1 &&
         label.substr(label.size() - n) == kFrictionLevel && label[label.size() - n - 1] == '.';
}

struct ProbableCauseOptions {
  /// Wall-clock guard of the whole search [s]: a search still running then stops, and is
  /// `partial`. Not what bounds a normal search (max_evaluations does); <= 0: the default.
  double guard_seconds = kDefaultCauseGuardSeconds;
  int max_evaluations = kDefaultCauseEvaluations;  ///< the work bound (model evaluations)
  int keep = 3;                 ///< at most this many causes
  double min_explained = 0.25;  ///< a cause must remove at least this share of the deviation
  int refine = 4;               ///< at most this many screened candidates refined
  /// [s] the screening simulates the first this of every trace (the whole of a shorter one):
  /// the paper profile's whole pulse and its chirp up to 5.4 Hz, a fifth of the chirp's cost
  double screen_seconds = 3.0;
  int threads = 1;  ///< the answer does not depend on them
  std::vector<std::string> extra_parameters;  ///< e.g. the test's banded parameters
};

/// How a FindProbableCauses search went: how much of its work bound it used, how far it got,
/// and whether the wall-clock guard stopped it (`partial`: then a cause it names was chosen
/// from what it reached, and the true one may not have been).
struct ProbableCauseSearch {
  bool partial = false;  ///< the guard fired before the search was done
  int candidates = 0;    ///< effects, parameters and groups in the library for this unit
  int screened = 0;      ///< of those, screened (the work bound may leave some out)
  int refined = 0;       ///< the best screened ones refined on the whole traces
  int evaluations = 0;       ///< model evaluations spent (each simulates every trace once)
  int max_evaluations = 0;   ///< the work bound they were allowed
  double guard_seconds = 0;  ///< the wall-clock guard it ran under
  double seconds = 0;        ///< wall-clock time of the search (not in any JSON)
};

/// The top causes of a unit's deviation from the profile's model over `runs` (one or more
/// measured traces of the unit, of any tests of the profile: their chi2 are summed), best
/// first, in two stages bounded by options.max_evaluations:
///
///   screening   every candidate (BuildCandidates with the worm gear's friction level) on its
///               design over the first screen_seconds of every trace, all in parallel;
///   refinement  the best `refine` of them that explain min_explained of that, on the whole
///               traces: the screened point again, then golden section (one dim) or a short
///               Levenberg-Marquardt (several), sensor_gain in closed form.
///
/// The work split is fixed before anything runs (each candidate's allotment: its design and
/// parabolic step, ScreeningEvaluations; each refinement's: 1 + 10 or 1 + 8), and every
/// candidate's work is its own, so the causes and the evaluation count are the same at any
/// thread count and machine load; only the guard depends on the clock. Empty when nothing
/// explains a material share (or the unit is at the noise: then one evaluation only). Never
/// throws for numerical trouble or the guard. `search`, if given, receives how it went.
std::vector<ProbableCause> FindProbableCauses(const Profile& profile,
                                              const std::vector<Measurement>& runs,
                                              const ProbableCauseOptions& options = {},
                                              ProbableCauseSearch* search = nullptr);

nlohmann::json ProbableCausesToJson(const std::vector<ProbableCause>& causes);

/// {"evaluations", "max_evaluations", "partial", "candidates", "screened", "refined",
/// "guard_s"}: how a search went, without its wall-clock time (reproducible).
nlohmann::json ProbableCauseSearchToJson(const ProbableCauseSearch& search);

/// What a check's message says of how the search went, "" for a search that screened every
/// candidate within its bound: "[search stopped by its 10 s time guard after 120 of 250 model
/// evaluations: 11 of 21 candidates screened]" (partial), or "[250 of 250 model evaluations:
/// 18 of 21 candidates screened]" (a bound too small for the library).
std::string ProbableCauseSearchNote(const ProbableCauseSearch& search);

}  // namespace epsqc
