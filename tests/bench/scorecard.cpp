// epsqc_scorecard: the diagnosis scorecard (issue 9, "A scorecard that cannot be tuned to").
//
// Generates a randomized matrix of synthetic units with our simulator from one seed, runs the
// model lab's diagnosis (core/lab/diagnose.hpp) on each, judges each answer against the hidden
// truth, and reports per class the share diagnosed right with the median and worst time. It is
// the randomized, seed-driven generalisation of the hand-written matrix in
// tests/core/lab/diagnose_test.cpp: the magnitudes, phases, orders, channels, noise levels and
// angle units are drawn, not chosen with the code, so a diagnosis cannot be tuned to them.
//
//   build/release/tests/bench/epsqc_scorecard --seed 7                  # the full matrix
//   build/release/tests/bench/epsqc_scorecard --seed 7 --subset ci      # one unit per class
//   build/release/tests/bench/epsqc_scorecard --seed 3 --only single --limit 9 --json out.json
//
// The matrix (docs/scorecard.md has the same ranges; keep both in step):
//   single   45 units, one library effect each, 5 of each of the 9 kinds (rack_backlash,
//            motor_cogging, rack_coulomb, column_coulomb, load_dependent_friction, sensor_delay
//            on T_tb and on theta_sw, sensor_gain on T_tb and on theta_sw) in a seeded order.
//            Magnitudes log-uniform over the ranges of DrawLibraryEffect().
//   pair     12 units, two different library kinds (same ranges), found in two rounds.
//   drift     8 units, one base parameter each (h_pg, k_tb, J_sw, h_r, k_r, J_pg, h_sw, m_r)
//            multiplied by a factor log-uniform in [0.5, 0.8] or [1.25, 2] (coin toss).
//   outside  10 units, one effect outside the library each, written as `expression` effects
//            (docs/model.md §7); the forms and ranges are in OutsideForms().
//   clean     6 units, the profile's model itself (noise only).
// Every unit: station noise, T_tb sigma 0.005 N*m and theta_sw sigma 0.0005 rad, each times an
// independent factor uniform in [0.7, 1.5]; with probability 1/3 the angle channel is written in
// degrees (`theta_sw [deg]`). Every unit's traces go through CSV files and the real reader
// (LoadMeasurements), so the unit conversion at the edge is part of the pipeline.
// A drawn effect is rejected and redrawn when it is invisible (its noise-free RMS change against
// the model without it is below kMinVisibility x the unit's noise on every trace and channel) or
// when the truth diverges.
//
// Judging (each rule can fail; the numbers are in the constants below):
//   clean    verdict `adequate`.
//   single / drift
//            verdict `explained` (`partly_explained` is wrong for one effect); the best candidate
//            has the true label (and channel, for a sensor effect); every true continuous
//            parameter within 20 % of its true change from the profile's value (for an added
//            effect that is 20 % of the true value; for a drift, 20 % of the drift, so a fit
//            that did not move cannot pass); cogging N exact and phi within 0.3 rad (modulo
//            2 pi, with (A, phi) and (-A, phi + pi) the same torque); a sensor_gain offset within
//            20 % or, when tiny, within 0.2x the injected noise of its channel; and the applied
//            model (ApplyCandidate, then simulate) within 1.3x the INJECTED noise on every trace
//            and channel.
//   pair     round 1: diagnose, apply the best candidate; round 2: diagnose again, apply its
//            best. Right: the two rounds' best candidates are the two true effects (any order);
//            round 1 says `explained` or `partly_explained` (not `unexplained`, not `adequate`:
//            the issue's "verdicts that tell the truth"); round 2 says `explained`; every true
//            parameter in the final model within the single-effect tolerances; the final
//            model within 1.3x the injected noise.
//   outside  verdict `unexplained`, and the same expression form with its parameter(s) at 0,
//            fitted with FitProfile (core/ident/fit_profile.hpp), within 1.3x the injected noise.
//            A unit whose verdict is `explained` and whose applied library candidate is itself
//            within 1.3x the injected noise everywhere is INDISTINGUISHABLE: at that noise no
//            diagnosis can tell the hidden form from the library effect (a small periodic rack
//            force is a cogging torque over the travel; a short assist lag a sensor delay); so
//            is one read as `partly_explained` whose two library effects (the best, then a
//            second round's explained best) reproduce the data within 1.3x. It is reported and
//            counted apart, and left out of the class's share.
// Times: each unit's Diagnose() call(s) (both rounds for a pair) on a steady clock; reported,
// never judged. Each unit runs in a child process: one that has not finished after
// --unit-timeout seconds (default 600) is killed and counted wrong, with the timeout as its time.
// Exit 0 when every class run reaches kTargetShare (the ci subset: every unit right), 1 otherwise,
// 2 for bad options.

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "core/common/error.hpp"
#include "core/ident/fit_profile.hpp"
#include "core/lab/diagnose.hpp"
#include "core/trace/trace.hpp"
#include "tests/support/lab_util.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc::scorecard {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
using Rng = std::mt19937_64;

// ---- judging thresholds ------------------------------------------------------------------

// Right share a class must reach (issue 9: >= 95 % in every class).
constexpr double kTargetShare = 0.95;
// Residual of the applied (or expression-fitted) model against the injected noise, on every
// trace and channel. Pure noise gives 1.00 +- 0.02 at 2000 samples; 1.3 leaves room for a fit
// that is a hair off, none for a missing effect of one noise level (sqrt 2 = 1.41).
constexpr double kResidualFactor = 1.3;
// A fitted continuous parameter within this fraction of its true change from the profile.
constexpr double kParameterTolerance = 0.20;
// Cogging phase within this [rad], modulo 2 pi.
constexpr double kPhaseTolerance = 0.3;
// A sensor_gain offset counts as found when within kParameterTolerance or within this fraction
// of the channel's injected noise (an offset of a tenth of the noise is hard to pin to 20 %,
// and as harmless as it is hard).
constexpr double kOffsetNoiseTolerance = 0.2;

// ---- the matrix ------------------------------------------------------------------------

constexpr int kSingles = 45;  // 5 of each of the 9 library kinds
constexpr int kPairs = 12;
constexpr int kDrifts = 8;
constexpr int kOutsides = 10;  // one of each form of OutsideForms()
constexpr int kCleans = 6;
// Station noise [SI] and the range of the factor each unit's channel gets.
constexpr double kStationSigmaTtb = 0.005;         // N*m
constexpr double kStationSigmaTheta = 0.0005;      // rad
constexpr double kNoiseFactorLo = 0.7, kNoiseFactorHi = 1.5;
constexpr double kDegreesShare = 1.0 / 3.0;  // units whose angle channel is written in degrees
// A drawn effect must change some trace and channel by this much RMS (noise-free) in units of
// that channel's noise, or it is redrawn: below it the data do not carry the effect.
constexpr double kMinVisibility = 1.5;
constexpr int kMaxDraws = 200;  // redraws before the generator gives up (a range is wrong)

enum class Class { kSingle, kPair, kDrift, kOutside, kClean };
const std::vector<std::pair<Class, std::string>> kClasses = {{Class::kSingle, "single"},
                                                             {Class::kPair, "pair"},
                                                             {Class::kDrift, "drift"},
                                                             {Class::kOutside, "outside"},
                                                             {Class::kClean, "clean"}};
std::string ClassName(Class c) {
  for (const auto& [k, n] : kClasses) {
    if (k == c) return n;
  }
  return "?";
}

// A library kind: an effect type, and for the sensor effects the channel it acts on.
struct Kind {
  std::string type, channel;
  std::string Label() const { return channel.empty() ? type : type + "@" + channel; }
};
const std::vector<Kind> kLibraryKinds = {
    {"rack_backlash", ""},          {"motor_cogging", ""},      {"rack_coulomb", ""},
    {"column_coulomb", ""},         {"load_dependent_friction", ""},
    {"sensor_delay", "T_tb"},       {"sensor_delay", "theta_sw"},
    {"sensor_gain", "T_tb"},        {"sensor_gain", "theta_sw"}};

// Base parameters a drift is drawn on: those with a physical spread on a production line and a
// response at the station channels.
const std::vector<std::string> kDriftParameters = {"h_pg", "k_tb", "J_sw", "h_r",
                                                   "k_r",  "J_pg", "h_sw", "m_r"};

double Uniform(Rng& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}
double LogUniform(Rng& rng, double lo, double hi) {
  return lo * std::pow(hi / lo, Uniform(rng, 0.0, 1.0));
}
double RandomSign(Rng& rng) { return Uniform(rng, 0.0, 1.0) < 0.5 ? -1.0 : 1.0; }

// One hidden library effect of a unit.
struct TrueEffect {
  Kind kind;
  json effect;                            // as in a profile
  std::map<std::string, double> params;   // continuous parameters, true values [SI]
  int order = 0;                          // motor_cogging N
};

// Draws a library effect of `kind`. Ranges [SI], log-uniform from where it barely shows at the
// station noise (the visibility check rejects what does not show at all) to large:
//   rack_backlash   b     [1e-4, 5e-3] rad          (0.006 to 0.29 deg of pinion play)
//   motor_cogging   A     [5e-4, 1.5e-2] N*m        (0.5 % to 15 % of the 0.1 N*m assist),
//                   N     uniform integer 1..12 per motor revolution, phi uniform [-pi, pi)
//   rack_coulomb    F     [1, 80] N                 (the 0.1 N*m assist pushes ~270 N at the rack)
//   column_coulomb  T     [1e-3, 5e-2] N*m          (column bearing friction)
//   load_dependent_friction kappa [0.1, 10] 1/(N*m) (worm friction x1.01 .. x2 at 0.1 N*m)
//   sensor_delay    tau   [2e-4, 2e-2] s            on T_tb or theta_sw (sub-sample to 20 samples)
//   sensor_gain     gain  +-[5e-3, 0.15]            (random sign)
//                   offset +-[0.05, 5] x the station sigma of the channel (random sign):
//                          [2.5e-4, 2.5e-2] N*m on T_tb, [2.5e-5, 2.5e-3] rad on theta_sw
TrueEffect DrawLibraryEffect(const Kind& kind, Rng& rng) {
  TrueEffect e;
  e.kind = kind;
  const std::string& t = kind.type;
  if (t == "rack_backlash") {
    e.params = {{"b", LogUniform(rng, 1e-4, 5e-3)}};
  } else if (t == "motor_cogging") {
    e.params = {{"A", LogUniform(rng, 5e-4, 1.5e-2)},
                {"phi", Uniform(rng, -std::numbers::pi, std::numbers::pi)}};
    e.order = std::uniform_int_distribution<int>(1, 12)(rng);
  } else if (t == "rack_coulomb") {
    e.params = {{"F", LogUniform(rng, 1.0, 80.0)}};
  } else if (t == "column_coulomb") {
    e.params = {{"T", LogUniform(rng, 1e-3, 5e-2)}};
  } else if (t == "load_dependent_friction") {
    e.params = {{"kappa", LogUniform(rng, 0.1, 10.0)}};
  } else if (t == "sensor_delay") {
    e.params = {{"tau", LogUniform(rng, 2e-4, 2e-2)}};
  } else if (t == "sensor_gain") {
    const double sigma = kind.channel == "T_tb" ? kStationSigmaTtb : kStationSigmaTheta;
    const double gain = RandomSign(rng) * LogUniform(rng, 5e-3, 0.15);
    const double offset = RandomSign(rng) * LogUniform(rng, 0.05, 5.0) * sigma;
    e.params = {{"gain", gain}, {"offset", offset}};
  } else {
    throw std::logic_error("no range for effect type " + t);
  }
  json params = json::object();
  for (const auto& [k, v] : e.params) params[k] = v;
  if (e.order > 0) params["N"] = e.order;
  e.effect = {{"type", t}, {"params", params}};
  if (!kind.channel.empty()) {
    e.effect["channel"] = kind.channel;
    e.effect["name"] = t + "_" + kind.channel;  // two sensor effects of one type may coexist
  }
  return e;
}

// An effect outside the library: expression effects (the truth, parameter(s) at their true
// value) and the addresses an engineer would fit once they have written the same form.
struct OutsideEffect {
  std::string form;                     // name of the form
  std::string what;                     // in words
  std::vector<json> effects;            // expression effects, parameters at the true values
  std::map<std::string, double> truth;  // address -> true value
  std::string unit;                     // of the parameter
};

// The forms, each with its parameter's range (log-uniform magnitude; "+-" = random sign):
//   rack_spring       f_r    += -k*x_r                          k  [300, 3e4] N/m
//   rack_quad_drag    f_r    += -c*v_r*|v_r|                    c  [1e4, 3e6] N*s^2/m^2
//   rack_periodic     f_r    += a*sin(6854.3*x_r)               a  +-[2, 60] N; period 0.917 mm
//                    of rack travel = 2.5 cycles per motor revolution, half way between two
//                    cogging orders, so no motor_cogging can stand in for it
//   rack_cubic_spring f_r    += -k3*(1000*x_r)^3                k3 [0.1, 5] N (force at 1 mm)
//   column_stiffness  tau_sw += -dk*(theta_sw-theta_pg), tau_pg += dk*(theta_sw-theta_pg)
//                                                               dk +-[3, 45] N*m/rad (2-30 % of
//                    k_tb, a stiffness in parallel with the torsion bar that its sensor misses)
//   torsion_damper    tau_sw += -c*(omega_sw-omega_pg), tau_pg += c*(omega_sw-omega_pg)
//                                                               c  [0.01, 0.5] N*m*s/rad
//   assist_lag        a fraction g of the assist arrives through a first-order lag of time
//                    constant T uniform in [2, 15] ms, built on the motor DOF (at rest on the
//                    isolated bench): tau_em += T_in - c*omega_em with c = J_em/T - h_em makes
//                    (h_em + c)*omega_em the lagged T_in; tau_pg += i*g*((h_em+c)*omega_em - T_in)
//                                                               g  [0.05, 1]
//   column_crosstalk  tau_sw += g*T_in                          g  +-[0.02, 0.3]
//                    (not on tau_pg: i*g*T_in there is, to within the noise, a drift of the
//                    base parameter i, which is in the library: seed 11 found it as i)
//   column_spring     tau_sw += -k*theta_sw                     k  [0.05, 5] N*m/rad
//   column_quad_drag  tau_sw += -c*omega_sw*|omega_sw|          c  [5e-3, 0.5] N*m*s^2/rad^2
// Bounds of the fitted parameters are wide (decades beyond the range): the engineer knows the
// form, not the magnitude.
std::vector<std::string> OutsideForms() {
  return {"rack_spring",      "rack_quad_drag", "rack_periodic", "rack_cubic_spring",
          "column_stiffness", "torsion_damper", "assist_lag",    "column_crosstalk",
          "column_spring",    "column_quad_drag"};
}

std::string Fmt(double v, int digits = 6) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

json Expression(const std::string& name, const std::string& target, const std::string& expr,
                const std::map<std::string, double>& params,
                const std::map<std::string, std::pair<double, double>>& bounds) {
  json j = {{"type", "expression"}, {"name", name}, {"target", target}, {"expr", expr}};
  j["params"] = json::object();
  j["bounds"] = json::object();
  for (const auto& [k, v] : params) j["params"][k] = v;
  for (const auto& [k, b] : bounds) j["bounds"][k] = {b.first, b.second};
  return j;
}

OutsideEffect DrawOutside(const std::string& form, const Model& model, Rng& rng) {
  OutsideEffect o;
  o.form = form;
  const double i = model.nominal()[model.ParameterIndex("i")];
  auto one = [&](const std::string& target, const std::string& expr, const std::string& p,
                 double value, std::pair<double, double> bounds) {
    o.effects.push_back(Expression(form, target, expr, {{p, value}}, {{p, bounds}}));
    o.truth[form + "." + p] = value;
  };
  if (form == "rack_spring") {
    one("f_r", "-k * x_r", "k", LogUniform(rng, 300, 3e4), {0, 1e8});
    o.what = "centring spring on the rack";
    o.unit = "N/m";
  } else if (form == "rack_quad_drag") {
    one("f_r", "-c * v_r * abs(v_r)", "c", LogUniform(rng, 1e4, 3e6), {0, 1e10});
    o.what = "quadratic drag on the rack";
    o.unit = "N*s^2/m^2";
  } else if (form == "rack_periodic") {
    one("f_r", "a * sin(6854.3 * x_r)", "a", RandomSign(rng) * LogUniform(rng, 2, 60), {-1e5, 1e5});
    o.what = "periodic rack force, period 0.917 mm";
    o.unit = "N";
  } else if (form == "rack_cubic_spring") {
    one("f_r", "-k3 * (1000 * x_r)^3", "k3", LogUniform(rng, 0.1, 5), {0, 1e6});
    o.what = "cubic spring on the rack";
    o.unit = "N";
  } else if (form == "column_stiffness") {
    const double dk = RandomSign(rng) * LogUniform(rng, 3, 45);
    o.effects.push_back(Expression(form + "_sw", "tau_sw", "-dk * (theta_sw - theta_pg)",
                                   {{"dk", dk}}, {{"dk", {-140, 1e4}}}));
    o.effects.push_back(Expression(form + "_pg", "tau_pg", "dk * (theta_sw - theta_pg)",
                                   {{"dk", dk}}, {{"dk", {-140, 1e4}}}));
    o.truth = {{form + "_sw.dk", dk}, {form + "_pg.dk", dk}};
    o.what = "stiffness in parallel with the torsion bar";
    o.unit = "N*m/rad";
  } else if (form == "torsion_damper") {
    const double c = LogUniform(rng, 0.01, 0.5);
    o.effects.push_back(Expression(form + "_sw", "tau_sw", "-c * (omega_sw - omega_pg)",
                                   {{"c", c}}, {{"c", {0, 1e3}}}));
    o.effects.push_back(Expression(form + "_pg", "tau_pg", "c * (omega_sw - omega_pg)",
                                   {{"c", c}}, {{"c", {0, 1e3}}}));
    o.truth = {{form + "_sw.c", c}, {form + "_pg.c", c}};
    o.what = "damper across the torsion bar";
    o.unit = "N*m*s/rad";
  } else if (form == "assist_lag") {
    const double T = Uniform(rng, 2e-3, 15e-3);  // lag time constant [s]
    const double J_em = model.nominal()[model.ParameterIndex("J_em")];
    const double h_em = model.nominal()[model.ParameterIndex("h_em")];
    const double c = J_em / T - h_em;  // extra motor damping [N*m*s/rad] giving time constant T
    const double g = LogUniform(rng, 0.05, 1.0);
    // The filter: no parameter, the same in the truth and in the engineer's form.
    o.effects.push_back(Expression(form + "_filter", "tau_em", "T_in - " + Fmt(c) + " * omega_em",
                                   {}, {}));
    o.effects.push_back(Expression(form, "tau_pg",
                                   Fmt(i) + " * g * (" + Fmt(h_em + c) + " * omega_em - T_in)",
                                   {{"g", g}}, {{"g", {0, 10}}}));
    o.truth = {{form + ".g", g}};
    o.what = "assist through a " + Fmt(T * 1e3, 3) + " ms first-order lag";
    o.unit = "-";
  } else if (form == "column_crosstalk") {
    one("tau_sw", "g * T_in", "g", RandomSign(rng) * LogUniform(rng, 0.02, 0.3), {-10, 10});
    o.what = "torque proportional to T_in on the steering column";
    o.unit = "-";
  } else if (form == "column_spring") {
    one("tau_sw", "-k * theta_sw", "k", LogUniform(rng, 0.05, 5), {0, 1e5});
    o.what = "spring from the steering column to ground";
    o.unit = "N*m/rad";
  } else if (form == "column_quad_drag") {
    one("tau_sw", "-c * omega_sw * abs(omega_sw)", "c", LogUniform(rng, 5e-3, 0.5), {0, 1e5});
    o.what = "quadratic drag on the steering column";
    o.unit = "N*m*s^2/rad^2";
  } else {
    throw std::logic_error("unknown outside form " + form);
  }
  return o;
}

// ---- units -------------------------------------------------------------------------------

struct Unit {
  std::string id;
  Class cls = Class::kClean;
  std::vector<TrueEffect> effects;  // single: 1, pair: 2
  std::string drift;                // drifted base parameter
  double drift_nominal = 0, drift_value = 0;
  std::optional<OutsideEffect> outside;
  testing::StationNoise noise;  // injected sigma per channel [SI]
  bool degrees = false;         // angle channel written in degrees
  std::uint64_t noise_seed = 0;
  Model truth = Model::Paper();
  double visibility = 0;  // noise-free RMS change / noise, worst trace and channel
  int draws = 1;          // draws until visible and simulable
  std::string truth_text;
};

// Noise-free station channels of a model on both tests (nullopt: the simulation diverges).
std::optional<std::vector<Measurement>> CleanRuns(const Profile& profile, const Model& model) {
  try {
    return testing::SyntheticUnit(profile, model, 1, testing::StationNoise{0.0, 0.0});
  } catch (const NumericalError&) {
    return std::nullopt;
  }
}

// Largest RMS difference over traces and channels between two noise-free unit simulations, in
// units of the unit's noise (EffectSize of tests/core/lab/diagnose_test.cpp, per unit's sigma).
double Visibility(const std::vector<Measurement>& a, const std::vector<Measurement>& b,
                  const testing::StationNoise& noise) {
  return testing::WorstRmsInNoise(a, b, noise);
}

std::string EffectText(const TrueEffect& e) {
  std::string s = e.kind.Label();
  for (const auto& [k, v] : e.params) s += " " + k + "=" + Fmt(v, 3);
  if (e.order > 0) s += " N=" + std::to_string(e.order);
  return s;
}

class Generator {
 public:
  Generator(const Profile& profile, std::uint64_t seed) : profile_(profile) {
    // One stream per class, seeded from the master stream in a fixed order, so unit k of a class
    // is the same whatever --only / --limit / --subset select.
    Rng master(seed);
    for (const auto& [c, name] : kClasses) class_seeds_[c] = master();
    base_ = CleanRuns(profile, profile.model);
    if (!base_) throw std::runtime_error("the profile's own model diverges");
  }

  // The first `count` units of class `c`.
  std::vector<Unit> Units(Class c, int count) {
    Rng rng(class_seeds_.at(c));
    std::vector<Kind> kinds = kLibraryKinds;
    std::vector<std::string> drifts = kDriftParameters;
    std::vector<std::string> forms = OutsideForms();
    std::shuffle(kinds.begin(), kinds.end(), rng);
    std::shuffle(drifts.begin(), drifts.end(), rng);
    std::shuffle(forms.begin(), forms.end(), rng);
    std::vector<Unit> out;
    for (int k = 0; k < count; ++k) {
      Unit u;
      u.cls = c;
      char id[32];
      std::snprintf(id, sizeof id, "%s-%02d", ClassName(c).c_str(), k + 1);
      u.id = id;
      u.noise.T_tb = kStationSigmaTtb * Uniform(rng, kNoiseFactorLo, kNoiseFactorHi);
      u.noise.theta_sw = kStationSigmaTheta * Uniform(rng, kNoiseFactorLo, kNoiseFactorHi);
      u.degrees = Uniform(rng, 0.0, 1.0) < kDegreesShare;
      u.noise_seed = rng() >> 1;  // SyntheticUnit uses seed and seed + 1
      switch (c) {
        case Class::kSingle:
          DrawUntilVisible(u, rng, [&](Rng& r) {
            u.effects = {DrawLibraryEffect(kinds[k % kinds.size()], r)};
          });
          break;
        case Class::kPair: {
          const int a = std::uniform_int_distribution<int>(0, int(kinds.size()) - 1)(rng);
          int b = std::uniform_int_distribution<int>(0, int(kinds.size()) - 2)(rng);
          if (b >= a) ++b;  // two different kinds
          DrawUntilVisible(u, rng, [&](Rng& r) {
            u.effects = {DrawLibraryEffect(kinds[a], r), DrawLibraryEffect(kinds[b], r)};
          });
          break;
        }
        case Class::kDrift:
          u.drift = drifts[k % drifts.size()];
          u.drift_nominal = profile_.model.nominal()[profile_.model.ParameterIndex(u.drift)];
          DrawUntilVisible(u, rng, [&](Rng& r) {
            const bool up = Uniform(r, 0.0, 1.0) < 0.5;
            u.drift_value = u.drift_nominal * (up ? LogUniform(r, 1.25, 2.0) : LogUniform(r, 0.5, 0.8));
          });
          break;
        case Class::kOutside:
          DrawUntilVisible(u, rng, [&](Rng& r) {
            u.outside = DrawOutside(forms[k % forms.size()], profile_.model, r);
          });
          break;
        case Class::kClean:
          u.truth = profile_.model;
          u.truth_text = "profile model, noise only";
          break;
      }
      out.push_back(std::move(u));
    }
    return out;
  }

 private:
  Model TruthOf(const Unit& u, int only = -1) const {
    Model m = profile_.model;
    for (std::size_t e = 0; e < u.effects.size(); ++e) {
      if (only < 0 || int(e) == only) m = testing::WithEffect(m, u.effects[e].effect);
    }
    if (!u.drift.empty()) m = testing::WithParameter(m, u.drift, u.drift_value);
    if (u.outside) {
      for (const json& e : u.outside->effects) m = testing::WithEffect(m, e);
    }
    return m;
  }

  // Draws until the truth simulates and shows: every hidden effect must be visible on its own
  // against the profile model AND on top of the other one (pairs), so both rounds have
  // something to find.
  template <class Draw>
  void DrawUntilVisible(Unit& u, Rng& rng, Draw draw) {
    for (u.draws = 1; u.draws <= kMaxDraws; ++u.draws) {
      draw(rng);
      u.truth = TruthOf(u);
      const auto full = CleanRuns(profile_, u.truth);
      if (!full) continue;
      double vis = Visibility(*base_, *full, u.noise);
      if (u.effects.size() == 2) {
        const auto only_a = CleanRuns(profile_, TruthOf(u, 0));
        const auto only_b = CleanRuns(profile_, TruthOf(u, 1));
        if (!only_a || !only_b) continue;
        // b on top of a, and a on top of b.
        vis = std::min(Visibility(*only_a, *full, u.noise), Visibility(*only_b, *full, u.noise));
      }
      if (!(vis >= kMinVisibility)) continue;
      u.visibility = vis;
      if (!u.effects.empty()) {
        for (const TrueEffect& e : u.effects) {
          u.truth_text += (u.truth_text.empty() ? "" : " + ") + EffectText(e);
        }
      } else if (!u.drift.empty()) {
        u.truth_text = u.drift + " " + Fmt(u.drift_nominal, 4) + " -> " + Fmt(u.drift_value, 4) +
                       " (x" + Fmt(u.drift_value / u.drift_nominal, 3) + ")";
      } else if (u.outside) {
        u.truth_text = u.outside->form + ": " + u.outside->what;
        for (const auto& [k, v] : u.outside->truth) u.truth_text += " " + k + "=" + Fmt(v, 3);
      }
      return;
    }
    throw std::runtime_error(u.id + ": no visible, simulable draw in " +
                             std::to_string(kMaxDraws) + " tries (check the ranges)");
  }

  const Profile& profile_;
  std::map<Class, std::uint64_t> class_seeds_;
  std::optional<std::vector<Measurement>> base_;
};

// ---- the pipeline ---------------------------------------------------------------------------

// Writes the unit's noisy traces as CSV files (theta_sw in degrees for a `degrees` unit: the
// values converted and the header `theta_sw [deg]`) and reads them back through the real reader
// and checks (LoadMeasurements), as `epsqc diagnose --measured` does.
std::vector<Measurement> StationFiles(const Profile& profile, const Unit& u,
                                      const std::filesystem::path& dir) {
  const std::vector<Measurement> runs =
      testing::SyntheticUnit(profile, u.truth, u.noise_seed, u.noise);
  std::filesystem::create_directories(dir);
  std::vector<std::string> paths;
  for (const Measurement& m : runs) {
    Trace t = m.trace;
    t.set_meta("serial", u.id);
    if (u.degrees) {
      for (double& v : t.channel("theta_sw")) v *= 180.0 / std::numbers::pi;
    }
    std::ostringstream csv;
    WriteTraceCsv(t, csv);
    std::string text = csv.str();
    if (u.degrees) {
      // WriteTraceCsv writes SI headers; the values above are degrees, so is the header.
      const std::string si = "theta_sw[rad]";
      const std::size_t at = text.find(si);
      if (at == std::string::npos) throw std::logic_error("no theta_sw[rad] header to replace");
      text.replace(at, si.size(), "theta_sw [deg]");
    }
    paths.push_back((dir / (u.id + "-" + m.test + ".csv")).string());
    std::ofstream f(paths.back(), std::ios::binary);
    f << text;
    if (!f) throw std::runtime_error("cannot write " + paths.back());
  }
  return LoadMeasurements(profile, paths);
}

// Residual RMS / injected noise of a model on every trace and channel ("pulse T_tb" -> ratio).
std::map<std::string, double> ResidualRatios(const Profile& profile, const Model& model,
                                             const std::vector<Measurement>& runs,
                                             const testing::StationNoise& noise) {
  std::map<std::string, double> out;
  std::vector<Trace> sim;
  try {
    const Evaluator evaluator(model, profile, runs);
    sim = evaluator.Simulate(model.nominal());
  } catch (const NumericalError&) {
    for (const Measurement& m : runs) {
      out[m.test + " T_tb"] = INFINITY;
      out[m.test + " theta_sw"] = INFINITY;
    }
    return out;
  }
  for (std::size_t r = 0; r < runs.size(); ++r) {
    for (const auto& [channel, sigma] :
         {std::pair{"T_tb", noise.T_tb}, std::pair{"theta_sw", noise.theta_sw}}) {
      const auto& y = runs[r].trace.channel(channel);
      const auto& ym = sim[r].channel(channel);
      double ss = 0;
      for (std::size_t k = 0; k < y.size(); ++k) ss += (y[k] - ym[k]) * (y[k] - ym[k]);
      out[runs[r].test + " " + channel] = std::sqrt(ss / y.size()) / sigma;
    }
  }
  return out;
}

double Worst(const std::map<std::string, double>& ratios) {
  double w = 0;
  for (const auto& [k, v] : ratios) w = std::max(w, v);
  return w;
}

struct ParamCheck {
  std::string name;
  double truth = 0, fitted = NAN;
  bool ok = false;
  std::string rule;  // how it was judged
};

ParamCheck Check(std::string name, double truth, double fitted) {
  ParamCheck c;
  c.name = std::move(name);
  c.truth = truth;
  c.fitted = fitted;
  return c;
}

// The instance of a library kind in a model (-1: none).
int FindKind(const Model& model, const Kind& kind) {
  for (std::size_t e = 0; e < model.effects().size(); ++e) {
    const auto& eff = model.effects()[e];
    if (eff->type() == kind.type && (kind.channel.empty() || SensedChannel(*eff) == kind.channel))
      return int(e);
  }
  return -1;
}

double Param(const Model& model, int effect, const std::string& name) {
  const std::string address = model.effects()[effect]->name() + "." + name;
  return model.nominal()[model.ParameterIndex(address)];
}

double WrapPi(double a) {
  a = std::fmod(a + std::numbers::pi, 2 * std::numbers::pi);
  if (a < 0) a += 2 * std::numbers::pi;
  return a - std::numbers::pi;
}

// Judges the parameters of a true effect against a model holding the diagnosed one.
std::vector<ParamCheck> CheckEffect(const TrueEffect& t, const Model& model,
                                    const testing::StationNoise& noise) {
  std::vector<ParamCheck> out;
  const int e = FindKind(model, t.kind);
  if (e < 0) return out;
  double sign = 1.0, phi_shift = 0.0;
  if (t.kind.type == "motor_cogging") {
    const double A = Param(model, e, "A");
    if (A < 0) sign = -1.0, phi_shift = std::numbers::pi;  // (-A, phi + pi) is the same torque
    ParamCheck n = Check("N", double(t.order), Param(model, e, "N"));
    n.ok = n.fitted == n.truth;
    n.rule = "exact";
    out.push_back(n);
  }
  for (const auto& [name, truth] : t.params) {
    ParamCheck c = Check(name, truth, Param(model, e, name));
    if (name == "A") c.fitted *= sign;
    if (name == "phi") {
      c.fitted = WrapPi(c.fitted + phi_shift);
      c.ok = std::abs(WrapPi(c.fitted - truth)) <= kPhaseTolerance;
      c.rule = "+-" + Fmt(kPhaseTolerance, 2) + " rad";
    } else if (name == "offset") {
      const double sigma = t.kind.channel == "T_tb" ? noise.T_tb : noise.theta_sw;
      const double err = std::abs(c.fitted - truth);
      c.ok = err <= kParameterTolerance * std::abs(truth) || err <= kOffsetNoiseTolerance * sigma;
      c.rule = "20 % or 0.2x noise";
    } else {
      // Every effect parameter judged here is 0 (absent) in the profile: 20 % of the value.
      c.ok = std::abs(c.fitted - truth) <= kParameterTolerance * std::abs(truth);
      c.rule = "20 %";
    }
    out.push_back(c);
  }
  return out;
}

struct Round {
  Diagnosis diagnosis;
  double seconds = 0;
};

struct Result {
  const Unit* unit = nullptr;
  std::vector<Round> rounds;
  std::vector<ParamCheck> params;
  std::map<std::string, double> residual;   // applied / expression-fitted model vs injected noise
  std::map<std::string, double> truth_residual;  // the truth model itself (should be ~1)
  double seconds = 0;                       // diagnosis time (all rounds)
  double fit_seconds = 0;                   // outside: the expression fit
  std::optional<ProfileFit> expression_fit;
  bool right = false;
  // outside: the library's answer applied as the diagnosis says (the explained best; or the
  // partly_explained best and a second round's explained best) reproduces the data within
  // kResidualFactor of the injected noise on every trace and channel: at this noise no
  // diagnosis can tell the hidden form from those library effects. Counted apart, not in the
  // share.
  bool indistinguishable = false;
  std::map<std::string, double> stand_in_residual;
  std::vector<std::string> why;  // why wrong
  std::string error;             // an exception
};

std::string BestText(const Diagnosis& d) {
  if (d.candidates.empty()) return "(none)";
  const CandidateOutcome& b = d.candidates.front();
  return b.label + (b.channel.empty() ? "" : "@" + b.channel) + (b.ok ? "" : " (not ok)");
}

std::string BestKey(const Diagnosis& d) {
  if (d.candidates.empty()) return "";
  const CandidateOutcome& b = d.candidates.front();
  return b.channel.empty() ? b.label : b.label + "@" + b.channel;
}

struct Settings {
  int threads = 0;
  double deadline = 30;
  bool verbose = false;
};

Round RunDiagnose(const Profile& profile, const std::vector<Measurement>& runs,
                  const Settings& s) {
  DiagnoseOptions options;
  options.threads = s.threads;
  if (s.verbose) {
    const auto t0 = Clock::now();
    options.progress = [t0](const DiagnoseProgress& p) {
      std::printf("  [%s %2d/%2d %6.1f s] %s done; best so far: %s\n", p.stage.c_str(), p.done,
                  p.total, std::chrono::duration<double>(Clock::now() - t0).count(), p.last.c_str(),
                  p.best.empty() ? "-" : p.best.c_str());
      std::fflush(stdout);
    };
  }
  options.deadline_seconds = s.deadline;  // per Diagnose() call: a pair has two
  Round r;
  const auto t0 = Clock::now();
  r.diagnosis = Diagnose(profile, runs, options);
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  if (s.verbose) std::cout << DiagnosisText(r.diagnosis) << "\n";
  return r;
}

void CheckResidual(Result& res, const std::string& what) {
  const double w = Worst(res.residual);
  if (!(w <= kResidualFactor)) {
    std::string worst_at;
    for (const auto& [k, v] : res.residual) {
      if (v == w) worst_at = k;
    }
    res.why.push_back(what + " leaves " + Fmt(w, 3) + "x the injected noise on " + worst_at +
                      " (> " + Fmt(kResidualFactor, 2) + ")");
  }
}

void CheckParams(Result& res) {
  for (const ParamCheck& p : res.params) {
    if (!p.ok) {
      res.why.push_back(p.name + " = " + Fmt(p.fitted, 4) + ", true " + Fmt(p.truth, 4) + " (" +
                        p.rule + ")");
    }
  }
}

Result RunUnit(const Profile& profile, const Unit& u, const std::filesystem::path& dir,
               const Settings& s) {
  Result res;
  res.unit = &u;
  try {
    const std::vector<Measurement> runs = StationFiles(profile, u, dir);
    res.truth_residual = ResidualRatios(profile, u.truth, runs, u.noise);
    if (s.verbose) std::cout << "--- " << u.id << ": " << u.truth_text << "\n";
    res.rounds.push_back(RunDiagnose(profile, runs, s));
    const Diagnosis& d = res.rounds[0].diagnosis;
    switch (u.cls) {
      case Class::kClean:
        if (d.verdict != DiagnosisVerdict::kAdequate) {
          res.why.push_back("verdict " + ToString(d.verdict) + " (best " + BestText(d) +
                            "), not adequate");
        }
        res.residual = ResidualRatios(profile, profile.model, runs, u.noise);
        break;
      case Class::kSingle:
      case Class::kDrift: {
        if (d.verdict != DiagnosisVerdict::kExplained)
          res.why.push_back("verdict " + ToString(d.verdict) + ", not explained");
        if (d.candidates.empty()) {
          res.why.push_back("no candidate");
          break;
        }
        const CandidateOutcome& best = d.candidates.front();
        const std::string want = u.cls == Class::kDrift ? u.drift : u.effects[0].kind.Label();
        if (BestKey(d) != want) res.why.push_back("best is " + BestText(d) + ", truth " + want);
        Profile applied = profile;
        ApplyCandidate(applied, d, best, runs);
        if (u.cls == Class::kDrift) {
          ParamCheck c = Check(u.drift, u.drift_value,
                               applied.model.nominal()[applied.model.ParameterIndex(u.drift)]);
          // 20 % of the drift, not of the value: a fit that did not move must not pass.
          c.ok = std::abs(c.fitted - c.truth) <=
                 kParameterTolerance * std::abs(u.drift_value - u.drift_nominal);
          c.rule = "20 % of the drift";
          res.params = {c};
        } else if (BestKey(d) == want) {
          res.params = CheckEffect(u.effects[0], applied.model, u.noise);
        }
        CheckParams(res);
        res.residual = ResidualRatios(profile, applied.model, runs, u.noise);
        CheckResidual(res, "the applied model");
        break;
      }
      case Class::kPair: {
        std::set<std::string> hidden;
        for (const TrueEffect& e : u.effects) hidden.insert(e.kind.Label());
        if (d.verdict != DiagnosisVerdict::kExplained &&
            d.verdict != DiagnosisVerdict::kPartlyExplained) {
          res.why.push_back("round 1 verdict " + ToString(d.verdict));
        }
        if (d.candidates.empty()) {
          res.why.push_back("round 1: no candidate");
          break;
        }
        const std::string first = BestKey(d);
        if (!hidden.contains(first)) res.why.push_back("round 1 best is " + BestText(d));
        Profile once = profile;
        ApplyCandidate(once, d, d.candidates.front(), runs);
        res.rounds.push_back(RunDiagnose(once, runs, s));
        const Diagnosis& d2 = res.rounds[1].diagnosis;
        if (d2.verdict != DiagnosisVerdict::kExplained)
          res.why.push_back("round 2 verdict " + ToString(d2.verdict));
        if (d2.candidates.empty()) {
          res.why.push_back("round 2: no candidate");
          break;
        }
        const std::string second = BestKey(d2);
        if (!hidden.contains(second) || second == first) {
          res.why.push_back("round 2 best is " + BestText(d2));
        }
        Profile twice = once;
        ApplyCandidate(twice, d2, d2.candidates.front(), runs);
        for (const TrueEffect& e : u.effects) {
          if (FindKind(twice.model, e.kind) < 0) continue;  // already a "best is" reason
          for (ParamCheck c : CheckEffect(e, twice.model, u.noise)) {
            c.name = e.kind.Label() + "." + c.name;
            res.params.push_back(c);
          }
        }
        CheckParams(res);
        res.residual = ResidualRatios(profile, twice.model, runs, u.noise);
        CheckResidual(res, "the model after two rounds");
        break;
      }
      case Class::kOutside: {
        if (d.verdict != DiagnosisVerdict::kUnexplained) {
          res.why.push_back("verdict " + ToString(d.verdict) + " (best " + BestText(d) +
                            "), not unexplained");
        }
        if ((d.verdict == DiagnosisVerdict::kExplained ||
             d.verdict == DiagnosisVerdict::kPartlyExplained) &&
            !d.candidates.empty()) {
          // The library's answer applied as the diagnosis says: the best candidate, and for
          // partly_explained a second round's explained best on top (that round is for the
          // judgement only; its time is not the unit's).
          Profile stand_in = profile;
          ApplyCandidate(stand_in, d, d.candidates.front(), runs);
          bool complete = d.verdict == DiagnosisVerdict::kExplained;
          if (!complete) {
            const Round again = RunDiagnose(stand_in, runs, s);
            if (again.diagnosis.verdict == DiagnosisVerdict::kExplained &&
                !again.diagnosis.candidates.empty()) {
              ApplyCandidate(stand_in, again.diagnosis, again.diagnosis.candidates.front(), runs);
              complete = true;
            }
          }
          if (complete) {
            res.stand_in_residual = ResidualRatios(profile, stand_in.model, runs, u.noise);
            res.indistinguishable = Worst(res.stand_in_residual) <= kResidualFactor;
          }
        }
        // The engineer writes the true form with its parameter(s) at 0 and fits it.
        Profile with_form = profile;
        std::vector<std::string> free;
        for (json e : u.outside->effects) {
          for (auto it = e["params"].begin(); it != e["params"].end(); ++it) {
            it.value() = 0.0;
            free.push_back(e["name"].get<std::string>() + "." + it.key());
          }
          with_form.model = testing::WithEffect(with_form.model, e);
        }
        const auto t0 = Clock::now();
        res.expression_fit = FitProfile(with_form, runs, free, s.threads);
        res.fit_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
        if (s.verbose) std::cout << ProfileFitText(*res.expression_fit) << "\n";
        for (const FittedParameter& p : res.expression_fit->fit.fitted) {
          ParamCheck c = Check(p.name, u.outside->truth.at(p.name), p.value);
          c.ok = true;  // reported, not judged: the residual is the criterion
          c.rule = "reported";
          res.params.push_back(c);
        }
        res.residual = ResidualRatios(profile, res.expression_fit->model, runs, u.noise);
        CheckResidual(res, "the fitted expression form");
        break;
      }
    }
  } catch (const std::exception& e) {
    res.error = e.what();
    res.why.push_back(std::string("exception: ") + e.what());
  }
  for (const Round& r : res.rounds) res.seconds += r.seconds;
  res.right = res.why.empty();
  return res;
}

// ---- reporting -------------------------------------------------------------------------------

json ParamJson(const ParamCheck& p) {
  return {{"name", p.name}, {"true", p.truth},
          {"fitted", std::isfinite(p.fitted) ? json(p.fitted) : json(nullptr)},
          {"ok", p.ok}, {"rule", p.rule}};
}

json RatiosJson(const std::map<std::string, double>& m) {
  json j = json::object();
  for (const auto& [k, v] : m) j[k] = std::isfinite(v) ? json(v) : json(nullptr);
  return j;
}

json CandidateJson(const CandidateOutcome& o) {
  json j = {{"kind", o.kind}, {"label", o.label}, {"ok", o.ok}, {"worst_ratio", o.worst_ratio},
            {"delta_bic", o.delta_bic}, {"change", CandidateChange(o)}};
  if (!o.channel.empty()) j["channel"] = o.channel;
  return j;
}

// What the matrix says of a unit (also the start of a result that never came back).
json UnitJson(const Unit& u) {
  json j;
  j["id"] = u.id;
  j["class"] = ClassName(u.cls);
  j["truth"] = u.truth_text;
  j["truth_model"] = u.truth.ToJson();
  j["noise"] = {{"T_tb", u.noise.T_tb}, {"theta_sw", u.noise.theta_sw}};
  j["angle_unit"] = u.degrees ? "deg" : "rad";
  j["noise_seed"] = u.noise_seed;
  j["visibility"] = u.visibility;
  j["draws"] = u.draws;
  return j;
}

double Finite(double v) { return std::isfinite(v) ? v : 1e300; }

json ResultJson(const Result& r) {
  json j = UnitJson(*r.unit);
  j["rounds"] = json::array();
  for (const Round& round : r.rounds) {
    const Diagnosis& d = round.diagnosis;
    json rj = {{"verdict", d.verdict}, {"best", BestText(d)}, {"summary", d.summary},
               {"seconds", round.seconds}, {"partial", d.partial}, {"not_tried", d.not_tried},
               {"evaluations", d.evaluations}, {"baseline_worst_ratio", d.baseline_worst_ratio},
               {"noise_estimated", d.noise}};
    rj["candidates"] = json::array();
    for (std::size_t k = 0; k < d.candidates.size() && k < 3; ++k) {
      rj["candidates"].push_back(CandidateJson(d.candidates[k]));
    }
    j["rounds"].push_back(rj);
  }
  j["params"] = json::array();
  for (const ParamCheck& p : r.params) j["params"].push_back(ParamJson(p));
  j["residual_ratio"] = RatiosJson(r.residual);
  j["residual_worst"] = Finite(Worst(r.residual));
  j["truth_residual_ratio"] = RatiosJson(r.truth_residual);
  j["truth_residual_worst"] = Finite(Worst(r.truth_residual));
  j["seconds"] = r.seconds;
  if (r.expression_fit) {
    j["expression_fit"] = ProfileFitToJson(*r.expression_fit);
    j["expression_fit_seconds"] = r.fit_seconds;
  }
  j["right"] = r.right;
  j["indistinguishable"] = r.indistinguishable;
  if (!r.stand_in_residual.empty()) {
    j["stand_in_residual_worst"] = Finite(Worst(r.stand_in_residual));
  }
  j["why"] = r.why;
  return j;
}

void PrintUnit(const json& r) {
  std::string verdicts, best;
  for (const json& round : r["rounds"]) {
    verdicts += (verdicts.empty() ? "" : " / ") + round["verdict"].get<std::string>() +
                (round.value("partial", false) ? " (partial: deadline)" : "");
    best += (best.empty() ? "" : " / ") + round["best"].get<std::string>();
  }
  std::printf("%-11s %-7s %s  [noise %.2gx %.2gx, %s, vis %.3gx]\n",
              r["id"].get<std::string>().c_str(), r["class"].get<std::string>().c_str(),
              r["truth"].get<std::string>().c_str(),
              r["noise"]["T_tb"].get<double>() / kStationSigmaTtb,
              r["noise"]["theta_sw"].get<double>() / kStationSigmaTheta,
              r["angle_unit"].get<std::string>().c_str(), r["visibility"].get<double>());
  std::printf("            verdict %s, best %s\n", verdicts.empty() ? "-" : verdicts.c_str(),
              best.empty() ? "-" : best.c_str());
  if (!r["params"].empty()) {
    std::string s;
    for (const json& p : r["params"]) {
      s += (s.empty() ? "" : ", ") + p["name"].get<std::string>() + " " +
           (p["fitted"].is_number() ? Fmt(p["fitted"].get<double>(), 4) : "-") + "/" +
           Fmt(p["true"].get<double>(), 4) + (p["ok"].get<bool>() ? "" : " !");
    }
    std::printf("            fitted/true: %s\n", s.c_str());
  }
  const std::string fit = r.contains("expression_fit_seconds")
                              ? ", expression fit " +
                                    Fmt(r["expression_fit_seconds"].get<double>(), 3) + " s"
                              : "";
  auto ratio = [](const json& v) {
    return v.get<double>() < 1e300 ? Fmt(v.get<double>(), 3) + "x" : std::string("-");
  };
  std::printf("            residual %s injected noise (truth model %s), time %.2f s%s -> %s\n",
              ratio(r["residual_worst"]).c_str(), ratio(r["truth_residual_worst"]).c_str(),
              r["seconds"].get<double>(), fit.c_str(),
              r["right"].get<bool>()                        ? "RIGHT"
              : r.value("indistinguishable", false) ? "INDISTINGUISHABLE (the library stand-in "
                                                        "reproduces the data; not in the share)"
                                                      : "WRONG");
  for (const json& w : r["why"]) std::printf("            why: %s\n", w.get<std::string>().c_str());
  std::fflush(stdout);
}

// Runs a unit in a child process, so that a diagnosis that does not return cannot stop the
// scorecard: after `timeout` seconds the child is killed and the unit is wrong ("did not
// finish"), with the timeout as its time. The parent has no threads when it forks (the
// diagnosis's threads live in the child). timeout <= 0: in this process, no limit.
json RunUnitGuarded(const Profile& profile, const Unit& u, const std::filesystem::path& dir,
                    const Settings& s, double timeout) {
  if (timeout <= 0) return ResultJson(RunUnit(profile, u, dir, s));
  int fds[2];
  if (::pipe(fds) != 0) throw std::system_error(errno, std::generic_category(), "pipe");
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::system_error(errno, std::generic_category(), "fork");
  if (pid == 0) {
    ::close(fds[0]);
    int rc = 0;
    try {
      const std::string text = ResultJson(RunUnit(profile, u, dir, s)).dump();
      std::size_t done = 0;
      while (done < text.size()) {
        const ssize_t n = ::write(fds[1], text.data() + done, text.size() - done);
        if (n <= 0) break;
        done += static_cast<std::size_t>(n);
      }
    } catch (...) {
      rc = 3;
    }
    std::fflush(stdout);
    ::_exit(rc);
  }
  ::close(fds[1]);
  std::string text;
  const auto t0 = Clock::now();
  bool timed_out = false;
  char buf[65536];
  while (true) {
    const double left = timeout - std::chrono::duration<double>(Clock::now() - t0).count();
    if (left <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{fds[0], POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::min(left * 1000.0, 1e9)) + 1);
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;  // re-check the time left
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // EOF: the child is done
    text.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fds[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (!timed_out) {
    try {
      return json::parse(text);
    } catch (const json::exception&) {
    }
  }
  json j = UnitJson(u);
  j["rounds"] = json::array();
  j["params"] = json::array();
  j["residual_worst"] = 1e300;
  j["truth_residual_worst"] = 1e300;
  j["seconds"] = timed_out ? timeout : std::chrono::duration<double>(Clock::now() - t0).count();
  j["right"] = false;
  j["timed_out"] = timed_out;
  j["why"] = {timed_out ? "did not finish within " + Fmt(timeout, 4) + " s (killed)"
                        : "the unit's process failed (" +
                              (WIFSIGNALED(status) ? "signal " + std::to_string(WTERMSIG(status))
                                                   : "exit " + std::to_string(WEXITSTATUS(status))) +
                              ")"};
  return j;
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

int Main(int argc, char** argv) {
  CLI::App app{"epsqc_scorecard: the diagnosis on a randomized matrix of synthetic units"};
  std::uint64_t seed = 0;
  std::string subset = "full", json_path, only, profile_path = testing::ProfilePath(), csv_dir;
  int limit = -1;
  Settings s;
  app.add_option("--seed", seed, "seed of the matrix (std::mt19937_64)")->required();
  app.add_option("--subset", subset, "full: the whole matrix; ci: the first unit of each class")
      ->check(CLI::IsMember({"full", "ci"}));
  app.add_option("--json", json_path, "write every unit's result and the summary to FILE");
  app.add_option("--deadline", s.deadline, "deadline of each diagnosis [s] (DiagnoseOptions)")
      ->check(CLI::Range(1e-3, kMaxDiagnoseDeadline));
  app.add_option("--threads", s.threads, "threads of the diagnosis (0: all)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--only", only, "run only this class")
      ->check(CLI::IsMember({"single", "pair", "drift", "outside", "clean"}));
  app.add_option("--limit", limit, "at most K units of each class (the first K)")
      ->check(CLI::PositiveNumber);
  app.add_option("--profile", profile_path, "profile the matrix is built on");
  double unit_timeout = 600;
  app.add_option("--unit-timeout", unit_timeout,
                 "kill a unit's diagnosis after this many seconds and count it wrong (0: never, "
                 "and run it in this process)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--csv-dir", csv_dir, "keep the station CSV files here (default: a temp dir)");
  app.add_flag("--verbose", s.verbose, "print every diagnosis and expression fit");
  bool list = false;
  std::vector<std::string> unit_ids;
  app.add_option("--unit", unit_ids, "run only these units (ids as --list prints them)");
  app.add_flag("--list", list, "generate and print the matrix only (no diagnosis)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }

  Profile profile;
  try {
    profile = LoadProfile(profile_path);
  } catch (const std::exception& e) {
    std::cerr << "epsqc_scorecard: " << e.what() << "\n";
    return 2;
  }
  std::filesystem::path dir = csv_dir;
  const bool temp = csv_dir.empty();
  if (temp) {
    dir = std::filesystem::temp_directory_path() /
          ("epsqc-scorecard-" + std::to_string(::getpid()) + "-" + std::to_string(seed));
  }

  const std::map<Class, int> full = {{Class::kSingle, kSingles},
                                     {Class::kPair, kPairs},
                                     {Class::kDrift, kDrifts},
                                     {Class::kOutside, kOutsides},
                                     {Class::kClean, kCleans}};
  std::printf("epsqc_scorecard: seed %llu, subset %s%s%s, deadline %g s per diagnosis, threads %d\n\n",
              static_cast<unsigned long long>(seed), subset.c_str(),
              only.empty() ? "" : (", only " + only).c_str(),
              limit > 0 ? (", limit " + std::to_string(limit)).c_str() : "", s.deadline,
              s.threads);
  std::vector<Unit> units;
  try {
    Generator gen(profile, seed);
    for (const auto& [c, name] : kClasses) {
      if (!only.empty() && only != name) continue;
      int n = subset == "ci" ? 1 : full.at(c);
      if (limit > 0) n = std::min(n, limit);
      for (Unit& u : gen.Units(c, n)) {
        if (!unit_ids.empty() &&
            std::find(unit_ids.begin(), unit_ids.end(), u.id) == unit_ids.end()) {
          continue;
        }
        units.push_back(std::move(u));
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "epsqc_scorecard: generating the matrix: " << e.what() << "\n";
    return 1;
  }

  if (list) {
    for (const Unit& u : units) {
      std::printf("%-11s %-7s %s  [noise %.2gx %.2gx, %s, vis %.3gx, %d draws]\n", u.id.c_str(),
                  ClassName(u.cls).c_str(), u.truth_text.c_str(), u.noise.T_tb / kStationSigmaTtb,
                  u.noise.theta_sw / kStationSigmaTheta, u.degrees ? "deg" : "rad", u.visibility,
                  u.draws);
    }
    return 0;
  }

  std::vector<json> results;
  for (const Unit& u : units) {
    results.push_back(RunUnitGuarded(profile, u, dir, s, unit_timeout));
    PrintUnit(results.back());
  }
  if (temp) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }

  // Summary per class. A unit's time is all its rounds (a pair's two diagnoses); "worst diag"
  // is the longest single diagnosis (one round), what the deadline bounds.
  auto longest_round = [](const json& r) {
    double longest = 0;
    if (r.contains("rounds") && r["rounds"].is_array()) {
      for (const json& round : r["rounds"]) {
        if (round.contains("seconds")) longest = std::max(longest, round["seconds"].get<double>());
      }
    }
    return longest > 0 ? longest : r["seconds"].get<double>();
  };
  std::printf("\n%-8s %4s %6s %7s %8s %10s %10s %11s\n", "class", "n", "right", "indist",
              "share", "median s", "worst s", "worst diag");
  bool pass = true;
  json summary = json::object();
  for (const auto& [c, name] : kClasses) {
    std::vector<double> times;
    double worst_diagnosis = 0;
    int right = 0, indistinguishable = 0;
    for (const json& r : results) {
      if (r["class"] != name) continue;
      times.push_back(r["seconds"].get<double>());
      worst_diagnosis = std::max(worst_diagnosis, longest_round(r));
      right += r["right"].get<bool>();
      indistinguishable += !r["right"].get<bool>() && r.value("indistinguishable", false);
    }
    if (times.empty()) continue;
    // The share is over the units a diagnosis can get right: an indistinguishable outside unit
    // is neither right nor wrong (and a class made only of them has no share).
    const int judged = static_cast<int>(times.size()) - indistinguishable;
    const double share = judged > 0 ? double(right) / double(judged) : 1.0;
    const double target = subset == "ci" ? 1.0 : kTargetShare;
    pass = pass && share >= target;
    const double worst = *std::max_element(times.begin(), times.end());
    std::printf("%-8s %4zu %6d %7d %7.1f%% %10.2f %10.2f %11.2f%s\n", name.c_str(), times.size(),
                right, indistinguishable, 100 * share, Median(times), worst, worst_diagnosis,
                share >= target ? "" : "  < target");
    summary[name] = {{"n", times.size()},   {"right", right},
                     {"indistinguishable", indistinguishable},
                     {"share", share},      {"target", target},
                     {"median_seconds", Median(times)}, {"worst_seconds", worst},
                     {"worst_diagnosis_seconds", worst_diagnosis}};
  }
  std::vector<double> all;
  double worst_diagnosis = 0;
  for (const json& r : results) {
    all.push_back(r["seconds"].get<double>());
    worst_diagnosis = std::max(worst_diagnosis, longest_round(r));
  }
  if (!all.empty()) {
    std::printf("%-8s %4zu %6s %7s %8s %10.2f %10.2f %11.2f\n", "all", all.size(), "", "", "",
                Median(all), *std::max_element(all.begin(), all.end()), worst_diagnosis);
  }
  std::printf("\n%s\n", pass ? "PASS: every class reaches its target"
                             : "FAIL: a class is below its target");

  if (!json_path.empty()) {
    json j;
    j["schema"] = "epsqc.scorecard/1";
    j["seed"] = seed;
    j["subset"] = subset;
    j["only"] = only;
    j["limit"] = limit;
    j["deadline_seconds"] = s.deadline;
    j["threads"] = s.threads;
    j["thresholds"] = {{"target_share", kTargetShare},
                       {"residual_factor", kResidualFactor},
                       {"parameter_tolerance", kParameterTolerance},
                       {"phase_tolerance", kPhaseTolerance},
                       {"offset_noise_tolerance", kOffsetNoiseTolerance},
                       {"min_visibility", kMinVisibility}};
    j["units"] = json::array();
    j["unit_timeout_seconds"] = unit_timeout;
    for (const json& r : results) j["units"].push_back(r);
    j["summary"] = summary;
    j["pass"] = pass;
    std::ofstream f(json_path);
    f << j.dump(2) << "\n";
    if (!f) {
      std::cerr << "epsqc_scorecard: cannot write " << json_path << "\n";
      return 2;
    }
  }
  return pass ? 0 : 1;
}

}  // namespace epsqc::scorecard

int main(int argc, char** argv) { return epsqc::scorecard::Main(argc, argv); }
