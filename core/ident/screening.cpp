#include "core/ident/screening.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <nlopt.hpp>
#include <numbers>
#include <optional>
#include <set>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/effects/registry.hpp"

namespace epsqc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::vector<double> LogGrid(double lo, double hi, int n) {
  std::vector<double> g;
  for (int k = 0; k < n; ++k) g.push_back(lo * std::pow(hi / lo, k / double(n - 1)));
  return g;
}

std::vector<std::vector<double>> Single(const std::vector<double>& values) {
  std::vector<std::vector<double>> out;
  for (double v : values) out.push_back({v});
  return out;
}

SearchDim LogDim(std::string name, double lo, double hi, double scale) {
  return {std::move(name), lo, hi, true, false, scale};
}

}  // namespace

SearchDim DeadZoneWidthDim() { return LogDim("b", 1e-5, 0.05, 1e-3); }

std::vector<CandidateSpec> BuildCandidates(const Profile& profile,
                                           const std::vector<Measurement>& runs,
                                           const std::map<std::string, double>& noise,
                                           bool parameters,
                                           const std::vector<std::string>& extra_parameters,
                                           bool friction_level) {
  const Model& model = profile.model;
  std::vector<CandidateSpec> out;
  auto absent = [&](const std::string& type) { return model.FindEffect(type) < 0; };
  auto effect = [&](const std::string& type, std::vector<SearchDim> dims,
                    std::vector<std::vector<double>> design) {
    CandidateSpec c;
    c.kind = CandidateKind::kEffect;
    c.label = type;
    c.effect = {{"type", type}};
    c.dims = std::move(dims);
    c.design = std::move(design);
    return c;
  };
  // The search boxes: from far below anything a station could see (at the noise of a 1 kHz EOL
  // trace) to far beyond a unit that would still assemble.
  if (absent("column_coulomb")) {  // T [N*m]: column bearing / seal friction
    out.push_back(
        effect("column_coulomb", {LogDim("T", 1e-4, 1.0, 0.01)}, Single(LogGrid(3e-4, 0.3, 10))));
  }
  if (absent("load_dependent_friction") && !absent("lugre_worm")) {  // kappa [1/(N*m)]
    out.push_back(effect("load_dependent_friction", {LogDim("kappa", 0.01, 100, 1.0)},
                         Single(LogGrid(0.03, 30, 10))));
  }
  if (absent("lugre_worm")) {  // a frictionless profile: the worm friction itself
    CandidateSpec c = effect("lugre_worm",
                             {LogDim("F_C", 0.01, 100, 1.0), LogDim("F_S", 0.01, 150, 1.0),
                              SearchDim{"sigma2", 0.0, 10.0, false, false, 0.4}},
                             {});
    for (double F : LogGrid(0.1, 10, 5)) c.design.push_back({F, 1.5 * F, 0.4});
    out.push_back(std::move(c));
  }
  if (absent("motor_cogging")) {  // A [N*m] at the motor, phi [rad]; N searched
    CandidateSpec c =
        effect("motor_cogging",
               {LogDim("A", 1e-4, 0.2, 0.01),
                SearchDim{"phi", -std::numbers::pi, std::numbers::pi, false, true, 1.0}},
               {});
    c.search_orders = true;
    out.push_back(std::move(c));
  }
  if (absent("rack_backlash")) {  // b [rad] of pinion angle, total width of the dead zone
    out.push_back(effect("rack_backlash", {DeadZoneWidthDim()}, Single(LogGrid(3e-5, 2e-2, 12))));
  }
  if (absent("rack_coulomb")) {  // F [N] on the rack
    out.push_back(
        effect("rack_coulomb", {LogDim("F", 0.1, 1e4, 10.0)}, Single(LogGrid(0.3, 3e3, 14))));
  }
  // Sensor effects, once per measured channel that has none of that type yet.
  std::vector<std::string> channels;
  for (const Measurement& m : runs) {
    for (const std::string& ch : ComparedChannels(m.trace)) {
      if (std::find(channels.begin(), channels.end(), ch) == channels.end()) channels.push_back(ch);
    }
  }
  for (const std::string& type : {std::string("sensor_delay"), std::string("sensor_gain")}) {
    for (const std::string& ch : channels) {
      bool present = false;
      for (const auto& e : model.effects()) {
        present |= e->type() == type && SensedChannel(*e) == ch;
      }
      if (present) continue;
      const double sigma = noise.contains(ch) && noise.at(ch) > 0 ? noise.at(ch) : 1.0;
      CandidateSpec c =
          type == "sensor_delay"  // tau [s]: from a tenth of a sample at 1 kHz to 50 ms
              ? effect(type, {LogDim("tau", 5e-5, 0.05, 1e-3)}, Single(LogGrid(1e-4, 0.03, 10)))
              : effect(type,  // gain [-], offset [channel unit]
                       {SearchDim{"gain", -0.5, 0.5, false, false, 0.01},
                        SearchDim{"offset", -100 * sigma, 100 * sigma, false, false, sigma}},
                       {{0.0, 0.0}});
      c.linear_gain = type == "sensor_gain";
      c.channel = ch;
      c.effect["channel"] = ch;
      c.effect["name"] = type + "_" + ch;
      out.push_back(std::move(c));
    }
  }
  // Library effects without a tailored box above (a built-in effect added later): every
  // continuous parameter free, the first searched over decades inside its bounds.
  static const std::set<std::string_view> kTailored = {
      "column_coulomb", "expression",    "load_dependent_friction",
      "lugre_worm",     "motor_cogging", "rack_backlash",
      "rack_coulomb",   "sensor_delay",  "sensor_gain"};
  for (const EffectType& type : EffectTypes()) {
    if (kTailored.contains(type.name) || !absent(std::string(type.name))) continue;
    const nlohmann::json j = {{"type", std::string(type.name)}};
    std::shared_ptr<const Effect> probe;
    try {
      probe = MakeEffect({j, "candidate", ""});
    } catch (const InputError&) {
      continue;  // needs options the lab cannot guess
    }
    CandidateSpec c = effect(std::string(type.name), {}, {});
    std::vector<double> defaults;
    for (const ParamSpec& ps : probe->params()) {
      if (ps.integer) continue;
      const double s = std::abs(ps.default_value) > 0 ? std::abs(ps.default_value) : 1.0;
      const double lo = std::isfinite(ps.lower) ? ps.lower : -1e6 * s;
      const double hi = std::isfinite(ps.upper) ? ps.upper : 1e6 * s;
      c.dims.push_back({ps.name, lo, hi, false, false, s});
      defaults.push_back(ps.default_value);
    }
    if (c.dims.empty()) continue;
    for (int e = -6; e <= 6; ++e) {
      std::vector<double> start = defaults;
      start[0] = std::pow(10.0, e);
      if (start[0] >= c.dims[0].lo && start[0] <= c.dims[0].hi) c.design.push_back(start);
    }
    if (c.design.empty()) c.design.push_back(defaults);
    out.push_back(std::move(c));
  }
  std::vector<std::string> drifts;
  if (parameters) {
    // Design constants are not drift candidates: the gear ratio, the C-factor, the worm radius
    // and lead angle are set by the drawing and checked at incoming inspection, and every one of
    // them scales the friction torque or the travel, so a "drifted" r_worm or gamma would soak
    // up any friction effect (a rack friction read as r_worm = 1.09x) and hide the real cause.
    static const std::set<std::string> kDesignConstants = {"i", "r", "r_worm", "gamma"};
    for (const ParamSpec& spec : BaseParamSpecs()) {
      if (!kDesignConstants.contains(spec.name)) drifts.push_back(spec.name);
    }
  }
  for (const std::string& address : extra_parameters) {
    if (std::find(drifts.begin(), drifts.end(), address) == drifts.end()) drifts.push_back(address);
  }
  {  // a drift of a parameter: factors 0.2..5 of the profile's value
    for (const std::string& address : drifts) {
      const std::size_t index = model.ParameterIndex(address);
      const ParamSpec& spec = model.ParameterSpec(index);
      if (spec.integer) continue;
      const double v = model.nominal()[index];
      CandidateSpec c;
      c.kind = CandidateKind::kParameter;
      c.label = address;
      if (v > 0) {
        c.dims = {LogDim(address, 0.2 * v, 5 * v, v)};
        for (double factor : {0.5, 0.75, 4.0 / 3.0, 2.0}) c.design.push_back({factor * v});
      } else {  // a parameter at 0 (or negative): a linear box around it
        const double s = std::abs(v) > 0 ? std::abs(v) : 1.0;
        c.dims = {SearchDim{address, v - 4 * s, v + 4 * s, false, false, s}};
        for (double d : {-1.0, -0.3, 0.3, 1.0}) c.design.push_back({v + d * s});
      }
      // Keep the box inside the parameter's own bounds.
      c.dims[0].lo = std::max(c.dims[0].lo, std::isfinite(spec.lower) ? spec.lower : -kInf);
      c.dims[0].hi = std::min(c.dims[0].hi, std::isfinite(spec.upper) ? spec.upper : kInf);
      out.push_back(std::move(c));
    }
  }
  // The worm gear's friction level: a worse (or better) worm mesh moves its Coulomb and its
  // stiction force together, so F_C alone stands in for it only in part (and a rack friction
  // may fit a doubled F_C and F_S better than F_C alone does).
  if (const int worm = model.FindEffect("lugre_worm"); friction_level && worm >= 0) {
    const std::string instance = model.effects()[static_cast<std::size_t>(worm)]->name();
    CandidateSpec c;
    c.kind = CandidateKind::kParameter;
    c.label = instance + "." + std::string(kFrictionLevel);
    c.scaled = {instance + ".F_C", instance + ".F_S"};
    c.dims = {LogDim("factor", 0.2, 5.0, 1.0)};
    for (double factor : {0.5, 0.75, 4.0 / 3.0, 2.0}) c.design.push_back({factor});
    bool positive = true;
    for (const std::string& address : c.scaled) {
      positive &= model.nominal()[model.ParameterIndex(address)] > 0;
    }
    if (positive) out.push_back(std::move(c));  // a frictionless worm has no level to scale
  }
  return out;
}

int ScreeningEvaluations(const CandidateSpec& spec, const ScreenOptions& options) {
  if (spec.linear_gain) return 0;
  if (spec.search_orders) {
    if (options.cogging_refine_evaluations > 0) return -1;
    return std::max(0, options.max_cogging_order) * 2 *
               static_cast<int>(options.cogging_probes.size()) +
           3 * std::max(0, std::min(options.cogging_orders_refined, options.max_cogging_order));
  }
  return static_cast<int>(spec.design.size()) + (spec.dims.size() == 1 ? 1 : 0);
}

Model CandidateModel(const CandidateSpec& spec, const Model& base, std::string& instance,
                     std::vector<std::string>& addresses, std::vector<FreeParameter>& free) {
  Model model = base;
  instance.clear();
  if (spec.kind == CandidateKind::kEffect) {
    model = model.With(
        std::shared_ptr<const Effect>(MakeEffect({spec.effect, "candidate " + spec.label, ""})));
    instance = model.effects().back()->name();
  }
  addresses.clear();
  free.clear();
  if (!spec.scaled.empty()) {  // a group: the factor moves each of them
    for (const std::string& address : spec.scaled) {
      addresses.push_back(address);
      const std::size_t index = model.ParameterIndex(address);
      free.push_back({index, std::max(std::abs(model.nominal()[index]), 1e-12)});
    }
    return model;
  }
  for (const SearchDim& d : spec.dims) {
    addresses.push_back(spec.kind == CandidateKind::kEffect ? instance + "." + d.name : d.name);
    free.push_back({model.ParameterIndex(addresses.back()), d.scale});
  }
  return model;
}

namespace {
std::vector<double> CandidateParameters(const Model& model, const std::vector<FreeParameter>& free,
                                        const std::vector<double>& values, std::size_t order_index,
                                        int order) {
  std::vector<double> p = model.nominal();
  for (std::size_t j = 0; j < free.size(); ++j) p[free[j].index] = values[j];
  if (order > 0) p[order_index] = order;
  return p;
}
}  // namespace

double CandidateChi2Within(const ResidualFunction& f, const Model& model,
                           const std::vector<FreeParameter>& free,
                           const std::vector<double>& values, std::size_t order_index, int order,
                           double horizon) {
  std::vector<double> r;
  f.EvaluateWithin(CandidateParameters(model, free, values, order_index, order), horizon, r);
  return ChiSquareWithin(r, f.progress(), horizon);
}

double CandidateChi2(const ResidualFunction& f, const Model& model,
                     const std::vector<FreeParameter>& free, const std::vector<double>& values,
                     std::size_t order_index, int order, double* early, double horizon) {
  const std::vector<double> p = CandidateParameters(model, free, values, order_index, order);
  std::vector<double> r;
  f.Evaluate(p, r);
  if (early != nullptr) *early = ChiSquareWithin(r, f.progress(), horizon);
  double s = 0;
  for (double v : r) s += v * v;
  return s;
}

namespace {

// Cogging orders scored by the chi2 a small-amplitude linear fit removes (see the file
// comment), with the amplitude and phase that fit predicts, once per probe amplitude.
struct OrderScore {
  int order = 0;
  double removed = 0;  // the most chi2 a linear fit removes, over the probe amplitudes
  std::vector<std::pair<double, double>> predicted;  // (A [N*m], phi [rad]) per probe amplitude
};

std::vector<OrderScore> ScoreOrders(const ResidualFunction& f, const Model& model,
                                    const std::string& instance, int max_order,
                                    const std::vector<double>& probes,
                                    const std::vector<double>& r0, int threads, int& evaluations) {
  const std::vector<double> base = model.nominal();
  const std::size_t iA = model.ParameterIndex(instance + ".A");
  const std::size_t iN = model.ParameterIndex(instance + ".N");
  const std::size_t iphi = model.ParameterIndex(instance + ".phi");
  std::vector<OrderScore> by_order(static_cast<std::size_t>(std::max(0, max_order)));
  std::atomic<int> count{0};
  ParallelFor(max_order, threads, [&](int k) {
    const int N = k + 1;
    OrderScore& score = by_order[static_cast<std::size_t>(k)];
    score.order = N;
    std::vector<double> rs, rc;
    for (const double probe : probes) {
      std::vector<double> p = base;
      p[iA] = probe;
      p[iN] = N;
      p[iphi] = 0;
      count += 2;
      try {
        f.Evaluate(p, rs);
        p[iphi] = std::numbers::pi / 2;
        f.Evaluate(p, rc);
      } catch (const NumericalError&) {
        continue;
      }
      // r(a, b) ~ r0 - a*ds - b*dc with ds = r0 - rs, dc = r0 - rc: least squares in (a, b);
      // A sin(N i theta + phi) = A cos(phi) sin(.) + A sin(phi) cos(.), so a = A cos(phi) /
      // probe and b = A sin(phi) / probe.
      Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
      Eigen::Vector2d g = Eigen::Vector2d::Zero();
      for (std::size_t j = 0; j < r0.size(); ++j) {
        const Eigen::Vector2d d(r0[j] - rs[j], r0[j] - rc[j]);
        M += d * d.transpose();
        g += d * r0[j];
      }
      if (!(M.determinant() > 0)) continue;
      const Eigen::Vector2d ab = M.ldlt().solve(g);
      score.removed = std::max(score.removed, g.dot(ab));
      score.predicted.emplace_back(probe * std::hypot(ab[0], ab[1]), std::atan2(ab[1], ab[0]));
    }
  });
  evaluations += count;
  std::vector<OrderScore> scores;
  for (OrderScore& score : by_order) {
    if (!score.predicted.empty()) scores.push_back(std::move(score));
  }
  std::stable_sort(scores.begin(), scores.end(),
                   [](const OrderScore& a, const OrderScore& b) { return a.removed > b.removed; });
  return scores;
}

// sensor_gain in closed form: over the channel's samples r = r0 - (gain * y_model + offset) /
// sigma, a linear least-squares problem in (gain, offset).
ScreenPoint LinearGain(const CandidateSpec& spec, const std::vector<Measurement>& runs,
                       const std::vector<Trace>& model_out, double sigma, double chi2_0,
                       const Eigen::MatrixXd& joint_basis, const std::vector<double>& r0) {
  Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (std::size_t r = 0; r < runs.size(); ++r) {
    if (!runs[r].trace.has_channel(spec.channel)) continue;
    const std::vector<double>& y = runs[r].trace.channel(spec.channel);
    const std::vector<double>& ym = model_out[r].channel(spec.channel);
    for (std::size_t k = 0; k < y.size(); ++k) {
      const Eigen::Vector2d d(ym[k] / sigma, 1.0 / sigma);
      M += d * d.transpose();
      g += d * ((y[k] - ym[k]) / sigma);
    }
  }
  ScreenPoint p;
  p.values = {0.0, 0.0};
  p.chi2 = chi2_0;
  if (joint_basis.cols() > 0) {
    // With the joint parameters readjusted too: the gain's and offset's columns and r0 in the
    // residual vector's layout (run by run, channel by channel), projected off their span Q.
    const Eigen::Index n = static_cast<Eigen::Index>(r0.size());
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(n, 2);
    Eigen::Index k = 0;
    for (std::size_t r = 0; r < runs.size(); ++r) {
      for (const std::string& c : ComparedChannels(runs[r].trace)) {
        const std::vector<double>& ym = model_out[r].channel(c);
        const std::size_t samples = runs[r].trace.channel(c).size();
        for (std::size_t i = 0; i < samples && k < n; ++i, ++k) {
          if (c != spec.channel) continue;
          G(k, 0) = (i < ym.size() ? ym[i] : 0.0) / sigma;
          G(k, 1) = 1.0 / sigma;
        }
      }
    }
    const Eigen::Map<const Eigen::VectorXd> rv(r0.data(), n);
    const Eigen::VectorXd rp = rv - joint_basis * (joint_basis.transpose() * rv);
    const Eigen::MatrixXd Gp = G - joint_basis * (joint_basis.transpose() * G);
    M = Gp.transpose() * Gp;
    g = Gp.transpose() * rp;
    chi2_0 = rp.squaredNorm();
  }
  if (!(M.determinant() > 0)) return p;
  Eigen::Vector2d x = M.ldlt().solve(g);
  x[0] = std::clamp(x[0], spec.dims[0].lo, spec.dims[0].hi);
  x[1] = std::clamp(x[1], spec.dims[1].lo, spec.dims[1].hi);
  // chi2(x) = chi2_0 - 2 g.x + x' M x (exact: the model is linear in (gain, offset)).
  p.values = {x[0], x[1]};
  p.chi2 = chi2_0 - 2 * g.dot(x) + x.dot(M * x);
  return p;
}

// The vertex of the parabola through the best 1-D point and its neighbours, in the search's
// coordinate (log(p) for a log dim); nullopt at an edge or for a non-convex triple.
std::optional<double> ParabolicStep(const SearchDim& dim, std::vector<ScreenPoint> points) {
  if (points.size() < 3) return std::nullopt;
  auto x = [&](const ScreenPoint& p) { return dim.log ? std::log(p.values[0]) : p.values[0]; };
  std::sort(points.begin(), points.end(),
            [&](const ScreenPoint& a, const ScreenPoint& b) { return x(a) < x(b); });
  std::size_t k = 0;
  for (std::size_t j = 1; j < points.size(); ++j) {
    if (points[j].chi2 < points[k].chi2) k = j;
  }
  if (k == 0 || k + 1 == points.size()) return std::nullopt;
  const double x0 = x(points[k - 1]), x1 = x(points[k]), x2 = x(points[k + 1]);
  const double y0 = points[k - 1].chi2, y1 = points[k].chi2, y2 = points[k + 1].chi2;
  const double den = (x0 - x1) * (x0 - x2) * (x1 - x2);
  const double a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den;
  const double b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den;
  if (!(a > 0)) return std::nullopt;
  const double v = std::clamp(-b / (2 * a), x0, x2);
  return dim.log ? std::exp(v) : v;
}

// One screened point of a candidate: its chi2 (after the joint parameters' readjustment when
// there are any) and early chi2, appended to `out`; a point that cannot be simulated leaves
// `problem`. Thread-safe (const; writes only its arguments).
struct PointEvaluator {
  const ResidualFunction& f;
  const Model& model;
  const std::vector<FreeParameter>& free;
  const Eigen::MatrixXd& joint_basis;
  std::size_t order_index;  // motor_cogging: index of N, else 0
  bool factor = false;      // a group (CandidateSpec::scaled): values[0] scales every free one

  std::vector<double> Parameters(const std::vector<double>& values, int order) const {
    if (!factor) return CandidateParameters(model, free, values, order_index, order);
    std::vector<double> p = model.nominal();
    for (const FreeParameter& fp : free) p[fp.index] *= values[0];
    return p;
  }

  void operator()(const std::vector<double>& values, int order, std::vector<ScreenPoint>& out,
                  std::string& problem) const {
    try {
      double early = kInf;
      double chi2 = 0;
      if (joint_basis.cols() == 0 && !factor) {
        chi2 = CandidateChi2(f, model, free, values, order_index, order, &early);
      } else {
        std::vector<double> r;
        f.Evaluate(Parameters(values, order), r);
        const Eigen::Map<const Eigen::VectorXd> rv(r.data(), static_cast<Eigen::Index>(r.size()));
        // chi2 after the joint parameters' best linear readjustment: |r|^2 - |Q^T r|^2
        chi2 = std::max(0.0, rv.squaredNorm() - (joint_basis.transpose() * rv).squaredNorm());
        early = ChiSquareWithin(r, f.progress(), kEarlyHorizon);
      }
      out.push_back({values, order, chi2, early});
    } catch (const NumericalError& e) {
      problem = e.what();
    }
  }
};

// One cogging order's points, evaluations and problem, filled by one thread at a time.
struct OrderWork {
  std::vector<ScreenPoint> points;
  int evaluations = 0;
  std::string problem;
  const ScreenPoint* best() const {
    const ScreenPoint* b = nullptr;
    for (const ScreenPoint& p : points) {
      if (b == nullptr || p.chi2 < b->chi2) b = &p;
    }
    return b;
  }
  double best_chi2() const { return best() != nullptr ? best()->chi2 : kInf; }
};

// The phase continuation of the cogging search (see the file comment): for a weak cogging
// torque (~1 mN*m) the chi2's well in phi is narrow over the whole test (<15-30 degrees at
// orders 6-7, narrower than the phase scan's 30-degree spacing, with stick-slip roughness
// around it that traps a local search) but ~90 degrees wide over the first quarter of every
// run, where the trajectories have not yet parted; early on, though, the orders are not yet
// told apart. So every order gets a 12-phase scan over the first 25 % of the runs at the
// amplitude of the best point so far, Levenberg-Marquardt in (A, phi) from its two best phases
// over the first 25 % and then 40 % (FitWithin, kLevelEvaluations simulations a level, the
// simulations stopping at the horizon); the kContinued orders best over 40 % follow their
// point as the horizon grows to the whole test (55, 70, 85, 100 %), each ending with one
// whole-test point added to its work. Measured on the scratch prototype of this stage: a
// 0.67 mN*m order-7 cogging and a 0.84 mN*m order-6 one, both of which the scans and BOBYQA
// missed (found as orders 14 and 8), ranked first at 1.00x the noise from starting amplitudes
// 1x and 2x the truth (the 0.84 mN*m one from 0.5x too; the other from 0.5x went to order 16
// at 1.08x), the true order second or first over 25 % and first from 40 % on.
// Deterministic (fixed budgets, each order on one thread); DeadlineExceeded propagates.
void ContinueCoggingPhases(std::map<int, OrderWork>& work, const PointEvaluator& evaluate,
                           const SearchDim& a_dim, const Eigen::MatrixXd& joint_basis,
                           int threads) {
  constexpr int kPhases = 12;
  constexpr int kStarts = 2;
  constexpr int kLevelEvaluations = 12;
  constexpr std::size_t kContinued = 8;
  const std::vector<double> early_levels = {0.25, 0.4};
  const std::vector<double> late_levels = {0.55, 0.7, 0.85, 1.0};
  const ResidualFunction& f = evaluate.f;
  // The joint basis restricted to the samples within each horizon, orthonormalised again.
  std::map<double, Eigen::MatrixXd> bases;
  if (joint_basis.cols() > 0) {
    for (const std::vector<double>* levels : {&early_levels, &late_levels}) {
      for (const double h : *levels) {
        Eigen::MatrixXd B = joint_basis;
        for (Eigen::Index k = 0; k < B.rows(); ++k) {
          if (f.progress()[static_cast<std::size_t>(k)] > h) B.row(k).setZero();
        }
        const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(B);
        const Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(B.rows(), B.cols());
        bases[h] = Q.leftCols(qr.rank());
      }
    }
  }
  auto basis_at = [&](double h) -> const Eigen::MatrixXd* {
    const auto it = bases.find(h);
    return it == bases.end() ? nullptr : &it->second;
  };
  // chi2 over the first h of the runs at (A, phi), after the joint readjustment
  auto chi2_within = [&](const std::vector<double>& p, double h) {
    std::vector<double> r;
    f.EvaluateWithin(p, h, r);
    const Eigen::Map<const Eigen::VectorXd> rv(r.data(), static_cast<Eigen::Index>(r.size()));
    const Eigen::MatrixXd* B = basis_at(h);
    return std::max(0.0,
                    rv.squaredNorm() - (B != nullptr ? (B->transpose() * rv).squaredNorm() : 0.0));
  };
  double A0 = a_dim.lo;
  double best = kInf;
  for (const auto& [order, w] : work) {
    if (w.best() != nullptr && w.best()->chi2 < best) {
      best = w.best()->chi2;
      A0 = w.best()->values[0];
    }
  }
  A0 = std::clamp(A0, a_dim.lo, a_dim.hi);
  struct Track {
    int order = 0;
    std::vector<double> params;  // the model's parameter vector of the point followed
    double chi2 = kInf;          // over the last level reached
  };
  std::vector<int> orders;
  for (const auto& [order, w] : work) orders.push_back(order);
  std::vector<Track> tracks(orders.size());
  auto follow = [&](OrderWork& w, std::vector<double> p, const std::vector<double>& levels,
                    double& chi2) {
    chi2 = kInf;
    for (const double h : levels) {
      p = FitWithin(f, p, evaluate.free, h, kLevelEvaluations, w.evaluations, basis_at(h), &chi2);
    }
    return p;
  };
  ParallelFor(static_cast<int>(orders.size()), threads, [&](int k) {
    const int order = orders[static_cast<std::size_t>(k)];
    OrderWork& w = work.at(order);
    Track& t = tracks[static_cast<std::size_t>(k)];
    t.order = order;
    std::vector<std::pair<double, double>> scan;  // (chi2 over 25 %, phi)
    for (int j = 0; j < kPhases; ++j) {
      const double phi = -std::numbers::pi + 2 * std::numbers::pi * j / kPhases;
      ++w.evaluations;
      try {
        scan.emplace_back(chi2_within(CandidateParameters(evaluate.model, evaluate.free, {A0, phi},
                                                          evaluate.order_index, order),
                                      early_levels.front()),
                          phi);
      } catch (const NumericalError&) {
      }
    }
    std::sort(scan.begin(), scan.end());
    for (std::size_t s = 0; s < std::min<std::size_t>(kStarts, scan.size()); ++s) {
      try {
        double chi2 = kInf;
        std::vector<double> p =
            follow(w,
                   CandidateParameters(evaluate.model, evaluate.free, {A0, scan[s].second},
                                       evaluate.order_index, order),
                   early_levels, chi2);
        if (chi2 < t.chi2) {
          t.chi2 = chi2;
          t.params = std::move(p);
        }
      } catch (const NumericalError&) {
      }
    }
  });
  std::erase_if(tracks, [](const Track& t) { return t.params.empty(); });
  std::stable_sort(tracks.begin(), tracks.end(),
                   [](const Track& a, const Track& b) { return a.chi2 < b.chi2; });
  tracks.resize(std::min(tracks.size(), kContinued));
  ParallelFor(static_cast<int>(tracks.size()), threads, [&](int k) {
    Track& t = tracks[static_cast<std::size_t>(k)];
    OrderWork& w = work.at(t.order);
    try {
      t.params = follow(w, t.params, late_levels, t.chi2);
    } catch (const NumericalError&) {
    }
    const double A = t.params[evaluate.free[0].index];
    const double phi = std::remainder(t.params[evaluate.free[1].index], 2 * std::numbers::pi);
    ++w.evaluations;
    evaluate({A, phi}, t.order, w.points, w.problem);  // the whole-test point, as the search ranks
  });
}

// The motor_cogging search over its orders (see the file comment), the orders' work spread
// over the threads; every point evaluated is added to c.points. Throws DeadlineExceeded after
// adding what was evaluated.
void SearchCoggingOrders(ScreenedCandidate& c, const PointEvaluator& evaluate,
                         const ScreenOptions& options, const std::vector<double>& r0, double chi2_0,
                         std::string& problem) {
  const CandidateSpec& spec = c.spec;
  const SearchDim& a_dim = spec.dims[0];
  const int threads = ThreadCount(options.threads);
  std::vector<OrderScore> orders =
      ScoreOrders(evaluate.f, evaluate.model, c.instance, options.max_cogging_order,
                  options.cogging_probes, r0, threads, c.evaluations);
  if (options.cogging_refine_evaluations <= 0) {
    // No scan and no local search (the line's probable causes, ~1 s): the best orders by the
    // probes, each at its predicted point and at 1/3 and 3x its amplitude.
    const int k_end =
        std::min<int>(options.cogging_orders_refined, static_cast<int>(orders.size()));
    for (int k = 0; k < k_end; ++k) {
      const auto [A, phi] = orders[k].predicted.front();
      for (double factor : {1.0, 1.0 / 3.0, 3.0}) {
        ++c.evaluations;
        evaluate({std::clamp(factor * A, a_dim.lo, a_dim.hi), phi}, orders[k].order, c.points,
                 problem);
      }
    }
    return;
  }
  std::map<int, OrderWork> work;
  for (const OrderScore& s : orders) work[s.order];
  auto eval = [&](OrderWork& w, const std::vector<double>& values, int order) {
    ++w.evaluations;
    evaluate(values, order, w.points, w.problem);
  };
  auto merge = [&] {
    for (auto& [order, w] : work) {
      c.points.insert(c.points.end(), w.points.begin(), w.points.end());
      c.evaluations += w.evaluations;
      if (!w.problem.empty()) problem = w.problem;
    }
  };
  try {
    // The scan. Friction makes the response to a cogging torque non-linear even at a probe's
    // amplitude: while the motor sticks in the worm's friction a small torque moves nothing,
    // and the probes' prediction of the amplitude (and, at the larger probe, of the phase) can
    // be far off; the linear "removed" then ranks the true order below others (a 4 mN*m
    // order-8 cogging under the paper's friction ranked 20th at a 1 mN*m probe). So every
    // order is simulated at each probe's predicted phase at 1x and 3x its predicted amplitude,
    // and ranked by the chi2 that reaches as well as by the probes' "removed".
    ParallelFor(static_cast<int>(orders.size()), threads, [&](int k) {
      const OrderScore& s = orders[static_cast<std::size_t>(k)];
      OrderWork& w = work.at(s.order);
      for (const auto& [A, phi] : s.predicted) {
        for (double factor : {1.0, 3.0}) {
          eval(w, {std::clamp(factor * A, a_dim.lo, a_dim.hi), phi}, s.order);
        }
      }
    });
    // Neither ranking is safe alone: under stiction the probes can mispredict the phase too (a
    // 1 mN*m order-12 cogging: both probes' phases 1 rad off, its scan poor, while its "removed"
    // was among the best). So the orders are taken from both rankings in turn, the scan's first.
    std::vector<OrderScore> by_scan = orders;  // `orders` is by the probes' "removed"
    std::stable_sort(by_scan.begin(), by_scan.end(), [&](const OrderScore& x, const OrderScore& y) {
      return work.at(x.order).best_chi2() < work.at(y.order).best_chi2();
    });
    std::vector<int> ranked;
    for (std::size_t k = 0; k < orders.size(); ++k) {
      for (const int order : {by_scan[k].order, orders[k].order}) {
        if (std::find(ranked.begin(), ranked.end(), order) == ranked.end()) ranked.push_back(order);
      }
    }
    // A strong cogging torque traps the motor in its detents and no linear prediction holds;
    // and over the fraction of a motor revolution a test travels, orders N and N +- 1 differ
    // little at first order. So the best orders so ranked, a batch at a time, get
    //  - a phase scan: 12 phases 30 degrees apart at the amplitude of the order's best point,
    //    a global look along the narrow direction (the chi2 valley is broad in log A and ~0.5
    //    rad wide in phi; a probe's phase can be 1 rad off), and
    //  - an amplitude scan at the best phase (below); then the best ten by then
    //  - a short bounded local search each (NLopt BOBYQA in (log A, phi) from the order's best
    //    point), the best four of the first batch by then with twice the budget (a trapped
    //    motor needs it).
    // The first batch is twice the size of the later ones for the two scans, which are cheap
    // next to the local searches. When a batch leaves cogging removing most of the excess but
    // not down to the noise, the ranking may have missed the order (at orders of ~10 and more
    // the response is mostly the detents' static shift of where the motor rests, which any
    // order mimics at first order): the next batch is refined too, up to all.
    const double n = static_cast<double>(evaluate.f.size());
    auto cogging_unresolved = [&]() {
      double best = kInf;
      for (const auto& [order, w] : work) best = std::min(best, w.best_chi2());
      return options.cogging_extend && chi2_0 > n && best > 1.2 * n &&
             (chi2_0 - best) > 0.8 * (chi2_0 - n);
    };
    constexpr int kPhases = 12;
    const std::size_t batch_size =
        static_cast<std::size_t>(std::max(1, options.cogging_orders_refined));
    for (std::size_t first = 0; first < ranked.size();) {
      if (first > 0 && !cogging_unresolved()) break;
      const std::size_t scanned = first == 0 ? 2 * batch_size : batch_size;
      std::vector<int> batch;
      for (std::size_t k = first; k < std::min(ranked.size(), first + scanned); ++k) {
        if (work.at(ranked[k]).best() != nullptr) batch.push_back(ranked[k]);  // else all diverged
      }
      // Points around each order's best point, `around(best)`, evaluated for every order of
      // the batch in parallel.
      auto scan_batch =
          [&](const std::function<std::vector<std::vector<double>>(const std::vector<double>&)>&
                  around) {
            ParallelFor(static_cast<int>(batch.size()), threads, [&](int k) {
              const int order = batch[static_cast<std::size_t>(k)];
              OrderWork& w = work.at(order);
              for (const std::vector<double>& v : around(w.best()->values)) eval(w, v, order);
            });
          };
      scan_batch([&](const std::vector<double>& best) {
        std::vector<std::vector<double>> out;
        for (int j = 1; j < kPhases; ++j) {
          out.push_back({best[0], std::remainder(best[1] + 2 * std::numbers::pi * j / kPhases,
                                                 2 * std::numbers::pi)});
        }
        return out;
      });
      // The amplitude scan, at the best phase: 0.5x..4x the best amplitude in steps of sqrt(2).
      // A strong cogging torque traps the motor once it exceeds what the worm's friction and
      // the drive hold, and its basin in A is narrow (+-20 % around 10 mN*m at order 12) behind
      // a step in chi2 that a local search from half the amplitude does not cross.
      scan_batch([&](const std::vector<double>& best) {
        std::vector<std::vector<double>> out;
        for (int j = -2; j <= 4; ++j) {
          const double A = best[0] * std::pow(2.0, 0.5 * j);
          if (j != 0 && A >= a_dim.lo && A <= a_dim.hi) out.push_back({A, best[1]});
        }
        return out;
      });
      std::stable_sort(batch.begin(), batch.end(), [&](int x, int y) {
        return work.at(x).best_chi2() < work.at(y).best_chi2();
      });
      batch.resize(std::min(batch.size(), batch_size));
      const bool first_batch = first == 0;
      ParallelFor(static_cast<int>(batch.size()), threads, [&](int k) {
        const int order = batch[static_cast<std::size_t>(k)];
        OrderWork& w = work.at(order);
        const std::vector<double> start = w.best()->values;
        nlopt::opt opt(nlopt::LN_BOBYQA, 2);
        opt.set_lower_bounds({std::log(a_dim.lo), -10.0});
        opt.set_upper_bounds({std::log(a_dim.hi), 10.0});
        // a phase step of a third of the phase scan's spacing: the scan bracketed the valley
        opt.set_initial_step({1.0, 2 * std::numbers::pi / kPhases / 3});
        opt.set_maxeval(options.cogging_refine_evaluations * (first_batch && k < 4 ? 2 : 1));
        struct Probe {
          std::function<void(const std::vector<double>&)> eval;
          const std::vector<ScreenPoint>* points;
          bool deadline_hit = false;
        } probe{[&](const std::vector<double>& v) { eval(w, v, order); }, &w.points};
        opt.set_min_objective(
            [](unsigned, const double* u, double*, void* data) {
              Probe& pr = *static_cast<Probe*>(data);
              if (pr.deadline_hit) return 1e300;
              const std::size_t before = pr.points->size();
              try {
                pr.eval({std::exp(u[0]), std::remainder(u[1], 2 * std::numbers::pi)});
              } catch (const DeadlineExceeded&) {
                pr.deadline_hit = true;
              }
              // a point that could not be simulated (or was not) ranks last
              return pr.points->size() == before ? 1e300 : pr.points->back().chi2;
            },
            &probe);
        std::vector<double> u = {std::log(start[0]), start[1]};
        double value = 0;
        try {
          opt.optimize(u, value);
        } catch (const std::exception&) {
          // NLopt's roundoff or failure codes: the points it evaluated stand
        }
        if (probe.deadline_hit) throw DeadlineExceeded("screening deadline");
      });
      first += scanned;
    }
  } catch (const DeadlineExceeded&) {
    merge();
    throw;
  }
  merge();
}

void ScreenOne(ScreenedCandidate& c, const Profile& profile, const std::vector<Measurement>& runs,
               const std::map<std::string, double>& noise, const ScreenOptions& options,
               const std::vector<Trace>& baseline_out, const std::vector<double>& r0, double chi2_0,
               const Eigen::MatrixXd& joint_basis) {
  const CandidateSpec& spec = c.spec;
  std::vector<FreeParameter> free;
  const Model model = CandidateModel(spec, profile.model, c.instance, c.addresses, free);
  if (spec.linear_gain) {
    c.points = {
        LinearGain(spec, runs, baseline_out, noise.at(spec.channel), chi2_0, joint_basis, r0)};
    c.screened = true;
    return;
  }
  SimulationOptions so = options.simulation;
  so.deadline = options.deadline;
  const Evaluator evaluator(model, profile, runs, so);
  const ResidualFunction f(evaluator, noise);
  std::string problem;
  const PointEvaluator evaluate{f, model, free, joint_basis,
                                spec.search_orders ? model.ParameterIndex(c.instance + ".N") : 0,
                                !spec.scaled.empty()};
  auto eval = [&](const std::vector<double>& values, int order) {
    ++c.evaluations;
    evaluate(values, order, c.points, problem);
  };
  try {
    if (spec.search_orders) {
      SearchCoggingOrders(c, evaluate, options, r0, chi2_0, problem);
    } else {
      for (const std::vector<double>& point : spec.design) eval(point, 0);
      if (spec.dims.size() == 1) {
        std::vector<ScreenPoint> with_base = c.points;
        if (spec.kind ==
            CandidateKind::kParameter) {  // the profile's own value is a point of the curve
          with_base.push_back(
              {{spec.scaled.empty() ? model.nominal()[free[0].index] : 1.0}, 0, chi2_0});
        }
        if (const auto v = ParabolicStep(spec.dims[0], with_base)) eval({*v}, 0);
      }
    }
  } catch (const DeadlineExceeded&) {
    // what was evaluated stands; the screening is partial
    c.cut_by_deadline = true;
  }
  c.screened = !c.points.empty();
  if (c.points.empty() && !problem.empty()) c.problem = problem;
}

// The cogging candidate's phase continuation (ContinueCoggingPhases) after its order search,
// its new points appended to c.points.
void ContinueCogging(ScreenedCandidate& c, const Profile& profile,
                     const std::vector<Measurement>& runs,
                     const std::map<std::string, double>& noise, const ScreenOptions& options,
                     const Eigen::MatrixXd& joint_basis) {
  std::vector<FreeParameter> free;
  const Model model = CandidateModel(c.spec, profile.model, c.instance, c.addresses, free);
  SimulationOptions so = options.simulation;
  so.deadline = options.deadline;
  const Evaluator evaluator(model, profile, runs, so);
  const ResidualFunction f(evaluator, noise);
  const PointEvaluator evaluate{f, model, free, joint_basis,
                                model.ParameterIndex(c.instance + ".N"), false};
  std::map<int, OrderWork> work;
  for (const ScreenPoint& p : c.points) work[p.order].points.push_back(p);
  std::map<int, std::size_t> known;
  for (const auto& [order, w] : work) known[order] = w.points.size();
  const int threads = ThreadCount(options.threads);
  try {
    ContinueCoggingPhases(work, evaluate, c.spec.dims[0], joint_basis, threads);
  } catch (const DeadlineExceeded&) {
    c.cut_by_deadline = true;  // what was evaluated stands
  }
  for (const auto& [order, w] : work) {
    c.points.insert(c.points.end(), w.points.begin() + static_cast<std::ptrdiff_t>(known[order]),
                    w.points.end());
    c.evaluations += w.evaluations;
  }
}

}  // namespace

Screening Screen(const Profile& profile, const std::vector<Measurement>& runs,
                 const std::map<std::string, double>& noise, const ScreenOptions& options) {
  Screening s;
  SimulationOptions so = options.simulation;
  so.deadline = options.deadline;
  const Evaluator evaluator(profile.model, profile, runs, so);
  const ResidualFunction f(evaluator, noise);  // InputError for a channel without noise
  s.residuals = f.size();
  std::vector<Trace> baseline_out;
  std::vector<double> r0;
  try {
    baseline_out = evaluator.Simulate(profile.model.nominal());
    f.Evaluate(profile.model.nominal(), r0);
  } catch (const DeadlineExceeded&) {
    s.partial = true;
  }
  s.evaluations = 2;
  s.baseline_chi2 = 0;
  for (double v : r0) s.baseline_chi2 += v * v;
  s.baseline_early_chi2 = ChiSquareWithin(r0, f.progress(), kEarlyHorizon);
  // The joint parameters' sensitivities at the profile's point, orthonormalised (thin QR): a
  // forward difference of 1 % of each value (well above the screening tolerance's jitter).
  Eigen::MatrixXd joint_basis(static_cast<Eigen::Index>(r0.size()), 0);
  if (!s.partial && !options.joint.empty()) {
    std::vector<Eigen::VectorXd> columns;
    for (const std::string& name : options.joint) {
      std::vector<double> p = profile.model.nominal();
      const std::size_t index = profile.model.ParameterIndex(name);
      const double h = 1e-2 * (std::abs(p[index]) > 0 ? std::abs(p[index]) : 1.0);
      p[index] += h;
      std::vector<double> r;
      ++s.evaluations;
      try {
        f.Evaluate(p, r);
      } catch (const NumericalError&) {
        continue;  // not readjusted along this one
      } catch (const DeadlineExceeded&) {
        s.partial = true;
        break;
      }
      Eigen::VectorXd column(static_cast<Eigen::Index>(r.size()));
      for (std::size_t k = 0; k < r.size(); ++k)
        column[static_cast<Eigen::Index>(k)] = (r[k] - r0[k]) / h;
      if (column.norm() > 0) columns.push_back(std::move(column));
    }
    if (!columns.empty()) {
      Eigen::MatrixXd J(static_cast<Eigen::Index>(r0.size()),
                        static_cast<Eigen::Index>(columns.size()));
      for (std::size_t j = 0; j < columns.size(); ++j)
        J.col(static_cast<Eigen::Index>(j)) = columns[j];
      const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(J);
      const Eigen::Index rank = qr.rank();
      const Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(J.rows(), J.cols());
      joint_basis = Q.leftCols(rank);
    }
  }
  for (double q : f.progress()) s.early_residuals += q <= kEarlyHorizon ? 1 : 0;
  for (CandidateSpec& spec :
       BuildCandidates(profile, runs, noise, options.parameters, options.extra_parameters,
                       options.friction_level)) {
    if (!options.only.empty() &&
        std::find(options.only.begin(), options.only.end(), spec.Name()) == options.only.end()) {
      continue;
    }
    ScreenedCandidate c;
    c.spec = std::move(spec);
    s.candidates.push_back(std::move(c));
  }
  if (!s.partial) {
    // The costly ones (the cogging order search) first, so the pool does not end on them.
    std::vector<int> order(s.candidates.size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
      return s.candidates[a].spec.search_orders > s.candidates[b].spec.search_orders;
    });
    const int threads = ThreadCount(options.threads);
    ParallelFor(static_cast<int>(order.size()), threads, [&](int n) {
      if (std::chrono::steady_clock::now() >= options.deadline) return;
      ScreenOne(s.candidates[order[n]], profile, runs, noise, options, baseline_out, r0,
                s.baseline_chi2, joint_basis);
    });
    // The phase continuation, when a cogging torque is one of the two best candidates and
    // removes most of the excess (> 50 %) but stops short of the noise (> 5 % over it in rms):
    // a weak one whose phase well the scans stepped over. Not when cogging only stands in for
    // another effect, which costs ~5 s for nothing.
    auto best_chi2 = [](const ScreenedCandidate& c) {
      double b = kInf;
      for (const ScreenPoint& p : c.points) b = std::min(b, p.chi2);
      return b;
    };
    const double n = static_cast<double>(s.residuals);
    for (ScreenedCandidate& c : s.candidates) {
      if (!options.cogging_continuation || !c.spec.search_orders || !c.screened ||
          c.cut_by_deadline || options.cogging_refine_evaluations <= 0) {
        continue;
      }
      const double chi2 = best_chi2(c);
      int better = 0;
      for (const ScreenedCandidate& other : s.candidates) better += best_chi2(other) < chi2 ? 1 : 0;
      if (better < 2 && s.baseline_chi2 > n && chi2 > 1.05 * 1.05 * n &&
          (s.baseline_chi2 - chi2) > 0.5 * (s.baseline_chi2 - n)) {
        ContinueCogging(c, profile, runs, noise, options, joint_basis);
      }
    }
  }
  const double excess = s.baseline_chi2 - static_cast<double>(s.residuals);
  for (ScreenedCandidate& c : s.candidates) {
    s.evaluations += c.evaluations;
    std::sort(c.points.begin(), c.points.end(),
              [](const ScreenPoint& a, const ScreenPoint& b) { return a.chi2 < b.chi2; });
    c.chi2 = c.points.empty() ? kInf : c.points.front().chi2;
    c.early_chi2 = kInf;
    for (const ScreenPoint& p : c.points) c.early_chi2 = std::min(c.early_chi2, p.early_chi2);
    const double early_excess = s.baseline_early_chi2 - static_cast<double>(s.early_residuals);
    c.early_explained =
        early_excess > 0 && std::isfinite(c.early_chi2)
            ? std::clamp((s.baseline_early_chi2 - c.early_chi2) / early_excess, 0.0, 1.0)
            : 0.0;
    c.explained = excess > 0 && std::isfinite(c.chi2)
                      ? std::clamp((s.baseline_chi2 - c.chi2) / excess, 0.0, 1.0)
                      : 0.0;
    if (!c.screened || c.cut_by_deadline) s.partial = true;
  }
  std::stable_sort(s.candidates.begin(), s.candidates.end(),
                   [](const ScreenedCandidate& a, const ScreenedCandidate& b) {
                     if (a.screened != b.screened) return a.screened;
                     return a.chi2 < b.chi2;
                   });
  return s;
}

namespace {

// Golden-section search of a 1-D candidate's chi2 in its search coordinate (log(p) for a log
// dim) over [a, b], from the bracketing screened points around the best one. Why not the local
// least-squares fit alone: a Coulomb force or a backlash width changes whether and when parts
// stick, so chi2 over such a parameter has kinks and small jumps, and finite differences from
// a coarse grid point (the screening's log grid has steps of 3x) can stall far from the
// optimum (a rack friction of 40 N screened at 30 N and left there). Golden section needs no
// derivative and shrinks the bracket by 0.618 an evaluation: 10 evaluations narrow a 10x
// bracket to within 1 % in p. Returns the best (value, chi2) seen, `best` if none was better.
std::pair<double, double> GoldenSection(const std::function<double(double)>& chi2_of,
                                        const SearchDim& dim, double a, double b,
                                        std::pair<double, double> best, int evaluations) {
  auto to_x = [&](double v) { return dim.log ? std::log(v) : v; };
  auto to_v = [&](double x) { return dim.log ? std::exp(x) : x; };
  constexpr double kInvPhi = 0.6180339887498949;  // (sqrt(5) - 1) / 2
  double lo = to_x(a), hi = to_x(b);
  double x1 = hi - kInvPhi * (hi - lo), x2 = lo + kInvPhi * (hi - lo);
  auto eval = [&](double x) {
    const double v = std::clamp(to_v(x), dim.lo, dim.hi);
    const double c = chi2_of(v);
    if (c < best.second) best = {v, c};
    return c;
  };
  double f1 = eval(x1), f2 = eval(x2);
  for (int k = 2; k < evaluations; ++k) {
    if (f1 < f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - kInvPhi * (hi - lo);
      f1 = eval(x1);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + kInvPhi * (hi - lo);
      f2 = eval(x2);
    }
  }
  return best;
}

// The screened points of a 1-D candidate just below and above its best one (in p), or the
// search box's edge where the best is the smallest or largest point.
std::pair<double, double> Bracket(const ScreenedCandidate& c, double best) {
  double a = c.spec.dims[0].lo, b = c.spec.dims[0].hi;
  for (const ScreenPoint& p : c.points) {
    const double v = p.values[0];
    if (v < best) a = std::max(a, v);
    if (v > best) b = std::min(b, v);
  }
  return {a, b};
}

}  // namespace

namespace {

// The first `seconds` of a measurement: every channel's samples with t <= seconds (the whole
// trace when it is no longer).
Measurement Window(const Measurement& m, double seconds) {
  const std::vector<double>& t = m.trace.channel("t");
  const auto n =
      static_cast<std::size_t>(std::upper_bound(t.begin(), t.end(), seconds) - t.begin());
  if (n >= t.size()) return m;
  Measurement w = m;
  for (std::vector<double>& column : w.trace.columns) column.resize(n);
  return w;
}

// chi2 of model outputs against the runs (the layout and weights of ResidualFunction).
double ChiSquareOf(const std::vector<Measurement>& runs, const std::vector<Trace>& out,
                   const std::map<std::string, double>& noise) {
  double s = 0;
  for (std::size_t run = 0; run < runs.size(); ++run) {
    for (const std::string& c : ComparedChannels(runs[run].trace)) {
      const double inv_noise = 1.0 / noise.at(c);
      const std::vector<double>& y = runs[run].trace.channel(c);
      const std::vector<double>& ym = out[run].channel(c);
      for (std::size_t i = 0; i < y.size() && i < ym.size(); ++i) {
        const double r = (y[i] - ym[i]) * inv_noise;
        s += r * r;
      }
    }
  }
  return s;
}

// Whether a candidate acts on the outputs only, so that its chi2 at any value follows from the
// profile model's outputs without a simulation: a sensor_gain or a sensor_delay on a channel
// that has no sensor effect yet (whose outputs are then the model's own).
bool ActsOnOutputsOnly(const CandidateSpec& c, const Model& model) {
  if (c.kind != CandidateKind::kEffect || c.channel.empty()) return false;
  if (!c.linear_gain && c.label != "sensor_delay") return false;
  for (const auto& e : model.effects()) {
    if (SensedChannel(*e) == c.channel) return false;
  }
  return c.dims.size() == (c.linear_gain ? 2u : 1u);
}

// chi2 of the runs with channel `channel` of the outputs `out` delayed by tau (the others as
// they are, `chi2_0` in all, `channel_chi2_0` of it from this channel): what a sensor_delay of
// tau on that channel gives, measured(t) = model(t - tau), 0 before tau. Between samples the
// channel is a cubic Hermite interpolant with central-difference slopes, whose error at a
// station's 1 kHz is below 1e-6 of the channel's amplitude up to 20 Hz, far under its noise.
double DelayedChiSquare(const std::vector<Measurement>& runs, const std::vector<Trace>& out,
                        const std::string& channel, double sigma, double chi2_0,
                        double channel_chi2_0, double tau) {
  double s = 0;
  for (std::size_t run = 0; run < runs.size(); ++run) {
    if (!runs[run].trace.has_channel(channel)) continue;
    const std::vector<double>& y = runs[run].trace.channel(channel);
    const std::vector<double>& t = out[run].channel("t");
    const std::vector<double>& ym = out[run].channel(channel);
    const std::size_t n = std::min(y.size(), ym.size());
    auto slope = [&](std::size_t k) {
      const std::size_t a = k == 0 ? 0 : k - 1, b = std::min(k + 1, n - 1);
      return t[b] > t[a] ? (ym[b] - ym[a]) / (t[b] - t[a]) : 0.0;
    };
    std::size_t j = 0;  // the interval [t_j, t_j+1] holding t_k - tau (monotone in k)
    for (std::size_t k = 0; k < n; ++k) {
      const double tq = t[k] - tau;
      double v = 0;
      if (tq >= t.front() && n > 1) {
        while (j + 2 < n && t[j + 1] <= tq) ++j;
        const double h = t[j + 1] - t[j];
        const double u = h > 0 ? std::clamp((tq - t[j]) / h, 0.0, 1.0) : 0.0;
        const double u2 = u * u, u3 = u2 * u;
        v = (2 * u3 - 3 * u2 + 1) * ym[j] + (u3 - 2 * u2 + u) * h * slope(j) +
            (-2 * u3 + 3 * u2) * ym[j + 1] + (u3 - u2) * h * slope(j + 1);
      } else if (tq >= 0 && n > 0) {
        v = ym[0];
      }
      const double r = (y[k] - v) / sigma;
      s += r * r;
    }
  }
  return chi2_0 - channel_chi2_0 + s;
}

// The refinement's simulations of one candidate on the whole traces: its best screened point
// again, then golden section (one free dim) or a short Levenberg-Marquardt (several).
constexpr int kGoldenEvaluations = 10;
constexpr int kLocalFitEvaluations = 8;
int RefinementEvaluations(const CandidateSpec& spec) {
  if (spec.linear_gain) return 0;  // closed form on the baseline's outputs
  return 1 + (spec.dims.size() == 1 ? kGoldenEvaluations : kLocalFitEvaluations);
}

// What the refinement of one candidate reached on the whole traces.
struct Refinement {
  std::vector<double> params;  // the candidate model's parameter vector
  std::vector<double> values;  // a value per search dim (a group: the factor)
  double chi2 = kInf;          // on the whole traces; infinity: never simulated to the end
  int evaluations = 0;
  bool deadline = false;  // the guard stopped it
};

Refinement Refine(const ScreenedCandidate& c, const Profile& profile,
                  const std::vector<Measurement>& runs, const std::map<std::string, double>& noise,
                  const SimulationOptions& sim, const std::vector<Trace>& baseline_out,
                  double chi2_0) {
  Refinement out;
  std::string instance;
  std::vector<std::string> addresses;
  std::vector<FreeParameter> free;
  const Model model = CandidateModel(c.spec, profile.model, instance, addresses, free);
  const ScreenPoint& best = c.points.front();
  out.values = best.values;
  if (c.spec.linear_gain) {  // exact on the whole traces too, from the baseline's outputs
    const ScreenPoint p = LinearGain(c.spec, runs, baseline_out, noise.at(c.spec.channel), chi2_0,
                                     Eigen::MatrixXd(0, 0), {});
    out.values = p.values;
    out.chi2 = p.chi2;
    out.params = model.nominal();
    for (std::size_t j = 0; j < free.size(); ++j) out.params[free[j].index] = p.values[j];
    return out;
  }
  const bool group = !c.spec.scaled.empty();
  auto parameters = [&](const std::vector<double>& values) {
    std::vector<double> p = model.nominal();
    for (std::size_t j = 0; j < free.size(); ++j) {
      p[free[j].index] = group ? model.nominal()[free[j].index] * values[0] : values[j];
    }
    if (best.order > 0) p[model.ParameterIndex(instance + ".N")] = best.order;
    return p;
  };
  const Evaluator evaluator(model, profile, runs, sim);
  const ResidualFunction f(evaluator, noise);
  out.params = parameters(best.values);
  try {
    ++out.evaluations;
    out.chi2 = ChiSquare(f, out.params);  // the screened point on the whole traces
    if (c.spec.dims.size() == 1) {
      const auto [a, b] = Bracket(c, best.values[0]);
      const auto chi2_of = [&](double v) {
        ++out.evaluations;
        try {
          return ChiSquare(f, parameters({v}));
        } catch (const NumericalError&) {
          return kInf;
        }
      };
      const auto [v, chi2] = GoldenSection(chi2_of, c.spec.dims[0], a, b,
                                           {best.values[0], out.chi2}, kGoldenEvaluations);
      out.values = {v};
      out.params = parameters(out.values);
      out.chi2 = chi2;
    } else {
      double chi2 = out.chi2;
      const std::vector<double> p = FitWithin(f, out.params, free, 1.0, kLocalFitEvaluations,
                                              out.evaluations, nullptr, &chi2);
      if (chi2 < out.chi2) {
        out.params = p;
        out.chi2 = chi2;
        for (std::size_t j = 0; j < free.size(); ++j) out.values[j] = p[free[j].index];
      }
    }
  } catch (const DeadlineExceeded&) {
    out.deadline = true;  // what was reached on the whole traces stands
  } catch (const NumericalError&) {
    // the screened point diverged on the whole traces (or the fit's start): not a cause
  }
  return out;
}

// An output-only candidate (ActsOnOutputsOnly) on the whole traces, from the profile model's
// outputs there: sensor_gain in closed form; sensor_delay on its screening grid, then golden
// section between the best point's neighbours. No simulation.
Refinement OnOutputs(const CandidateSpec& spec, const Profile& profile,
                     const std::vector<Measurement>& runs,
                     const std::map<std::string, double>& noise,
                     const std::vector<Trace>& baseline_out, double chi2_0) {
  Refinement out;
  ScreenedCandidate c;
  c.spec = spec;
  std::vector<FreeParameter> free;
  const Model model = CandidateModel(spec, profile.model, c.instance, c.addresses, free);
  const double sigma = noise.at(spec.channel);
  if (spec.linear_gain) {
    const ScreenPoint p =
        LinearGain(spec, runs, baseline_out, sigma, chi2_0, Eigen::MatrixXd(0, 0), {});
    out.values = p.values;
    out.chi2 = p.chi2;
  } else {
    const double channel_0 =
        DelayedChiSquare(runs, baseline_out, spec.channel, sigma, 0.0, 0.0, 0.0);
    const auto chi2_of = [&](double tau) {
      return DelayedChiSquare(runs, baseline_out, spec.channel, sigma, chi2_0, channel_0, tau);
    };
    for (const std::vector<double>& v : spec.design) c.points.push_back({v, 0, chi2_of(v[0])});
    std::sort(c.points.begin(), c.points.end(),
              [](const ScreenPoint& a, const ScreenPoint& b) { return a.chi2 < b.chi2; });
    const ScreenPoint& best = c.points.front();
    const auto [a, b] = Bracket(c, best.values[0]);
    const auto [tau, chi2] = GoldenSection(chi2_of, spec.dims[0], a, b,
                                           {best.values[0], best.chi2}, 2 * kGoldenEvaluations);
    out.values = {tau};
    out.chi2 = chi2;
  }
  out.params = model.nominal();
  for (std::size_t j = 0; j < free.size(); ++j) out.params[free[j].index] = out.values[j];
  return out;
}

}  // namespace

std::vector<ProbableCause> FindProbableCauses(const Profile& profile,
                                              const std::vector<Measurement>& runs,
                                              const ProbableCauseOptions& options,
                                              ProbableCauseSearch* search) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  ProbableCauseSearch report;
  // Fills *search on every way out (the early returns too).
  struct Report {
    ProbableCauseSearch& r;
    ProbableCauseSearch* out;
    Clock::time_point start;
    ~Report() {
      r.seconds = std::chrono::duration<double>(Clock::now() - start).count();
      if (out) *out = r;
    }
  } filled{report, search, start};
  const int budget = std::max(options.max_evaluations, 1);
  report.max_evaluations = budget;
  report.guard_seconds =
      options.guard_seconds > 0 ? options.guard_seconds : kDefaultCauseGuardSeconds;
  const Clock::time_point deadline =
      start + std::chrono::duration_cast<Clock::duration>(
                  std::chrono::duration<double>(report.guard_seconds));
  const int threads = std::max(1, options.threads);
  std::vector<ProbableCause> causes;
  double residuals = 0;  // n
  try {
    const std::map<std::string, double> noise = EstimateNoise(runs);
    SimulationOptions sim = ScreeningSimulationOptions();
    sim.deadline = deadline;
    // The profile's model on the whole traces: what every cause is measured against.
    const Evaluator baseline(profile.model, profile, runs, sim);
    const ResidualFunction f0(baseline, noise);  // InputError for a channel without noise
    residuals = static_cast<double>(f0.size());
    const double n = residuals;
    ++report.evaluations;
    const std::vector<Trace> baseline_out = baseline.Simulate(profile.model.nominal());
    const double chi2_0 = ChiSquareOf(runs, baseline_out, noise);
    const double excess = chi2_0 - n;
    // A unit within ~3 sigma of chi2's own scatter (sqrt(2n)) has nothing to explain.
    if (!(excess > 3 * std::sqrt(2 * n))) return {};

    // Stage 1, the screening, over the first screen_seconds of every trace.
    std::vector<Measurement> window;
    for (const Measurement& m : runs) window.push_back(Window(m, options.screen_seconds));
    ScreenOptions so;
    so.threads = threads;
    so.max_cogging_order = 24;      // a line check: the common orders, half the probes,
    so.cogging_orders_refined = 3;  // and the best three at three amplitudes, no local search
    so.cogging_refine_evaluations = 0;
    so.cogging_probes = {1e-3};  // one probe pair per order
    so.cogging_extend = false;
    so.cogging_continuation = false;
    so.extra_parameters = options.extra_parameters;
    so.friction_level = true;
    so.deadline = deadline;
    // The work split, fixed before anything runs: the refinement's share first (the `refine`
    // costliest allotments), the rest to the screening, candidates taken in priority order
    // (the banded parameters and the worm gear's friction level, then the library's effects,
    // then the base parameters) while their allotment fits.
    std::vector<CandidateSpec> specs =
        BuildCandidates(profile, window, noise, true, options.extra_parameters, true);
    report.candidates = static_cast<int>(specs.size());
    auto priority = [&](const CandidateSpec& c) {
      if (c.kind == CandidateKind::kEffect) return 1;
      const bool banded = std::find(options.extra_parameters.begin(),
                                    options.extra_parameters.end(),
                                    c.label) != options.extra_parameters.end();
      return banded || !c.scaled.empty() ? 0 : 2;
    };
    std::stable_sort(specs.begin(), specs.end(),
                     [&](const CandidateSpec& a, const CandidateSpec& b) {
                       return priority(a) < priority(b);
                     });
    // Sensor effects act on the outputs only: on the whole traces from the baseline's outputs,
    // without a simulation (and so outside the work bound).
    std::vector<CandidateSpec> on_outputs;
    std::erase_if(specs, [&](CandidateSpec& c) {
      if (!ActsOnOutputsOnly(c, profile.model)) return false;
      on_outputs.push_back(std::move(c));
      return true;
    });
    std::vector<int> refinement_costs;
    for (const CandidateSpec& c : specs) refinement_costs.push_back(RefinementEvaluations(c));
    std::sort(refinement_costs.rbegin(), refinement_costs.rend());
    int reserve = 0;
    for (int k = 0; k < options.refine && k < static_cast<int>(refinement_costs.size()); ++k) {
      reserve += refinement_costs[static_cast<std::size_t>(k)];
    }
    int allowance = budget - report.evaluations - reserve - 2;  // 2: the screening's baseline
    std::vector<std::string> chosen;
    for (const CandidateSpec& c : specs) {
      const int cost = ScreeningEvaluations(c, so);
      if (cost >= 0 && cost <= allowance) {
        chosen.push_back(c.Name());
        allowance -= cost;
      }
    }
    struct Found {
      const CandidateSpec* spec;
      int order;
      Refinement r;
    };
    std::vector<Found> found;
    for (const CandidateSpec& c : on_outputs) {
      found.push_back({&c, 0, OnOutputs(c, profile, runs, noise, baseline_out, chi2_0)});
      ++report.screened;
    }
    Screening s;
    std::vector<const ScreenedCandidate*> refined;
    if (!chosen.empty()) {
      so.only = chosen;
      s = Screen(profile, window, noise, so);
      report.evaluations += s.evaluations;
      report.partial = s.partial;
      for (const ScreenedCandidate& c : s.candidates) report.screened += c.screened ? 1 : 0;
      // Stage 2, the refinement on the whole traces: the best screened candidates that explain
      // a material share of the window's deviation, in the screening's order, while their
      // allotment fits what is left; all of them in parallel, each on its own.
      int left = budget - report.evaluations;
      for (const ScreenedCandidate& c : s.candidates) {
        if (static_cast<int>(refined.size()) >= options.refine) break;
        if (!c.screened || c.points.empty() || c.explained < options.min_explained) continue;
        const int cost = RefinementEvaluations(c.spec);
        if (cost > left) continue;
        left -= cost;
        refined.push_back(&c);
      }
    }
    std::vector<Refinement> results(refined.size());
    ParallelFor(static_cast<int>(refined.size()), threads, [&](int k) {
      results[static_cast<std::size_t>(k)] = Refine(*refined[static_cast<std::size_t>(k)], profile,
                                                   runs, noise, sim, baseline_out, chi2_0);
    });
    for (std::size_t k = 0; k < refined.size(); ++k) {
      report.evaluations += results[k].evaluations;
      report.partial |= results[k].deadline;
      ++report.refined;
      found.push_back({&refined[k]->spec, refined[k]->points.front().order, std::move(results[k])});
    }
    for (const Found& f : found) {
      const CandidateSpec& c = *f.spec;
      const Refinement& r = f.r;
      if (!std::isfinite(r.chi2)) continue;
      std::string instance;
      std::vector<std::string> addresses;
      std::vector<FreeParameter> free;
      const Model model = CandidateModel(c, profile.model, instance, addresses, free);
      ProbableCause cause;
      cause.kind = c.kind;
      cause.label = c.label;
      cause.channel = c.channel;
      if (f.order > 0) cause.params["N"] = f.order;
      for (std::size_t j = 0; j < c.dims.size(); ++j) {
        cause.params[c.dims[j].name] = r.values[j];
        cause.units[c.dims[j].name] =
            c.scaled.empty() ? model.ParameterSpec(free[j].index).unit : "-";
      }
      for (std::size_t j = 0; j < c.scaled.size(); ++j) {  // a group: what it moved to
        const std::string name = addresses[j].substr(addresses[j].rfind('.') + 1);
        cause.params[name] = r.params[free[j].index];
        cause.units[name] = model.ParameterSpec(free[j].index).unit;
      }
      cause.explained = std::clamp((chi2_0 - r.chi2) / excess, 0.0, 1.0);
      cause.residual_ratio = std::sqrt(std::max(r.chi2, 0.0) / n);
      causes.push_back(std::move(cause));
    }
  } catch (const InputError&) {
    return {};  // a channel without a noise estimate: nothing to weigh a cause by
  } catch (const NumericalError&) {
    return {};  // the profile's own model diverges on these traces
  } catch (const DeadlineExceeded&) {
    report.partial = true;
    return {};
  }
  // Ranked by the chi2 left (equivalently the share explained), best first; ties keep the
  // screening's order. Then the `keep` best, each above the floor after refinement too.
  std::stable_sort(causes.begin(), causes.end(),
                   [](const ProbableCause& a, const ProbableCause& b) {
                     return a.residual_ratio < b.residual_ratio;
                   });
  std::erase_if(causes,
                [&](const ProbableCause& c) { return c.explained < options.min_explained; });
  // A cause after the first is listed only while the data cannot tell it from the first: what
  // it leaves unexplained, chi2 - n = n (ratio^2 - 1), is within 4x of what the first leaves, or
  // of chi2's own scatter 3 sqrt(2n) when the first is at the noise. A worm friction that
  // leaves 1.9x the noise beside a rack friction at 1.0x is not a probable cause.
  if (!causes.empty() && residuals > 0) {
    auto left = [&](const ProbableCause& c) {
      return residuals * (c.residual_ratio * c.residual_ratio - 1);
    };
    const double limit = 4 * std::max(left(causes.front()), 3 * std::sqrt(2 * residuals));
    causes.erase(std::remove_if(causes.begin() + 1, causes.end(),
                                [&](const ProbableCause& c) { return left(c) > limit; }),
                 causes.end());
  }
  if (static_cast<int>(causes.size()) > options.keep) causes.resize(std::max(options.keep, 0));
  for (ProbableCause& cause : causes) {
    std::string values;
    for (const auto& [k, v] : cause.params) {
      const auto unit = cause.units.find(k);
      const bool dimensioned =
          unit != cause.units.end() && !unit->second.empty() && unit->second != "-";
      values += (values.empty() ? "" : ", ") + k + " = " + FormatNumber(v, 3) +
                (dimensioned ? " " + unit->second : "");
    }
    cause.description = (cause.kind == CandidateKind::kParameter ? "parameter " : "") +
                        cause.label + (cause.channel.empty() ? "" : " on " + cause.channel) + " (" +
                        values + ") explains " + FormatNumber(100 * cause.explained, 3) +
                        " % of the deviation, residual " + FormatNumber(cause.residual_ratio, 3) +
                        "x the noise";
  }
  return causes;
}

nlohmann::json ProbableCausesToJson(const std::vector<ProbableCause>& causes) {
  nlohmann::json out = nlohmann::json::array();
  for (const ProbableCause& c : causes) {
    nlohmann::json j = {{"kind", c.kind},
                        {c.kind == CandidateKind::kParameter ? "parameter" : "effect", c.label},
                        {"params", c.params},
                        {"units", c.units},
                        {"explained", c.explained},
                        {"residual_ratio", c.residual_ratio},
                        {"description", c.description}};
    if (!c.channel.empty()) j["channel"] = c.channel;
    if (!c.physics.empty()) j["physics"] = c.physics;
    out.push_back(std::move(j));
  }
  return out;
}

nlohmann::json ProbableCauseSearchToJson(const ProbableCauseSearch& s) {
  return {{"evaluations", s.evaluations}, {"max_evaluations", s.max_evaluations},
          {"partial", s.partial},         {"candidates", s.candidates},
          {"screened", s.screened},       {"refined", s.refined},
          {"guard_s", s.guard_seconds}};
}

std::string ProbableCauseSearchNote(const ProbableCauseSearch& s) {
  const std::string used = std::to_string(s.evaluations) + " of " +
                           std::to_string(s.max_evaluations) + " model evaluations";
  const std::string reached = std::to_string(s.screened) + " of " + std::to_string(s.candidates) +
                              " candidates screened";
  if (s.partial) {
    return "[search stopped by its " + FormatNumber(s.guard_seconds, 3) + " s time guard after " +
           used + ": " + reached + "]";
  }
  if (s.screened < s.candidates) return "[" + used + ": " + reached + "]";
  return "";
}

}  // namespace epsqc
