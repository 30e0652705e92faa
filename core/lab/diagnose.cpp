#include "core/lab/diagnose.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <nlopt.hpp>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/effects/registry.hpp"
#include "core/ident/screening.hpp"
#include "core/lab/compare.hpp"
#include "core/lab/history.hpp"

namespace epsqc {

double WorstRatio(const Deviations& d) {
  double worst = 0;
  for (const auto& run : d.per_run) {
    for (const auto& [c, dev] : run) worst = std::max(worst, dev.ratio);
  }
  return worst;
}

namespace {

std::string FormatValue(const FittedParameter& p) {
  std::string s = p.name + " = " + FormatNumber(p.value, 3);
  if (p.identifiable && std::isfinite(p.std_error) && p.std_error > 0) {
    s += " ± " + FormatNumber(p.std_error, 2);
  }
  return s + " " + p.unit;
}

std::string RatioChange(const Deviations& before, const Deviations& after) {
  std::string s;
  for (const auto& [c, d] : before.pooled) {
    const auto it = after.pooled.find(c);
    if (it == after.pooled.end()) continue;
    s += (s.empty() ? "" : ", ") + c + " " + FormatNumber(d.ratio, 3) + "x -> " +
         FormatNumber(it->second.ratio, 3) + "x";
  }
  return s;
}

// What the profile model's residual shows that points at this candidate, from the compare
// signatures (docs/model-lab.md), as a clause a person can check against the compare report.
std::string SignatureClause(const CandidateOutcome& o, const CompareReport* report) {
  if (report == nullptr) return "";
  // The channel comparison with the most significant value of `score`, over traces.
  auto strongest = [&](auto score, const TraceComparison** trace) {
    const ChannelComparison* best = nullptr;
    double best_score = 0;
    for (const TraceComparison& tc : report->traces) {
      for (const ChannelComparison& cc : tc.channels) {
        const double v = score(cc);
        if (std::isfinite(v) && v > best_score) {
          best_score = v;
          best = &cc;
          *trace = &tc;
        }
      }
    }
    return best;
  };
  const TraceComparison* tc = nullptr;
  const std::string& type = o.label;
  if (type == "column_coulomb" || type == "rack_coulomb" || type == "lugre_worm") {
    const bool rack = type == "rack_coulomb";
    const ChannelComparison* cc = strongest(
        [&](const ChannelComparison& c) {
          return std::abs(rack ? c.vs_v_r.step_z : c.vs_omega_pg.step_z);
        },
        &tc);
    if (cc == nullptr) return "";
    const VelocitySignature& v = rack ? cc->vs_v_r : cc->vs_omega_pg;
    return "the " + cc->channel + " residual of " + tc->source + " steps by " +
           FormatNumber(v.step_in_noise, 2) + " noise levels across " +
           (rack ? "v_r" : "omega_pg") + " = 0 (z = " + FormatNumber(v.step_z, 2) +
           "), the mark of Coulomb-like friction";
  }
  if (type == "rack_backlash") {
    const ChannelComparison* cc = strongest(
        [](const ChannelComparison& c) {
          return c.vs_omega_pg.burst_fraction < 0.5 ? c.vs_omega_pg.burst_ratio : 0.0;
        },
        &tc);
    if (cc == nullptr) return "";
    return "the " + cc->channel + " residual of " + tc->source + " is " +
           FormatNumber(cc->vs_omega_pg.burst_ratio, 3) + "x larger just after the " +
           std::to_string(cc->vs_omega_pg.reversals) +
           " pinion velocity reversals than elsewhere, the mark of a dead zone";
  }
  if (type == "motor_cogging") {
    const ChannelComparison* cc = strongest(
        [](const ChannelComparison& c) {
          return c.motor_orders.peak_order > 0 && !c.motor_orders.amplitude.empty()
                     ? c.motor_orders.amplitude[c.motor_orders.peak_order - 1] / c.deviation.noise
                     : 0.0;
        },
        &tc);
    if (cc == nullptr) return "";
    return "the " + cc->channel + " residual of " + tc->source + " peaks at motor order " +
           std::to_string(cc->motor_orders.peak_order) + " over " +
           FormatNumber(cc->motor_orders.revolutions, 2) +
           " motor revolutions (a torque periodic in motor angle; the order spectrum resolves "
           "about one order per revolution of travel)";
  }
  if (type == "sensor_delay" || type == "sensor_gain") {
    for (const TraceComparison& t : report->traces) {
      for (const ChannelComparison& c : t.channels) {
        if (c.channel != o.channel || !c.chirp) continue;
        if (type == "sensor_delay") {
          return "on " + t.source + " the " + c.channel +
                 " phase lags the model's in proportion "
                 "to frequency, an equivalent delay of " +
                 FormatNumber(c.chirp->delay * 1e3, 3) + " ± " +
                 FormatNumber(c.chirp->delay_standard_error * 1e3, 2) + " ms";
        }
        return "on " + t.source + " the " + c.channel + " amplitude is " +
               FormatNumber(c.chirp->mean_amplitude_ratio, 4) +
               "x the model's at every frequency of the chirp, the mark of a gain error";
      }
    }
    return "";
  }
  return "";
}

// One sentence a person can check against the compare report.
std::string Evidence(const CandidateOutcome& o, const Diagnosis& d, const CompareReport* report) {
  std::string what;
  if (o.kind == CandidateKind::kParameter) {
    const FittedParameter& p = o.fit.fitted.front();
    what = "Changing " + p.name + " from " + FormatNumber(o.original.front(), 3) + " to " +
           FormatNumber(p.value, 3) +
           (std::isfinite(p.std_error) ? " ± " + FormatNumber(p.std_error, 2) : "") + " " + p.unit;
  } else {
    what = "Adding " + o.label + (o.channel.empty() ? "" : " on " + o.channel) + " (";
    bool first = true;
    for (const auto& [k, v] : o.discrete) {
      what += (first ? "" : ", ") + k + " = " + FormatNumber(v, 3);
      first = false;
    }
    for (const FittedParameter& p : o.fit.fitted) {
      what += (first ? "" : ", ") + FormatValue(p);
      first = false;
    }
    what += ")";
  }
  std::string s = what + " moves the residual/noise ratio " + RatioChange(d.baseline, o.after) +
                  " (BIC " + (o.delta_bic <= 0 ? "" : "+") + FormatNumber(o.delta_bic, 4) + ")";
  const std::string signature = SignatureClause(o, report);
  if (!signature.empty()) s += "; before it, " + signature;
  if (!o.fit.warnings.empty()) s += "; note: " + o.fit.warnings.front();
  return s + ".";
}

// ---------------------------------------------------------------------------------------------
// Stage 2: the global fit of one candidate.

using Clock = std::chrono::steady_clock;

// The candidate's search coordinates u (one per dim, in [0, 1] across the box; log(p) for a
// log dim) <-> its parameter values.
double ToValue(const SearchDim& d, double u) {
  if (d.periodic) {  // wrapped into [lo, hi)
    const double period = d.hi - d.lo;
    return d.lo + std::fmod(std::fmod((d.hi - d.lo) * u, period) + period, period);
  }
  if (d.log) return d.lo * std::pow(d.hi / d.lo, std::clamp(u, 0.0, 1.0));
  return d.lo + (d.hi - d.lo) * std::clamp(u, 0.0, 1.0);
}
double ToSearch(const SearchDim& d, double v) {
  if (d.log) return std::log(std::max(v, d.lo) / d.lo) / std::log(d.hi / d.lo);
  return (v - d.lo) / (d.hi - d.lo);
}

// chi2 of a candidate at search coordinates u, with the best point seen kept: whatever stops a
// local search (its budget, the deadline, a divergence), the best point it saw stands.
struct SearchObjective {
  SearchObjective(const ResidualFunction& f_, const Model& model_,
                  const std::vector<FreeParameter>& free_, const std::vector<SearchDim>& dims_)
      : f(f_), model(model_), free(free_), dims(dims_) {}
  const ResidualFunction& f;
  const Model& model;
  const std::vector<FreeParameter>& free;
  const std::vector<SearchDim>& dims;
  std::size_t order_index = 0;
  int order = 0;
  double penalty = 1e300;  // chi2 of a point that cannot be simulated
  int evaluations = 0;
  bool deadline_hit = false;
  double best_chi2 = std::numeric_limits<double>::infinity();
  std::vector<double> best_values;
  int best_order = 0;
  /// < 1: the chi2 over the first `horizon` of every run only (the simulations stop there; such
  /// points do not count for the best, which is judged on the whole test).
  double horizon = 1.0;

  std::vector<double> Values(const double* u) const {
    std::vector<double> v(dims.size());
    for (std::size_t j = 0; j < dims.size(); ++j) v[j] = ToValue(dims[j], u[j]);
    return v;
  }
  double operator()(const double* u) {
    if (deadline_hit) return penalty;
    const std::vector<double> v = Values(u);
    ++evaluations;
    try {
      if (horizon < 1.0) return CandidateChi2Within(f, model, free, v, order_index, order, horizon);
      const double c = CandidateChi2(f, model, free, v, order_index, order);
      if (c < best_chi2) {
        best_chi2 = c;
        best_values = v;
        best_order = order;
      }
      return c;
    } catch (const NumericalError&) {
      return penalty;
    } catch (const DeadlineExceeded&) {
      deadline_hit = true;
      return penalty;
    }
  }
};

double NloptObjective(unsigned n, const double* u, double* grad, void* data) {
  (void)n;
  (void)grad;  // derivative-free methods only
  auto* obj = static_cast<SearchObjective*>(data);
  return (*obj)(u);
}

// A local search from one screened point: a refined scan of the bracket between the
// neighbouring design points for one dim; NLopt's BOBYQA over the box for several (a
// periodic dim may run a half period past either end of its box, ToValue wraps it).
// The bracket of a 1-D screened point u in search coordinates: its neighbouring design points
// (the box's ends beyond the outermost).
std::pair<double, double> Bracket(const SearchObjective& obj, const CandidateSpec& spec, double u) {
  double lo = 0, hi = 1;
  auto take = [&](double x) {
    if (x < u - 1e-9) lo = std::max(lo, x);
    if (x > u + 1e-9) hi = std::min(hi, x);
  };
  for (const std::vector<double>& point : spec.design) take(ToSearch(spec.dims[0], point[0]));
  if (spec.kind == CandidateKind::kParameter) {  // the profile's value is a design point too
    take(ToSearch(spec.dims[0], obj.model.nominal()[obj.free[0].index]));
  }
  return {lo, hi};
}

// One scan level's points: (search coordinate, chi2), in increasing x.
using ScanPoints = std::vector<std::pair<double, double>>;

// A 1-D scan of [lo, hi] with `points` points a level, refined `levels` times around the best
// (each level's window is two of the previous level's spacings wide). Returns the best x; the
// last level's points in *last.
double Scan(SearchObjective& obj, double lo, double hi, int points, int levels,
            ScanPoints* last = nullptr) {
  double best_x = 0.5 * (lo + hi);
  double best_value = std::numeric_limits<double>::infinity();
  for (int level = 0; level < levels && !obj.deadline_hit; ++level) {
    const double width = hi - lo;
    if (last) last->clear();
    for (int q = 0; q < points; ++q) {
      double x = lo + width * (q + 0.5) / points;
      const double value = obj(&x);
      if (last) last->emplace_back(x, value);
      if (value < best_value) {
        best_value = value;
        best_x = x;
      }
    }
    lo = std::max(0.0, best_x - width / points);
    hi = std::min(1.0, best_x + width / points);
  }
  return best_x;
}

// Whether a scan level's chi2 is one valley: falling to its lowest point and rising after it
// (steps of less than `slack` either way ignored: the integrator's own error at the screening
// tolerance). Over the part of the runs before a rattle's trajectories part, the chi2 of a dead
// zone's width is one smooth valley; once they part, it is a comb of teeth ~0.05 % of b wide
// (measured, docs/model-lab.md) and a 9-point level sees several minima.
bool OneValley(const ScanPoints& p) {
  if (p.size() < 3) return true;
  std::size_t m = 0;
  for (std::size_t i = 1; i < p.size(); ++i) {
    if (p[i].second < p[m].second) m = i;
  }
  const double slack = 1.0 + 1e-6 * std::abs(p[m].second);  // chi2 units
  for (std::size_t i = 0; i + 1 < p.size(); ++i) {
    const bool falling = i < m;
    const double step = p[i + 1].second - p[i].second;
    if (!std::isfinite(step) || (falling ? step > slack : step < -slack)) return false;
  }
  return true;
}

// Half-width (search coordinates) of the region where the whole test's optimum can be, from a
// valley level: 3 sigma of the parabola through the lowest point and its two neighbours
// (chi2 ~ c + a/2 (x - x0)^2, so Delta chi2 = 1 at sqrt(2/a)), at least the level's spacing.
double ValleyHalfWidth(const ScanPoints& p) {
  if (p.size() < 3) return 0;
  const double h = p[1].first - p[0].first;
  std::size_t m = 0;
  for (std::size_t i = 1; i < p.size(); ++i) {
    if (p[i].second < p[m].second) m = i;
  }
  if (m == 0 || m + 1 == p.size()) return 2 * h;  // the valley's floor is at the level's edge
  const double a = (p[m - 1].second - 2 * p[m].second + p[m + 1].second) / (h * h);
  return a > 0 ? std::max(h, 3 * std::sqrt(2 / a)) : 2 * h;
}

// The continuation search of a 1-D candidate whose whole-test chi2 is rough (a dead zone: when
// each impact in the gap happens, and everything after it, jumps with the width, so the chi2
// over the whole test changes by tens of noise levels for 0.5 % of b, and only the true width
// reaches the noise). Over the first part of each run the trajectories have not parted yet and
// the chi2 is smooth with its minimum near the true value (shallow for a narrow gap, as little
// happens in it early). The search grows the horizon while it narrows the window: the first 20 %
// of the runs over the bracket (two scan levels), then 30 % over +-6 % in p (two levels), 45 %
// over +-2 %, 70 % over +-1 %, and the whole test over +-0.4 % (two levels; 9 points each, ~70
// simulations).
// The best point over the whole test seen on the way stands (SearchObjective).
//
// The last level runs on `fine` (the lab's tolerance): 0.05 % off the true width, the whole
// test's chi2 at the screening tolerance and at the lab's can differ by several noise levels.
struct ContinuationLevel {
  double horizon, half_window_percent;
  int levels;
};
constexpr ContinuationLevel kContinuationLevels[] = {
    {0.3, 6.0, 2}, {0.45, 2.0, 1}, {0.7, 1.0, 1}, {1.0, 0.4, 2}};

// The continuation's levels from `first` on, each a scan around u (search coordinates); the
// whole-test level runs on `fine`. `valley` is the preceding level's valley (centre and
// half-width, ValleyHalfWidth). Without `whole_test` it
// stops at the first level that is not a valley or runs over the whole test. Returns the last
// valley.
//
// A level whose chi2 is not one valley (OneValley) is past the point where a rattle's
// trajectories part: the levels after it would pick one tooth of a comb (a 45 % level over
// +-2 % landed 1.3 % off the true width, on a tooth 1.27x the noise over the whole test, where
// the true width's own tooth is 1.01x; seed 9005 single-33). The search then goes back to the
// last valley and scans the whole test over its +-3 sigma in 41 points at the lab's tolerance,
// finer than a tooth (0.016 % of b there), and stops.
std::pair<double, double> ContinueLevels(SearchObjective& obj, SearchObjective& fine,
                                         const SearchDim& dim, double u, double value, int order,
                                         std::size_t first, std::pair<double, double> valley,
                                         bool whole_test) {
  const double per_percent =  // 1 % of p in search coordinates
      dim.log ? std::log(1.01) / std::log(dim.hi / dim.lo)
              : 0.01 * std::abs(value) / (dim.hi - dim.lo);
  for (std::size_t k = first; k < std::size(kContinuationLevels); ++k) {
    const ContinuationLevel& l = kContinuationLevels[k];
    if (obj.deadline_hit || fine.deadline_hit || (l.horizon >= 1.0 && !whole_test)) break;
    SearchObjective& o = l.horizon < 1.0 ? obj : fine;
    o.order = order;
    o.horizon = l.horizon;
    const double w = l.half_window_percent * per_percent;
    ScanPoints level;
    u = Scan(o, std::max(0.0, u - w), std::min(1.0, u + w), 9, l.levels, &level);
    if (l.horizon >= 1.0) break;
    if (!OneValley(level)) {
      if (!whole_test) break;
      const auto [centre, half] = valley;
      fine.order = order;
      fine.horizon = 1.0;
      Scan(fine, std::max(0.0, centre - half), std::min(1.0, centre + half), 41, 1);
      break;
    }
    valley = {u, ValleyHalfWidth(level)};
  }
  obj.horizon = fine.horizon = 1.0;
  return valley;
}

// The continuation over [lo, hi] (search coordinates): two scan levels of 7 points at
// kEarlyHorizon, then ContinueLevels from their best. Returns the last valley.
std::pair<double, double> ContinueFrom(SearchObjective& obj, SearchObjective& fine,
                                       const SearchDim& dim, double lo, double hi, int order,
                                       bool whole_test) {
  obj.order = order;
  obj.horizon = kEarlyHorizon;
  ScanPoints early;
  const double u = Scan(obj, lo, hi, 7, 2, &early);
  return ContinueLevels(obj, fine, dim, u, ToValue(dim, u), order, 0,
                        std::pair{u, ValleyHalfWidth(early)}, whole_test);
}

// The continuation from a screened point, over its bracket. Returns the last valley.
std::pair<double, double> ContinuationSearch(SearchObjective& obj, SearchObjective& fine,
                                             const ScreenPoint& start, const CandidateSpec& spec,
                                             bool whole_test) {
  const double u0 = ToSearch(spec.dims[0], start.values[0]);
  const auto [lo, hi] = Bracket(obj, spec, u0);
  return ContinueFrom(obj, fine, spec.dims[0], lo, hi, start.order, whole_test);
}

void LocalSearch(SearchObjective& obj, const ScreenPoint& start, const CandidateSpec& spec,
                 int max_evaluations) {
  const std::size_t d = spec.dims.size();
  std::vector<double> u(d);
  for (std::size_t j = 0; j < d; ++j) u[j] = ToSearch(spec.dims[j], start.values[j]);
  obj.order = start.order;
  obj.horizon = 1.0;
  if (d == 1) {
    // A scan refined in three levels (7 points each): the chi2 of a dead zone or of stick-slip
    // jumps between branches on fine scales, where a bracketing method (Brent) is trapped by
    // the first jump; a scan sees the coarse shape at every level. ~0.3 % of the bracket.
    const auto [lo, hi] = Bracket(obj, spec, u[0]);
    Scan(obj, lo, hi, 7, std::max(1, std::min(3, max_evaluations / 7)));
    return;
  }
  nlopt::opt opt(nlopt::LN_BOBYQA, static_cast<unsigned>(d));
  std::vector<double> lower(d), upper(d), step(d);
  for (std::size_t j = 0; j < d; ++j) {
    lower[j] = spec.dims[j].periodic ? -0.5 : 0.0;
    upper[j] = spec.dims[j].periodic ? 1.5 : 1.0;
    step[j] = spec.dims[j].periodic ? 0.08 : 0.05;
    u[j] = std::clamp(u[j], lower[j], upper[j]);
  }
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_initial_step(step);
  opt.set_min_objective(NloptObjective, &obj);
  opt.set_maxeval(max_evaluations);
  opt.set_xtol_abs(1e-4);
  opt.set_ftol_abs(0.05);  // chi2 units: far below the ln(n) ~ 10 a parameter must pay
  double value = 0;
  try {
    opt.optimize(u, value);
  } catch (const std::exception&) {
    // NLopt's roundoff or forced-stop exceptions: the best point seen stands (obj.best_*)
  }
}

// The candidate as a fit result at a point with no uncertainty analysis (the deadline came
// before the local polish).
FitResult UnpolishedFit(const Model& model, const std::vector<FreeParameter>& free,
                        const std::vector<double>& params, double chi2, std::size_t n,
                        const std::string& why) {
  FitResult r;
  r.status = FitStatus::kMaxEvaluations;
  r.message = why;
  r.params = params;
  r.chi2 = r.chi2_start = chi2;
  r.residuals = n;
  for (const FreeParameter& fp : free) {
    FittedParameter p;
    p.name = model.ParameterName(fp.index);
    p.unit = model.ParameterSpec(fp.index).unit;
    p.value = p.start = params[fp.index];
    p.std_error = std::numeric_limits<double>::quiet_NaN();
    r.fitted.push_back(std::move(p));
  }
  r.warnings.push_back(why);
  return r;
}

// Whether parameter `index` of `model` is a dead zone's width (rack_backlash's b): its
// whole-test chi2 is a comb (ContinueLevels).
bool IsDeadZoneWidth(const Model& model, std::size_t index) {
  for (std::size_t e = model.effects().size(); e-- > 0;) {
    if (index < model.param_offset(e)) continue;
    const Effect& effect = *model.effects()[e];
    return effect.type() == "rack_backlash" &&
           effect.params()[index - model.param_offset(e)].name == DeadZoneWidthDim().name;
  }
  return false;  // a base parameter
}

// After a fit: the fitted model, its deviations, whether it is usable, its BIC, its self-check.
void FinishOutcome(CandidateOutcome& o, Model model, const std::vector<FreeParameter>& free,
                   const Evaluator& evaluator, const ResidualFunction& f,
                   const std::vector<Measurement>& runs,
                   const std::map<std::string, double>& noise) {
  for (std::size_t j = 0; j < model.num_parameters(); ++j) {
    if (o.fit.params[j] != model.nominal()[j]) model.SetParameter(j, o.fit.params[j]);
  }
  o.model = model;
  o.ok = o.fit.status != FitStatus::kNumericalFailure;
  for (const FittedParameter& p : o.fit.fitted) o.ok = o.ok && p.identifiable;
  if (o.fit.status != FitStatus::kNumericalFailure) {
    try {
      o.after = ComputeDeviations(runs, evaluator.Simulate(o.fit.params), noise);
      o.worst_ratio = WorstRatio(o.after);
    } catch (const NumericalError& e) {
      o.ok = false;
      o.fit.warnings.push_back(std::string("the fitted model diverges: ") + e.what());
    } catch (const DeadlineExceeded&) {
      o.worst_ratio = std::sqrt(o.fit.chi2 / static_cast<double>(f.size()));  // pooled estimate
      o.fit.warnings.push_back("deadline reached before the residual per trace was computed");
    }
  }
  const double n = static_cast<double>(f.size());
  const double k = static_cast<double>(free.size() + o.discrete.size());
  o.bic = o.fit.chi2 + k * std::log(n);
  o.noise_z = (o.fit.chi2 - n) / std::sqrt(2 * n);
}

struct FitContext {
  const Profile* profile;  // the model the candidate is added to
  const std::vector<Measurement>& runs;
  const std::map<std::string, double>& noise;
  Clock::time_point deadline;
  std::vector<std::string> joint;  // addresses refitted together with the candidate
  /// The fit's deterministic work budget [integrator steps] (WorkMeter), 0 for none: a
  /// candidate whose simulations turn slow inside its box (a light rack makes the model stiff)
  /// stops at the same point on any machine, at any load, and keeps what it reached.
  long work_limit = 0;
  const std::atomic<bool>* cancel = nullptr;  // DiagnoseOptions::cancel

  /// The deadline has come or the diagnosis was cancelled: start nothing more.
  bool Over() const { return Clock::now() >= deadline || (cancel != nullptr && *cancel); }
};

// Stage 2 for one candidate: local searches from its best distinct screened points, then LM.
CandidateOutcome FitCandidate(const ScreenedCandidate& c, const FitContext& ctx, int starts,
                              int budget_per_start, int& evaluations) {
  const CandidateSpec& spec = c.spec;
  CandidateOutcome o;
  o.kind = spec.kind;
  o.label = spec.label;
  o.channel = spec.channel;
  std::vector<FreeParameter> free;
  std::vector<std::string> addresses;
  const Model model = CandidateModel(spec, ctx.profile->model, o.instance, addresses, free);
  o.free = addresses;
  for (const FreeParameter& fp : free) o.original.push_back(model.nominal()[fp.index]);
  SimulationOptions screening = ScreeningSimulationOptions(), lab = LabSimulationOptions();
  screening.deadline = lab.deadline = ctx.deadline;
  screening.cancel = lab.cancel = ctx.cancel;
  // The residual per trace of the result is computed past the work budget (one simulation).
  const Evaluator unmetered(model, *ctx.profile, ctx.runs, lab);
  WorkMeter meter(ctx.work_limit > 0 ? ctx.work_limit : std::numeric_limits<long>::max());
  screening.work = lab.work = &meter;
  auto stopped = [&] { return meter.spent() || ctx.Over(); };
  const Evaluator coarse(model, *ctx.profile, ctx.runs, screening);
  const ResidualFunction fc(coarse, ctx.noise);
  SearchObjective obj{fc, model, free, spec.dims};
  if (spec.search_orders) obj.order_index = model.ParameterIndex(o.instance + ".N");
  const Evaluator fine(model, *ctx.profile, ctx.runs, lab);
  const ResidualFunction f(fine, ctx.noise);
  SearchObjective fine_obj{f, model, free, spec.dims};
  // Distinct starts: a cogging order once; 1-D points more than a design step apart.
  std::vector<ScreenPoint> chosen;
  for (const ScreenPoint& p : c.points) {
    // cogging: twice the starts, as each start is one order and its neighbours fit almost alike
    if (static_cast<int>(chosen.size()) >= (spec.search_orders ? 2 * starts : starts)) break;
    bool distinct = true;
    for (const ScreenPoint& q : chosen) {
      if (spec.search_orders) {
        distinct &= p.order != q.order;
      } else if (spec.dims.size() == 1) {
        distinct &= std::abs(ToSearch(spec.dims[0], p.values[0]) -
                             ToSearch(spec.dims[0], q.values[0])) >
                    1.5 / std::max<double>(1.0, static_cast<double>(spec.design.size()));
      }
    }
    if (distinct) chosen.push_back(p);
  }
  // The screened best stands even if no local search can run.
  if (!c.points.empty()) {
    obj.best_chi2 = c.points.front().chi2;
    obj.best_values = c.points.front().values;
    obj.best_order = c.points.front().order;
  }
  // Parameters of earlier effects that the polish frees with the candidate's (below).
  const bool joint_follows =
      std::any_of(ctx.joint.begin(), ctx.joint.end(), [&](const std::string& name) {
        const std::size_t index = model.ParameterIndex(name);
        return std::none_of(free.begin(), free.end(),
                            [&](const FreeParameter& fp) { return fp.index == index; });
      });
  bool continued = false;
  std::pair<double, double> valley;  // the continuation's last valley (search coordinates)
  if (!spec.linear_gain) {
    for (const ScreenPoint& p : chosen) {
      if (stopped()) break;
      LocalSearch(obj, p, spec, budget_per_start);
    }
    // 1-D: also the continuation from the point best over the first part of the runs.
    const auto early = std::min_element(
        c.points.begin(), c.points.end(),
        [](const ScreenPoint& a, const ScreenPoint& b) { return a.early_chi2 < b.early_chi2; });
    if (spec.dims.size() == 1 && early != c.points.end() && std::isfinite(early->early_chi2) &&
        !stopped()) {
      // With a joint polish to come, the continuation runs again from the joint start (below):
      // here it stops before its whole-test levels (a dead zone's 41-point scan among them),
      // and its last valley is where the joint start begins.
      valley = ContinuationSearch(obj, fine_obj, *early, spec, !joint_follows);
      continued = true;
    }
  }
  evaluations += obj.evaluations + fine_obj.evaluations;
  std::vector<double> params = model.nominal();
  for (std::size_t j = 0; j < free.size(); ++j) params[free[j].index] = obj.best_values[j];
  double params_chi2 = std::numeric_limits<double>::infinity();  // chi2 of `params` at the lab's
                                                                 // tolerance, once known
  if (std::isfinite(fine_obj.best_chi2) && !stopped()) {
    // The continuation's last level judged its points at the lab's tolerance; the coarse
    // search's best is judged there too, and the better one is polished.
    try {
      ++evaluations;
      params_chi2 = ChiSquare(f, params);
      if (fine_obj.best_chi2 < params_chi2) {
        for (std::size_t j = 0; j < free.size(); ++j) params[free[j].index] = fine_obj.best_values[j];
        obj.best_chi2 = params_chi2 = fine_obj.best_chi2;
      }
    } catch (const NumericalError&) {
    } catch (const DeadlineExceeded&) {
    }
  }
  if (obj.best_order > 0) {
    params[obj.order_index] = obj.best_order;
    o.discrete = {{"N", obj.best_order}};
  }
  // The polish: LM at the lab's tolerance, with earlier lab changes free too.
  std::vector<FreeParameter> polish = free;
  for (const std::string& name : ctx.joint) {
    const std::size_t index = model.ParameterIndex(name);
    if (std::any_of(polish.begin(), polish.end(),
                    [&](const FreeParameter& fp) { return fp.index == index; })) {
      continue;
    }
    const double v = params[index];
    polish.push_back({index, std::abs(v) > 0 ? std::abs(v) : 1.0});
    o.refitted.push_back(name);
  }
  if (polish.size() > free.size() && !stopped()) {
    // The joint start. The search above moved the candidate alone, the effects accepted before
    // it held at values fitted without it (a rack friction fitted before the backlash is off by
    // what it stood in for; a load-dependent friction under a cogging torque); over the whole
    // test a dead zone's or a stick-slip's chi2 is too rough for LM to move them from there.
    // Over the first quarter, then half, of every run the chi2 is smooth in all of them: LM
    // there moves them all together. A 1-D candidate's continuation then runs again from the
    // 30 % level with the others at their new values; a candidate of more parameters keeps the LM
    // point. The polish starts from whichever point is better over the whole test (at the lab's
    // tolerance).
    try {
      int used = 0;
      auto chi2_of_params = [&] {  // computed once, when first needed
        if (!std::isfinite(params_chi2)) {
          ++used;
          params_chi2 = ChiSquare(f, params);
        }
        return params_chi2;
      };
      auto adopt = [&](std::vector<double> better, double chi2) {
        params = std::move(better);
        params_chi2 = chi2;
      };
      const std::vector<double> searched = params;  // before the joint start
      std::vector<double> joint = params;
      if (continued) joint[free[0].index] = ToValue(spec.dims[0], valley.first);
      const int budget = 8 + 4 * static_cast<int>(polish.size());
      // A 1-D candidate continued: twice over the first quarter. Over half the runs a wide
      // dead zone's chi2 is a comb already, and LM there moves the others off (seed 9007
      // pair-03: a rack friction 1.2 % off after a level over half the runs, the joint
      // continuation then at 1.48x the noise; 0.1 % off after a second level over the first
      // quarter, the continuation at 1.06x).
      for (double horizon : {0.25, continued ? 0.25 : 0.5})
        joint = FitWithin(fc, joint, polish, horizon, budget, used);
      if (continued) {
        Model moved = model;
        for (const FreeParameter& fp : polish) moved.SetParameter(fp.index, joint[fp.index]);
        SearchObjective again{fc, moved, free, spec.dims}, again_fine{f, moved, free, spec.dims};
        again.order_index = obj.order_index;
        const double v = joint[free[0].index];
        // Again from kEarlyHorizon, over the first continuation's last valley around the joint
        // start: with the others moved the valley narrows (a backlash's on top of a rack
        // friction fitted without it: +-4.8 % in b around a point 1.4 % off; then +-0.5 %
        // around one 0.15 % off), and a comb's dense scan goes back to it.
        const double u = ToSearch(spec.dims[0], v);
        ContinueFrom(again, again_fine, spec.dims[0], std::max(0.0, u - valley.second),
                     std::min(1.0, u + valley.second), obj.best_order, true);
        used += again.evaluations + again_fine.evaluations;
        const SearchObjective& end =
            again_fine.best_chi2 <= again.best_chi2 ? again_fine : again;  // judged at the lab's
        if (std::isfinite(end.best_chi2)) {
          std::vector<double> candidate = joint;
          candidate[free[0].index] = end.best_values[0];
          ++used;
          const double chi2_moved = ChiSquare(f, candidate);
          if (chi2_moved < chi2_of_params()) adopt(std::move(candidate), chi2_moved);
        }
      } else {
        if (joint != params) {
          const double before = chi2_of_params();
          ++used;
          const double chi2_joint = ChiSquare(f, joint);
          if (chi2_joint < before) adopt(joint, chi2_joint);
        }
        // A dead zone accepted before, whose width the joint start moved by more than 0.5 %:
        // fitted without the candidate, it stood in for part of it, and over the whole test
        // its chi2 is a comb, where the moved width is as rough a point as the old one. So its
        // continuation runs again, the others at their joint values: from the first 20 % of
        // the runs over +-6 % in b to the dense whole-test scan (seed 9008 pair-01: a 0.51 mm
        // backlash fitted 6.5 % low without a -0.66 % theta_sw gain, which on top of it
        // stayed at 3x the noise).
        for (const FreeParameter& fp : polish) {
          if (!IsDeadZoneWidth(model, fp.index) || stopped() ||
              !(std::abs(joint[fp.index] - searched[fp.index]) > 0.005 * searched[fp.index])) {
            continue;
          }
          const std::vector<SearchDim> width = {DeadZoneWidthDim()};
          const std::vector<FreeParameter> one = {fp};
          Model moved = model;
          for (const FreeParameter& q : polish) moved.SetParameter(q.index, joint[q.index]);
          SearchObjective held{fc, moved, one, width}, held_fine{f, moved, one, width};
          const double b = std::clamp(joint[fp.index], width[0].lo, width[0].hi);
          const double u = ToSearch(width[0], b);
          const double w = 6 * (ToSearch(width[0], std::min(1.01 * b, width[0].hi)) - u);
          ContinueFrom(held, held_fine, width[0], std::max(0.0, u - w), std::min(1.0, u + w), 0,
                       true);
          used += held.evaluations + held_fine.evaluations;
          const SearchObjective& end = held_fine.best_chi2 <= held.best_chi2 ? held_fine : held;
          if (!std::isfinite(end.best_chi2)) continue;
          std::vector<double> candidate = joint;
          candidate[fp.index] = end.best_values[0];
          ++used;
          const double chi2_moved = ChiSquare(f, candidate);
          if (chi2_moved < chi2_of_params()) adopt(std::move(candidate), chi2_moved);
        }
      }
      evaluations += used;
    } catch (const NumericalError&) {
    } catch (const DeadlineExceeded&) {
    }
  }
  try {
    if (stopped()) throw DeadlineExceeded("before the polish");
    FitOptions fo;
    fo.max_evaluations = 15 + 10 * static_cast<int>(polish.size());
    o.fit = FitParameters(f, params, polish, fo);
  } catch (const DeadlineExceeded&) {
    // The chi2 of the point kept: the search's best may have been replaced by a joint start.
    o.fit = UnpolishedFit(
        model, polish, params, std::isfinite(params_chi2) ? params_chi2 : obj.best_chi2, f.size(),
        meter.spent() ? "work budget reached before the local polish: no standard errors"
                      : "deadline reached before the local polish: no standard errors");
  }
  evaluations += o.fit.evaluations;
  o.fit.evaluations = c.evaluations + evaluations;
  if (meter.spent()) {
    o.fit.warnings.push_back("its fit stopped at its work budget of " +
                             std::to_string(meter.limit) +
                             " integrator steps (its simulations are slow in part of its box): "
                             "the value is the best reached");
  }
  FinishOutcome(o, model, polish, unmetered, f, ctx.runs, ctx.noise);
  // The wall clock may have cut it short: then the answer depends on the machine's load, and
  // the diagnosis says so (partial).
  o.cut_by_deadline = ctx.Over();
  return o;
}

// The look-ahead's fits of candidates on top of an effect held in ctx.profile (2 starts, 30
// evaluations each, ctx's work budget each), in parallel, until ctx.deadline; one not started
// before it is left default (not ok) and marked cut_by_deadline. Adds their evaluations.
std::vector<CandidateOutcome> FitOnTop(const std::vector<const ScreenedCandidate*>& candidates,
                                       const FitContext& ctx, int threads, int& evaluations) {
  std::vector<CandidateOutcome> out(candidates.size());
  std::atomic<int> used{0};
  ParallelFor(static_cast<int>(candidates.size()), threads, [&](int q) {
    if (ctx.Over()) {
      out[q].cut_by_deadline = true;
      return;
    }
    int e = 0;
    out[q] = FitCandidate(*candidates[q], ctx, 2, 30, e);
    used += e;
  });
  evaluations += used;
  return out;
}

// A candidate that got only the first look, as an outcome (ranked after the fitted ones).
CandidateOutcome ScreenedOutcome(const ScreenedCandidate& c, const Profile& profile,
                                 std::size_t n) {
  CandidateOutcome o;
  o.kind = c.spec.kind;
  o.label = c.spec.label;
  o.channel = c.spec.channel;
  o.stage = CandidateStage::kScreened;
  std::vector<FreeParameter> free;
  std::vector<std::string> addresses;
  o.model = CandidateModel(c.spec, profile.model, o.instance, addresses, free);
  o.free = addresses;
  std::vector<double> params = o.model.nominal();
  for (const FreeParameter& fp : free) o.original.push_back(params[fp.index]);
  if (!c.points.empty()) {
    for (std::size_t j = 0; j < free.size(); ++j) params[free[j].index] = c.points.front().values[j];
    if (c.points.front().order > 0) o.discrete = {{"N", c.points.front().order}};
  }
  o.fit = UnpolishedFit(o.model, free, params, c.chi2, n,
                        c.problem.empty() ? "screened only: not among the most promising"
                                          : "every screened point diverged: " + c.problem);
  o.fit.evaluations = c.evaluations;
  o.ok = false;
  o.worst_ratio = std::isfinite(c.chi2) ? std::sqrt(c.chi2 / static_cast<double>(n)) : c.chi2;
  o.explained = c.explained;
  o.bic = c.chi2 + static_cast<double>(free.size() + o.discrete.size()) *
                       std::log(static_cast<double>(n));
  return o;
}

}  // namespace

namespace {

// A candidate as the summary names it: "rack_coulomb", "sensor_gain on theta_sw", "h_pg".
std::string CandidateName(const CandidateOutcome& o) {
  return o.label + (o.channel.empty() ? std::string() : " on " + o.channel);
}

// A 1-D candidate that explains most of the first kEarlyHorizon of the runs, decisively: one
// whose whole-test chi2 may be too rough for its screening's grid (a wide dead zone: every grid
// point misses the narrow whole-test minimum), so it is fitted whatever its whole-test rank.
bool ExplainsTheEarlyPart(const Screening& s, const ScreenedCandidate& c) {
  return c.screened && c.spec.dims.size() == 1 && c.early_explained >= 0.5 &&
         s.baseline_early_chi2 - c.early_chi2 > kDecisiveBic;
}

// The look-ahead's account of a pair's joint fit: the second effect's own parameters (the
// addresses `second` of the pair's model; bare names) and discrete values, the pair's residual,
// and the share of what the first alone (chi2 `first_chi2`) leaves over the noise it removes.
LookAhead MakeLookAhead(const CandidateOutcome& pair, const std::vector<std::string>& second,
                        const std::map<std::string, double>& discrete, double first_chi2,
                        double n) {
  LookAhead la;
  la.label = pair.label;
  la.channel = pair.channel;
  for (const auto& [k, v] : discrete) la.params[k] = v;
  for (const FittedParameter& p : pair.fit.fitted) {
    if (std::find(second.begin(), second.end(), p.name) == second.end()) continue;
    la.params[p.name.substr(p.name.find('.') + 1)] = p.value;
  }
  la.worst_ratio = pair.worst_ratio;
  la.reaches_noise = pair.ok && pair.worst_ratio <= kExplainedRatio;
  const double rest = first_chi2 - n;
  la.explained_of_rest =
      rest > 0 ? std::clamp((first_chi2 - pair.fit.chi2) / rest, 0.0, 1.0) : 0.0;
  return la;
}

}  // namespace

bool IsDecisive(const Diagnosis& d, const CandidateOutcome& o) {
  return o.ok && o.delta_bic < -std::max(kDecisiveBic, kMaterialChi2Fraction * d.baseline_chi2);
}


Diagnosis Diagnose(const Profile& profile, const std::vector<Measurement>& runs,
                   const DiagnoseOptions& options) {
  const Clock::time_point start = Clock::now();
  if (!(options.deadline_seconds > 0) || !(options.deadline_seconds <= kMaxDiagnoseDeadline)) {
    throw InputError("", "--deadline",
                     "must be in (0, " + FormatNumber(kMaxDiagnoseDeadline, 3) + "] seconds, got " +
                         FormatNumber(options.deadline_seconds, 3));
  }
  const auto span = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options.deadline_seconds));
  // Stage ends as shares of the deadline; what a stage leaves unused goes to the next. The last
  // 4 % is kept for the evidence (one simulation of the profile model) and the verdict.
  auto at = [&](double share) {
    return start + std::chrono::duration_cast<Clock::duration>(span * share);
  };
  const Clock::time_point screening_end = at(0.35), fitting_end = at(0.75),
                          search_end = at(0.96);
  const int threads = ThreadCount(options.threads);
  Diagnosis d;
  d.deadline_seconds = options.deadline_seconds;
  d.noise = EstimateNoise(runs);
  SimulationOptions lab = LabSimulationOptions();
  lab.deadline = search_end;
  lab.cancel = options.cancel;
  const Evaluator evaluator(profile.model, profile, runs, lab);
  const ResidualFunction f(evaluator, d.noise);  // InputError: a channel without noise
  d.residuals = f.size();
  const double n = static_cast<double>(d.residuals);
  auto finish = [&](Diagnosis& out) {
    out.elapsed_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  };
  long simulation_work = 0;  // integrator steps of one evaluation of the profile model at the
                             // lab's tolerance (WorkMeter)
  try {
    WorkMeter baseline_work;
    SimulationOptions metered = lab;
    metered.work = &baseline_work;
    const std::vector<Trace> model_out =
        Evaluator(profile.model, profile, runs, metered).Simulate(profile.model.nominal());
    simulation_work = baseline_work.used;
    d.baseline = ComputeDeviations(runs, model_out, d.noise);
    d.baseline_chi2 = ChiSquare(f, profile.model.nominal());
  } catch (const DeadlineExceeded&) {
    d.verdict = DiagnosisVerdict::kUndetermined;
    d.partial = true;
    d.summary = "The deadline of " + FormatNumber(options.deadline_seconds, 3) +
                " s came before the profile's model could be simulated on the measurements; "
                "nothing was tried.";
    d.not_tried.push_back("every candidate (the profile model itself did not finish)");
    finish(d);
    return d;
  }
  d.baseline_worst_ratio = WorstRatio(d.baseline);
  d.baseline_bic = d.baseline_chi2;
  d.evaluations = 2;
  const double excess = d.baseline_chi2 - n;
  auto share = [&](double chi2) {
    return excess > 0 ? std::clamp((d.baseline_chi2 - chi2) / excess, 0.0, 1.0) : 0.0;
  };
  DiagnoseProgress progress;
  std::mutex progress_mutex;
  double best_bic = d.baseline_bic;
  auto report = [&](const std::string& stage, const CandidateOutcome* o) {
    if (!options.progress) return;
    std::lock_guard lock(progress_mutex);
    progress.stage = stage;
    progress.last = o != nullptr ? o->label : stage;
    // Screening, fitting and the self-check are counted work (their total is known before
    // they start); the look-ahead that follows only reports what it found, at the count
    // reached, so "candidate k of n" never passes n.
    if (stage != "look-ahead") ++progress.done;
    progress.done = std::min(progress.done, progress.total);
    if (o != nullptr && o->ok && o->bic < best_bic) {
      best_bic = o->bic;
      progress.best = o->label + " (residual " + FormatNumber(o->worst_ratio, 3) + "x noise)";
    }
    options.progress(progress);
  };

  // Stage 1: screening.
  ScreenOptions so;
  so.threads = threads;
  so.parameters = options.parameters;
  so.deadline = screening_end;
  so.simulation.cancel = options.cancel;
  so.joint = LabParameters(profile);
  const Screening screening = Screen(profile, runs, d.noise, so);
  d.evaluations += screening.evaluations;
  progress.total = static_cast<int>(screening.candidates.size()) + kFullFits;
  progress.done = static_cast<int>(screening.candidates.size()) - 1;
  report("screening", nullptr);
  for (const ScreenedCandidate& c : screening.candidates) {
    if (!c.screened && c.problem.empty()) d.not_tried.push_back(c.spec.Name() + " (not screened)");
    if (c.screened && c.cut_by_deadline) {
      d.not_tried.push_back(c.spec.Name() + " (its screening cut by the deadline)");
    }
  }

  // Stage 2: the promising ones, fully. A candidate is promising when its first look lowers
  // chi2 at all; the best kFullFits by screened chi2 are fitted.
  std::vector<int> promising;
  for (std::size_t k = 0; k < screening.candidates.size(); ++k) {
    const ScreenedCandidate& c = screening.candidates[k];
    if (!c.screened || !std::isfinite(c.chi2)) continue;
    if (static_cast<int>(promising.size()) >= kFullFits) break;
    if (c.chi2 < screening.baseline_chi2 - kDecisiveBic) promising.push_back(static_cast<int>(k));
  }
  // And up to two whose whole-test chi2 is rough but which explain most of the first part of
  // the runs (a wide dead zone: its screened grid points all miss the narrow whole-test minimum).
  int rough = 0;
  for (std::size_t k = 0; k < screening.candidates.size() && rough < 2; ++k) {
    const ScreenedCandidate& c = screening.candidates[k];
    if (!ExplainsTheEarlyPart(screening, c) ||
        std::find(promising.begin(), promising.end(), static_cast<int>(k)) != promising.end()) {
      continue;
    }
    promising.push_back(static_cast<int>(k));
    ++rough;
  }
  {
    // The work is now known: one step per screened candidate and one per full fit (the
    // self-check adds its own below), so "candidate k of n" never passes n.
    std::lock_guard lock(progress_mutex);
    progress.total = static_cast<int>(screening.candidates.size() + promising.size());
  }
  std::vector<CandidateOutcome> outcomes(screening.candidates.size());
  std::vector<char> fitted(screening.candidates.size(), 0);
  // Each candidate's fit has a work budget of its own, of kFitWork evaluations of the profile
  // model: a candidate whose simulations turn slow inside its box (a light rack makes the model
  // stiff) must not hold the stage for the others; it keeps what it reached. The budget is in
  // integrator steps, not seconds, so that the answer does not depend on the machine's load.
  const long fit_work = kFitWork * std::max(1L, simulation_work);
  FitContext ctx{&profile, runs,          d.noise, fitting_end, LabParameters(profile),
                 fit_work, options.cancel};
  std::atomic<int> fit_evaluations{0};
  // What the wall clock cut short, for not_tried (the answer is then partial).
  std::vector<std::string> cut;
  std::mutex cut_mutex;
  auto note_cut = [&](const CandidateOutcome& o, const std::string& what) {
    if (!o.cut_by_deadline) return;
    std::lock_guard lock(cut_mutex);
    cut.push_back(what + " (cut by the deadline)");
  };
  ParallelFor(static_cast<int>(promising.size()), threads, [&](int j) {
    const int k = promising[j];
    if (Clock::now() >= fitting_end) return;
    int evaluations = 0;
    outcomes[k] = FitCandidate(screening.candidates[k], ctx, 2, 30, evaluations);
    note_cut(outcomes[k], "the full fit of " + screening.candidates[k].spec.Name());
    fit_evaluations += evaluations;
    fitted[k] = 1;
    report("fitting", &outcomes[k]);
  });
  d.evaluations += fit_evaluations;
  for (std::size_t k = 0; k < screening.candidates.size(); ++k) {
    const ScreenedCandidate& c = screening.candidates[k];
    if (fitted[k]) continue;
    outcomes[k] = ScreenedOutcome(c, profile, d.residuals);
    if (std::find(promising.begin(), promising.end(), static_cast<int>(k)) != promising.end()) {
      d.not_tried.push_back(c.spec.Name() + " (screened, not fitted: deadline)");
      outcomes[k].fit.warnings.insert(outcomes[k].fit.warnings.begin(),
                                      "deadline reached before its full fit");
    }
  }
  auto best_fitted = [&]() -> int {
    int best = -1;
    for (std::size_t k = 0; k < outcomes.size(); ++k) {
      if (!fitted[k] || !outcomes[k].ok) continue;
      if (best < 0 || outcomes[k].bic < outcomes[best].bic) best = static_cast<int>(k);
    }
    return best;
  };

  // Stage 3: the self-check of the best, and the look-ahead.
  auto decisive = [&](const CandidateOutcome& o) {
    return o.ok && o.bic - d.baseline_bic < -std::max(kDecisiveBic,
                                                       kMaterialChi2Fraction * d.baseline_chi2);
  };
  int best = best_fitted();
  bool deeper_done = false;
  if (best >= 0 && decisive(outcomes[best]) && outcomes[best].worst_ratio > kExplainedRatio &&
      Clock::now() < search_end) {
    // Under-fitted or structurally wrong? Search again from every screened point of the best
    // (and of the runner-up), with a larger budget, and keep what is better.
    std::vector<int> again = {best};
    for (int k : promising) {
      if (k != best && fitted[k] && outcomes[k].ok && again.size() < 2) again.push_back(k);
    }
    {
      std::lock_guard lock(progress_mutex);
      progress.total += static_cast<int>(again.size());
    }
    FitContext deep = ctx;
    deep.deadline = search_end;
    deep.work_limit = 2 * fit_work;  // twice the budget, as above
    ParallelFor(static_cast<int>(again.size()), threads, [&](int j) {
      const int k = again[j];
      if (Clock::now() >= search_end) {
        std::lock_guard lock(cut_mutex);
        cut.push_back("the self-check of " + screening.candidates[k].spec.Name() + " (deadline)");
        return;
      }
      int evaluations = 0;
      CandidateOutcome o = FitCandidate(screening.candidates[k], deep, 6, 60, evaluations);
      note_cut(o, "the self-check of " + screening.candidates[k].spec.Name());
      fit_evaluations += evaluations;
      if (o.ok && o.bic < outcomes[k].bic) outcomes[k] = std::move(o);
      report("self-check", &outcomes[k]);
    });
    d.evaluations = 2 + screening.evaluations + fit_evaluations;
    deeper_done = true;
    best = best_fitted();
  }
  for (std::size_t k = 0; k < outcomes.size(); ++k) {
    outcomes[k].delta_bic = outcomes[k].bic - d.baseline_bic;
    if (fitted[k]) outcomes[k].explained = share(outcomes[k].fit.chi2);
  }
  // The look-ahead: is what the best leaves another library effect? Asked of the best and of
  // up to two runners-up that remove at least half as much (a strong effect has several
  // near-equivalent stand-ins: a load-dependent friction, a theta_sw gain and h_pg all bend the
  // pulse alike): the first effect of the pair that reaches the lowest chi2 jointly is the one
  // reported first, since only the true first lets the second reach the noise.
  bool look_ahead_done = false;
  int promoted = -1;
  std::string promoted_note;
  bool refound_order = false;  // the first's cogging order found again under the second
  std::string refound_note;
  if (best >= 0 && decisive(outcomes[best]) && outcomes[best].worst_ratio > kExplainedRatio &&
      Clock::now() < search_end) {
    std::vector<int> firsts = {best};
    {
      std::vector<int> others;
      for (std::size_t k = 0; k < outcomes.size(); ++k) {
        if (static_cast<int>(k) == best || !fitted[k] || !decisive(outcomes[k])) continue;
        if (outcomes[k].bic - d.baseline_bic > 0.5 * (outcomes[best].bic - d.baseline_bic)) continue;
        others.push_back(static_cast<int>(k));
      }
      std::sort(others.begin(), others.end(),
                [&](int x, int y) { return outcomes[x].bic < outcomes[y].bic; });
      for (int k : others) {
        if (firsts.size() < 3) firsts.push_back(k);
      }
    }
    double best_pair_chi2 = std::numeric_limits<double>::infinity();
    int best_first = best;
    std::optional<CandidateOutcome> best_pair;  // the best pair's joint fit, and its second
    const ScreenedCandidate* best_second = nullptr;
    for (std::size_t j = 0; j < firsts.size(); ++j) {
      const Clock::time_point now = Clock::now();
      const int first = firsts[j];
      if (now >= search_end) {
        cut.push_back("the look-ahead on top of " + outcomes[first].label + " (deadline)");
        continue;
      }
      const auto left = search_end - now;
      const Clock::time_point this_end =
          now + left / static_cast<long>(firsts.size() - j);  // an equal share of what is left
      Profile next = profile;
      next.model = outcomes[first].model;
      ScreenOptions so2 = so;
      so2.deadline = now + (this_end - now) * 6 / 10;
      // a second effect is smaller: 8 orders phase-scanned, 4 searched (the full search of the
      // first screening brings a strong cogging torque on top of a delay from 3.2x to 1.7x the
      // noise, not to it, for 3 s more a round)
      so2.cogging_orders_refined = 4;
      so2.cogging_refine_evaluations = 8;
      so2.cogging_extend = false;
      so2.cogging_continuation = false;
      for (const std::string& a : outcomes[first].free) so2.joint.push_back(a);
      try {
        const Screening second = Screen(next, runs, d.noise, so2);
        d.evaluations += second.evaluations;
        if (second.partial) {
          cut.push_back("the screening on top of " + outcomes[first].label + " (deadline)");
        }
        // The two best second candidates (the screening of the second on top of a first that
        // is not yet refitted jointly ranks them roughly), each fitted jointly with the first.
        // And the one that explains most over the first part of the runs, if it is not one of
        // them and explains most of it there: a dead zone's whole-test chi2 is a comb in its
        // width (ContinueLevels), so its screening's coarse grid ranks it low over the whole
        // test (a backlash on top of a rack friction 4th there, at 9 % of the excess, and 1st
        // over the first 20 % of the runs, at 85 %; seed 9007 pair-03).
        std::vector<const ScreenedCandidate*> picks;
        const ScreenedCandidate* early_best = nullptr;
        for (const ScreenedCandidate& c : second.candidates) {
          if (!c.screened || !std::isfinite(c.chi2) ||
              c.spec.Name() == screening.candidates[first].spec.Name()) {
            continue;
          }
          if (picks.size() < 2) picks.push_back(&c);
          if (ExplainsTheEarlyPart(second, c) &&
              (early_best == nullptr || c.early_explained > early_best->early_explained)) {
            early_best = &c;
          }
        }
        if (early_best != nullptr &&
            std::find(picks.begin(), picks.end(), early_best) == picks.end()) {
          picks.push_back(early_best);
        }
        FitContext both = ctx;
        both.profile = &next;
        both.deadline = this_end;
        both.joint = LabParameters(profile);
        for (const std::string& a : outcomes[first].free) both.joint.push_back(a);
        both.work_limit = fit_work;
        const std::vector<CandidateOutcome> pairs = FitOnTop(picks, both, threads, d.evaluations);
        for (std::size_t q = 0; q < pairs.size(); ++q) {
          const CandidateOutcome& o = pairs[q];
          note_cut(o,
                   "the fit of " + picks[q]->spec.Name() + " on top of " + outcomes[first].label);
          if (!o.ok || !(o.fit.chi2 < best_pair_chi2)) continue;
          best_pair_chi2 = o.fit.chi2;
          best_first = first;
          best_pair = o;
          const auto it = std::find_if(
              screening.candidates.begin(), screening.candidates.end(),
              [&](const ScreenedCandidate& c) { return c.spec.Name() == picks[q]->spec.Name(); });
          best_second = it != screening.candidates.end() ? &*it : nullptr;
          d.look_ahead = MakeLookAhead(o, o.free, o.discrete, outcomes[first].fit.chi2, n);
          d.look_ahead->on_top_of = CandidateName(outcomes[first]);
          look_ahead_done = true;
          report("look-ahead", &o);
        }
      } catch (const DeadlineExceeded&) {
        cut.push_back("the look-ahead on top of " + outcomes[first].label + " (deadline)");
      }
    }
    // The second's order again, on top of the first. The look-ahead searches a second cogging
    // torque cheaply (8 orders scanned, 4 searched, no phase continuation): a strong one (14
    // mN*m, order 9) on a rack friction fitted alone 10 % high stopped at 1.8x the noise there,
    // where round 2's full search, readjusting the friction, reaches it (seed 9006 pair-12).
    // So when the best pair misses the noise and its second is a cogging torque, the full order
    // search runs again for it on top of its first (the first readjusted linearly), and the
    // pair is fitted jointly from what it finds.
    if (best_pair && best_second != nullptr && !d.look_ahead->reaches_noise &&
        best_second->spec.search_orders && Clock::now() < search_end) {
      Profile next = profile;
      next.model = outcomes[best_first].model;
      ScreenOptions full = so;
      full.only = {best_second->spec.Name()};
      full.deadline = search_end;
      full.cogging_continuation = false;  // a strong one: its phase well is wide
      for (const std::string& a : outcomes[best_first].free) full.joint.push_back(a);
      const std::string what =
          best_second->spec.Name() + "'s full order search on top of " + outcomes[best_first].label;
      try {
        const Screening again = Screen(next, runs, d.noise, full);
        d.evaluations += again.evaluations;
        if (again.partial) cut.push_back(what + " (deadline)");
        if (!again.candidates.empty() && again.candidates.front().screened) {
          FitContext both = ctx;
          both.profile = &next;
          both.deadline = search_end;
          both.joint = LabParameters(profile);
          for (const std::string& a : outcomes[best_first].free) both.joint.push_back(a);
          const CandidateOutcome o =
              FitOnTop({&again.candidates.front()}, both, threads, d.evaluations).front();
          note_cut(o, "the fit after " + what);
          if (o.ok && o.fit.chi2 < best_pair_chi2) {
            best_pair_chi2 = o.fit.chi2;
            best_pair = o;
            d.look_ahead = MakeLookAhead(o, o.free, o.discrete, outcomes[best_first].fit.chi2, n);
            d.look_ahead->on_top_of = CandidateName(outcomes[best_first]);
            report("look-ahead", &o);
          }
        }
      } catch (const DeadlineExceeded&) {
        cut.push_back(what + " (deadline)");
      }
    }
    // The first given the second: a second effect found on top of a stand-in for the first
    // (a theta_sw gain standing in for a rack friction) may not reach the noise there, yet
    // reach it on top of the true first. So when no pair reaches the noise, the best pair's
    // second is held (at its joint value) and the two best decisive candidates not tried as
    // firsts are fitted on top of it, jointly with it; one that reaches the noise there is
    // ranked first (below). So are the other firsts (not the pair's): the look-ahead's cheaper
    // search of the second on top of them can miss what the best pair found (seed 8128: a
    // 0.84 mN*m order-6 cogging torque found on top of h_pg, a stand-in for a theta_sw gain,
    // but not on top of the gain).
    if (best_pair && best_second != nullptr && !d.look_ahead->reaches_noise &&
        Clock::now() < search_end) {
      Profile held = profile;
      std::string instance;
      std::vector<std::string> addresses;
      std::vector<FreeParameter> held_free;
      held.model = CandidateModel(best_second->spec, profile.model, instance, addresses, held_free);
      for (std::size_t j = 0; j < held.model.num_parameters(); ++j) {
        const std::string name = held.model.ParameterName(j);
        const bool own = std::find(addresses.begin(), addresses.end(), name) != addresses.end() ||
                         (!instance.empty() && name.starts_with(instance + "."));
        if (own) held.model.SetParameter(j, best_pair->model.nominal()[best_pair->model.ParameterIndex(name)]);
      }
      std::vector<int> swaps, tried;  // not tried as firsts; tried, but not the pair's first
      for (std::size_t k = 0; k < outcomes.size(); ++k) {
        const std::string name = screening.candidates[k].spec.Name();
        if (!fitted[k] || !decisive(outcomes[k]) || name == best_second->spec.Name() ||
            static_cast<int>(k) == best_first) {
          continue;
        }
        const bool first =
            std::find(firsts.begin(), firsts.end(), static_cast<int>(k)) != firsts.end();
        (first ? tried : swaps).push_back(static_cast<int>(k));
      }
      std::sort(swaps.begin(), swaps.end(),
                [&](int x, int y) { return outcomes[x].bic < outcomes[y].bic; });
      if (swaps.size() > 2) swaps.resize(2);
      swaps.insert(swaps.end(), tried.begin(), tried.end());  // at most two more
      FitContext on_second = ctx;
      on_second.profile = &held;
      on_second.joint = LabParameters(profile);
      for (const std::string& a : addresses) on_second.joint.push_back(a);
      std::vector<const ScreenedCandidate*> swap_candidates;
      for (int k : swaps) swap_candidates.push_back(&screening.candidates[k]);
      on_second.deadline = search_end;
      const std::vector<CandidateOutcome> swapped =
          FitOnTop(swap_candidates, on_second, threads, d.evaluations);
      // Taken only when it reaches the noise: short of it the verdict stays unexplained, and the
      // look-ahead keeps describing what was found on top of the best.
      for (std::size_t q = 0; q < swaps.size(); ++q) {
        const CandidateOutcome& o = swapped[q];
        note_cut(o, "the fit of " + swap_candidates[q]->spec.Name() + " under " +
                        best_second->spec.Name());
        if (!o.ok || !(o.fit.chi2 < best_pair_chi2) || !(o.worst_ratio <= kExplainedRatio)) continue;
        best_pair_chi2 = o.fit.chi2;
        best_first = swaps[q];
        LookAhead la = MakeLookAhead(o, addresses, best_pair->discrete,
                                     outcomes[swaps[q]].fit.chi2, n);
        la.label = best_second->spec.label;
        la.channel = best_second->spec.channel;
        la.on_top_of = CandidateName(outcomes[swaps[q]]);
        d.look_ahead = la;
        report("look-ahead", &o);
      }
      // The first's order again, given the second. A weak cogging torque fitted alone settles
      // at an order that stands in for the other effect (seed 8128's 0.84 mN*m order-6 torque
      // under a 2.6 % theta_sw gain, fitted as order 2), and every joint refit after that frees
      // its A and phi, never N. So when the pair still misses the noise and its first is a
      // cogging torque, the order search runs again in full (with its phase continuation) on
      // top of the held second, readjusted linearly, and that pair is fitted jointly. When it
      // reaches the noise, round 1's cogging is refitted alone from the pair's point at the
      // pair's order: what --apply-best applies is then the first of a pair that reaches the
      // noise, not the stand-in.
      const int first_now = best_first;
      if (!d.look_ahead->reaches_noise && screening.candidates[first_now].spec.search_orders &&
          Clock::now() < search_end) {
        ScreenOptions again_options = so;
        again_options.only = {screening.candidates[first_now].spec.Name()};
        for (const std::string& a : addresses) again_options.joint.push_back(a);
        again_options.deadline = search_end;
        const std::string what = screening.candidates[first_now].spec.Name() + "'s order under " +
                                 best_second->spec.Name();
        try {
          const Screening again = Screen(held, runs, d.noise, again_options);
          d.evaluations += again.evaluations;
          if (again.partial) cut.push_back("the search of " + what + " (deadline)");
          if (!again.candidates.empty() && again.candidates.front().screened) {
            const ScreenedCandidate& cogging = again.candidates.front();
            const CandidateOutcome o =
                FitOnTop({&cogging}, on_second, threads, d.evaluations).front();
            note_cut(o, "the fit of " + what);
            if (o.ok && o.fit.chi2 < best_pair_chi2 && o.worst_ratio <= kExplainedRatio) {
              ScreenedCandidate carried = screening.candidates[first_now];
              std::vector<FreeParameter> alone_free;
              std::string alone_instance;
              std::vector<std::string> alone_addresses;
              const Model alone_model = CandidateModel(carried.spec, profile.model, alone_instance,
                                                       alone_addresses, alone_free);
              std::vector<double> values;
              for (const std::string& a : alone_addresses) {
                values.push_back(o.model.nominal()[o.model.ParameterIndex(a)]);
              }
              const int order = static_cast<int>(
                  std::lround(o.model.nominal()[o.model.ParameterIndex(o.instance + ".N")]));
              SimulationOptions sim = ScreeningSimulationOptions();
              sim.deadline = search_end;
              sim.cancel = options.cancel;
              const Evaluator alone_evaluator(alone_model, profile, runs, sim);
              const ResidualFunction alone_f(alone_evaluator, d.noise);
              ScreenPoint point{values, order, 0.0, 0.0};
              point.chi2 = CandidateChi2(alone_f, alone_model, alone_free, values,
                                         alone_model.ParameterIndex(alone_instance + ".N"), order,
                                         &point.early_chi2);
              ++d.evaluations;
              carried.points = {point};
              FitContext alone_ctx = ctx;
              alone_ctx.deadline = search_end;
              int e = 0;
              CandidateOutcome alone = FitCandidate(carried, alone_ctx, 1, 30, e);
              d.evaluations += e;
              note_cut(alone, "the refit of " + what);
              if (alone.ok) {
                alone.delta_bic = alone.bic - d.baseline_bic;
                alone.explained = share(alone.fit.chi2);
                const Model& lone = outcomes[first_now].model;
                const std::string stand_in =
                    "order " +
                    std::to_string(std::lround(
                        lone.nominal()[lone.ParameterIndex(outcomes[first_now].instance + ".N")]));
                outcomes[first_now] = std::move(alone);
                best_pair_chi2 = o.fit.chi2;
                best_first = first_now;
                LookAhead la = MakeLookAhead(o, addresses, best_pair->discrete,
                                             outcomes[first_now].fit.chi2, n);
                la.label = best_second->spec.label;
                la.channel = best_second->spec.channel;
                la.on_top_of = CandidateName(outcomes[first_now]);
                d.look_ahead = la;
                refound_order = true;
                refound_note = " It is fitted at the order N = " + std::to_string(order) +
                               " with which " + la.label + " on top reaches the noise; alone, " +
                               stand_in + " lowers BIC more by standing in for " + la.label + ".";
                report("look-ahead", &o);
              }
            }
          }
        } catch (const DeadlineExceeded&) {
          cut.push_back("the search of " + what + " (deadline)");
        } catch (const NumericalError&) {
          // the carried point cannot be simulated alone: the look-ahead stays as it was
        }
      }
    }
    if (refound_order && d.look_ahead->reaches_noise) {
      // The refitted cogging torque goes first, whatever its BIC alone.
      promoted = best_first;
      promoted_note = refound_note;
      best = best_first;
    } else if (best_first != best && d.look_ahead && d.look_ahead->reaches_noise) {
      // The runner-up goes first: ranked ahead of the best, whose BIC alone is lower.
      promoted = best_first;
      promoted_note = " It is ranked first although " + outcomes[best].label +
                      " alone lowers BIC more: with " + d.look_ahead->label +
                      " on top of it the residual reaches the noise, on top of " +
                      outcomes[best].label + " the best second effect does not.";
      best = best_first;
    }
  }
  if (best >= 0 && decisive(outcomes[best]) && outcomes[best].worst_ratio > kExplainedRatio) {
    if (!deeper_done) d.not_tried.push_back("self-check of " + outcomes[best].label + " (deadline)");
    if (!look_ahead_done) d.not_tried.push_back("look-ahead for a second effect (deadline)");
  }
  d.not_tried.insert(d.not_tried.end(), cut.begin(), cut.end());
  d.partial = !d.not_tried.empty() || screening.partial;

  // Usable candidates by BIC, then the others (screened only, failed fits, unidentifiable).
  const std::string promoted_name =
      promoted >= 0 ? outcomes[promoted].label + "@" + outcomes[promoted].channel : "";
  std::stable_sort(outcomes.begin(), outcomes.end(),
                   [](const CandidateOutcome& a, const CandidateOutcome& b) {
                     if (a.ok != b.ok) return a.ok;
                     return a.bic < b.bic;
                   });
  if (promoted >= 0) {
    const auto it = std::find_if(outcomes.begin(), outcomes.end(), [&](const CandidateOutcome& o) {
      return o.label + "@" + o.channel == promoted_name;
    });
    if (it != outcomes.end()) std::rotate(outcomes.begin(), it, it + 1);
  }
  std::optional<CompareReport> compare;
  if (Clock::now() < at(0.99)) {
    try {
      CompareOptions co;
      co.simulation.deadline = at(0.99);
      co.simulation.cancel = options.cancel;
      compare = RunCompare(profile, runs, co);
    } catch (const NumericalError&) {
    } catch (const DeadlineExceeded&) {
    }
  }
  for (CandidateOutcome& o : outcomes) o.evidence = Evidence(o, d, compare ? &*compare : nullptr);
  if (promoted >= 0 && !outcomes.empty()) outcomes.front().evidence += promoted_note;
  d.candidates = std::move(outcomes);

  const CandidateOutcome* top =
      !d.candidates.empty() && d.candidates.front().ok ? &d.candidates.front() : nullptr;
  const bool top_decisive = top != nullptr && IsDecisive(d, *top);
  const std::string partial_note =
      d.partial ? " (partial: the deadline of " + FormatNumber(options.deadline_seconds, 3) +
                      " s was reached; not tried: " + std::to_string(d.not_tried.size()) + ")"
                : "";
  auto name = [](const CandidateOutcome& o) {
    return o.kind == CandidateKind::kParameter ? "the right value of " + o.label : CandidateName(o);
  };
  if (d.baseline_worst_ratio <= kAdequateRatio && !top_decisive) {
    d.verdict = DiagnosisVerdict::kAdequate;
    d.summary = "The model explains the data down to the noise (worst trace and channel at " +
                FormatNumber(d.baseline_worst_ratio, 3) +
                "x the noise); no candidate is decisively better.";
  } else if (top_decisive && top->worst_ratio <= kExplainedRatio) {
    d.verdict = DiagnosisVerdict::kExplained;
    d.summary = "The model misses " + name(*top) + ": with it the residual falls from " +
                FormatNumber(d.baseline_worst_ratio, 3) + "x to " +
                FormatNumber(top->worst_ratio, 3) + "x the noise.";
  } else if (top_decisive && ((d.look_ahead && d.look_ahead->reaches_noise) ||
                              (!d.look_ahead && top->explained >= kPartlyExplainedShare))) {
    d.verdict = DiagnosisVerdict::kPartlyExplained;
    d.summary = "The model misses " + name(*top) + ", and more: with it the residual falls from " +
                FormatNumber(d.baseline_worst_ratio, 3) + "x to " +
                FormatNumber(top->worst_ratio, 3) + "x the noise (it removes " +
                FormatNumber(100 * top->explained, 3) +
                " % of the excess over the noise). Apply it and diagnose again";
    if (d.look_ahead) {
      d.summary += ": with " + d.look_ahead->label +
                   (d.look_ahead->channel.empty() ? "" : " on " + d.look_ahead->channel) +
                   " also added, the residual reaches " +
                   FormatNumber(d.look_ahead->worst_ratio, 3) + "x the noise" + ".";
    } else {
      d.summary += ".";
    }
  } else {
    d.verdict = DiagnosisVerdict::kUnexplained;
    d.summary =
        "No library candidate brings the residual to the noise: it is " +
        FormatNumber(d.baseline_worst_ratio, 3) + "x the noise" +
        (top != nullptr ? ", and the best candidate (" + top->label + ") gets it to " +
                              FormatNumber(top->worst_ratio, 3) + "x, removing " +
                              FormatNumber(100 * top->explained, 3) + " % of the excess"
                        : std::string()) +
        (d.look_ahead ? "; no pair of library effects reaches the noise either"
                        " (best: " +
                            d.look_ahead->label + " on top of " + d.look_ahead->on_top_of + ", " +
                            FormatNumber(d.look_ahead->worst_ratio, 3) + "x, removing " +
                            FormatNumber(100 * d.look_ahead->explained_of_rest, 3) +
                            " % of what the first leaves)"
                      : std::string()) +
        ". The missing effect is not in the library: write an expression effect.";
  }
  d.summary += partial_note;
  finish(d);
  return d;
}

namespace {

nlohmann::json DeviationJson(const ChannelDeviation& c) {
  return {{"rms", c.rms},
          {"max", c.max_abs},
          {"noise", c.noise},
          {"ratio", c.ratio},
          {"fit_percent", c.fit_percent}};
}

nlohmann::json DeviationsJson(const Deviations& d) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [c, dev] : d.pooled) out[c] = DeviationJson(dev);
  return out;
}

}  // namespace

std::string ToString(DiagnosisVerdict verdict) {
  return nlohmann::json(verdict).get<std::string>();
}

std::ostream& operator<<(std::ostream& out, DiagnosisVerdict verdict) {
  return out << ToString(verdict);
}

nlohmann::json DiagnosisToJson(const Diagnosis& d) {
  nlohmann::json j;
  j["verdict"] = d.verdict;
  j["summary"] = d.summary;
  j["noise"] = d.noise;
  j["baseline"] = DeviationsJson(d.baseline);
  j["baseline_worst_ratio"] = d.baseline_worst_ratio;  // over traces and channels
  j["residuals"] = d.residuals;
  j["thresholds"] = {{"adequate_ratio", kAdequateRatio},
                     {"explained_ratio", kExplainedRatio},
                     {"decisive_bic", kDecisiveBic},
                     {"material_chi2_fraction", kMaterialChi2Fraction}};
  j["candidates"] = nlohmann::json::array();
  for (const CandidateOutcome& o : d.candidates) {
    nlohmann::json c;
    c["kind"] = o.kind;
    c["effect"] = o.label;
    if (!o.channel.empty()) c["channel"] = o.channel;
    if (o.kind == CandidateKind::kEffect) c["name"] = o.instance;
    c["params"] = nlohmann::json::object();
    c["std_errors"] = nlohmann::json::object();
    for (const auto& [k, v] : o.discrete) c["params"][k] = v;
    for (const FittedParameter& p : o.fit.fitted) {
      if (std::find(o.refitted.begin(), o.refitted.end(), p.name) != o.refitted.end()) {
        c["refitted"][p.name] = p.value;
        continue;
      }
      const std::string key =
          o.kind == CandidateKind::kEffect ? p.name.substr(p.name.find('.') + 1) : p.name;
      c["params"][key] = p.value;
      c["std_errors"][key] = p.identifiable && std::isfinite(p.std_error)
                                 ? nlohmann::json(p.std_error)
                                 : nlohmann::json(nullptr);
      if (!p.identifiable) c["not_identifiable"][key] = p.problem;
      if (!p.at_bound.empty()) c["at_bound"][key] = p.at_bound;
    }
    c["after"] = DeviationsJson(o.after);
    c["worst_ratio"] = o.worst_ratio;  // after, over traces and channels
    c["bic"] = o.bic;
    c["delta_bic"] = o.delta_bic;
    c["ok"] = o.ok;
    c["stage"] = o.stage;
    c["explained"] = o.explained;  // share of the profile model's excess chi2 it removes
    c["self_check"] = {{"chi2", o.fit.chi2},
                       {"expected", static_cast<double>(d.residuals)},
                       {"z", o.noise_z}};
    c["fit"] = {{"status", o.fit.message}, {"evaluations", o.fit.evaluations}};
    c["warnings"] = o.fit.warnings;
    c["evidence"] = o.evidence;
    j["candidates"].push_back(std::move(c));
  }
  j["evaluations"] = d.evaluations;
  j["partial"] = d.partial;
  j["not_tried"] = d.not_tried;
  j["elapsed_seconds"] = d.elapsed_seconds;
  j["deadline_seconds"] = d.deadline_seconds;
  if (d.look_ahead) {
    j["look_ahead"] = {{"effect", d.look_ahead->label},
                       {"on_top_of", d.look_ahead->on_top_of},
                       {"params", d.look_ahead->params},
                       {"worst_ratio", d.look_ahead->worst_ratio},
                       {"reaches_noise", d.look_ahead->reaches_noise},
                       {"explained_of_rest", d.look_ahead->explained_of_rest}};
    if (!d.look_ahead->channel.empty()) j["look_ahead"]["channel"] = d.look_ahead->channel;
  } else {
    j["look_ahead"] = nullptr;
  }
  return j;
}

std::string CandidateChange(const CandidateOutcome& o) {
  if (o.kind == CandidateKind::kParameter) {
    const FittedParameter& p = o.fit.fitted.front();
    std::string s = p.name + " " + FormatNumber(o.original.front(), 4) + " -> " +
                    FormatNumber(p.value, 4) + " " + p.unit;
    for (std::size_t k = 1; k < o.fit.fitted.size(); ++k) {
      s += (k == 1 ? "; refitted " : ", ") + o.fit.fitted[k].name + " = " +
           FormatNumber(o.fit.fitted[k].value, 4) + " " + o.fit.fitted[k].unit;
    }
    return s;
  }
  std::string s = "added " + o.label + (o.channel.empty() ? "" : " on " + o.channel) + " (";
  bool first = true;
  for (const auto& [k, v] : o.discrete) {
    s += (first ? "" : ", ") + k + " = " + FormatNumber(v, 3);
    first = false;
  }
  std::string refitted;
  for (const FittedParameter& p : o.fit.fitted) {
    if (std::find(o.refitted.begin(), o.refitted.end(), p.name) != o.refitted.end()) {
      refitted += (refitted.empty() ? "; refitted " : ", ") + p.name + " = " +
                  FormatNumber(p.value, 4) + " " + p.unit;
      continue;
    }
    s += (first ? "" : ", ") + p.name.substr(p.name.find('.') + 1) + " = " +
         FormatNumber(p.value, 4) + " " + p.unit;
    first = false;
  }
  return s + ")" + refitted;
}

void ApplyCandidate(Profile& profile, const Diagnosis& d, const CandidateOutcome& o,
                    const std::vector<Measurement>& runs) {
  // A candidate whose per-trace residual the deadline left out (FinishOutcome) has no
  // deviations per run: the history needs them, so they are computed here, without a deadline.
  Deviations after = o.after;
  if (after.per_run.size() != runs.size()) after = ModelDeviations(o.model, profile, runs, d.noise);
  Deviations before = d.baseline;
  if (before.per_run.size() != runs.size()) {
    before = ModelDeviations(profile.model, profile, runs, d.noise);
  }
  RecordModelChange(profile, o.model, CandidateChange(o), runs, d.noise, before, after);
}

std::string DiagnosisText(const Diagnosis& d) {
  std::ostringstream s;
  s << "verdict: " << d.verdict << (d.partial ? " (partial)" : "") << "\n"
    << d.summary << "\n";
  for (const std::string& t : d.not_tried) s << "  not tried: " << t << "\n";
  s << "(" << FormatNumber(d.elapsed_seconds, 3) << " s of a "
    << FormatNumber(d.deadline_seconds, 3) << " s deadline, " << d.evaluations
    << " model evaluations)\n\nnoise (estimated from the data):";
  for (const auto& [c, v] : d.noise) s << "  " << c << " " << FormatNumber(v, 3);
  s << "\nprofile model: worst residual " << FormatNumber(d.baseline_worst_ratio, 3)
    << "x the noise\n\n";
  s << "rank  candidate                      BIC change  worst ratio  fitted\n";
  int rank = 0;
  for (const CandidateOutcome& o : d.candidates) {
    const std::string name = o.label + (o.channel.empty() ? "" : "@" + o.channel);
    // fmt::bytes: padded by bytes, as printf's %-30s was (a plain string pads by display width).
    s << fmt::format("{:>4}  {:<30} {:>11.4g}  {:>11.3g}  ", ++rank, fmt::bytes(name), o.delta_bic,
                     o.worst_ratio);
    for (const auto& [k, v] : o.discrete) s << k << "=" << FormatNumber(v, 3) << " ";
    for (const FittedParameter& p : o.fit.fitted) {
      s << FormatValue(p) << (p.identifiable ? "" : " (not identifiable)") << "  ";
    }
    s << "\n";
    if (rank <= 3) s << "      " << o.evidence << "\n";
  }
  return s.str();
}

}  // namespace epsqc
