#include "core/eol/teach_in.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "core/common/error.hpp"
#include "core/common/format.hpp"
#include "core/eol/check.hpp"
#include "core/ident/evaluation.hpp"
#include "core/ident/fit.hpp"
#include "core/ident/fit_profile.hpp"
#include "core/ident/measurements.hpp"
#include "core/model/units.hpp"

namespace epsqc {
namespace {

using nlohmann::json;

// Mean and sample standard deviation (N - 1) of `v` (at least 2 values).
std::pair<double, double> MeanSigma(const std::vector<double>& v) {
  double mean = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  double ss = 0;
  for (double x : v) ss += (x - mean) * (x - mean);
  return {mean, std::sqrt(ss / static_cast<double>(v.size() - 1))};
}

double MinimumOf(const std::map<std::string, double>& minimums, const std::string& channel) {
  const auto it = minimums.find(channel);
  return it == minimums.end() ? 0.0 : it->second;
}

// The SI unit of a channel (docs/model.md §6), for messages.
std::string UnitOf(const std::string& channel) {
  const ChannelInfo* info = FindChannel(channel);
  return info ? std::string(info->si_unit) : "";
}

// The chance that the sensor noise alone exceeds a taught max limit on one trace.
constexpr double kMaxNoiseExceedance = 1e-3;

// z with n * 2 * (1 - Phi(z)) = kMaxNoiseExceedance: the largest of n Gaussian samples stays
// below z sigma with probability 1 - kMaxNoiseExceedance (5.0 for 2001 samples, 5.3 for 10001).
double NoiseExtremeFactor(std::size_t n) {
  const boost::math::normal gauss;
  return boost::math::quantile(gauss, 1.0 - kMaxNoiseExceedance / (2.0 * static_cast<double>(n)));
}

// A time as written into a profile: to 1e-9 s, so that 0.1 * 3 is written 0.3.
double RoundTime(double t) { return std::round(t * 1e9) / 1e9; }

void RequireOption(bool ok, const std::string& name, const std::string& problem) {
  if (!ok) throw InputError("", "option " + name, problem);
}

void ValidateOptions(const TeachInOptions& o) {
  RequireOption(std::isfinite(o.k) && o.k > 0, "k",
                "must be a number > 0, got " + FormatNumber(o.k, 4));
  RequireOption(std::isfinite(o.window) && o.window > 0, "window",
                "must be a time > 0 s, got " + FormatNumber(o.window, 4));
  for (const auto* m : {&o.min_envelope, &o.min_rms, &o.min_max}) {
    for (const auto& [c, v] : *m) {
      RequireOption(std::isfinite(v) && v >= 0, "minimum of " + c, "must be >= 0");
    }
  }
  for (const auto& [name, v] :
       {std::pair{"min_lag", o.min_lag}, std::pair{"min_final_half_width", o.min_final_half_width},
        std::pair{"min_peak_half_width", o.min_peak_half_width},
        std::pair{"min_parameter_relative_half_width", o.min_parameter_relative_half_width}}) {
    RequireOption(std::isfinite(v) && v >= 0, name, "must be >= 0, got " + FormatNumber(v, 4));
  }
}

// The teach-in of one envelope channel: windows of `window` s from t = 0 until past the last
// sample, each as wide as the good units spread in it.
EnvelopeBand TeachEnvelope(const std::string& channel, const std::vector<double>& t,
                           const std::vector<const std::vector<double>*>& units,
                           const std::vector<double>& bench, const TeachInOptions& o,
                           std::vector<TaughtLimit>& limits) {
  EnvelopeBand band;
  band.channel = channel;
  // Windows [k W, (k + 1) W) for k = 0 .. floor(t_last / W): the last one holds the last sample.
  const std::size_t count = static_cast<std::size_t>(std::floor(t.back() / o.window + 1e-9)) + 1;
  for (std::size_t k = 0; k < count; ++k) {
    band.windows.push_back({RoundTime(k * o.window), RoundTime((k + 1) * o.window), 0.0, 0.0});
  }
  // Per window: the sample where |mean dev| + k sigma is largest.
  struct Worst {
    double width = -1, mean = 0, sigma = 0;
  };
  std::vector<Worst> worst(band.windows.size());
  std::vector<double> dev(units.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const int w = band.WindowAt(t[i]);
    if (w < 0) continue;  // cannot happen: the windows cover [0, past t_last)
    for (std::size_t u = 0; u < units.size(); ++u) dev[u] = (*units[u])[i] - bench[i];
    const auto [mean, sigma] = MeanSigma(dev);
    const double width = std::abs(mean) + o.k * sigma;
    if (width > worst[w].width) worst[w] = {width, std::abs(mean), sigma};
  }
  const double minimum = MinimumOf(o.min_envelope, channel);
  for (std::size_t w = 0; w < band.windows.size(); ++w) {
    EnvelopeWindow& win = band.windows[w];
    win.abs = std::max(std::max(worst[w].width, 0.0), minimum);
    band.abs = std::max(band.abs, win.abs);  // outside every window: the widest
    limits.push_back({"envelope." + channel + ".windows[" + std::to_string(w) + "]",
                      UnitOf(channel), worst[w].mean, worst[w].sigma, std::nullopt, win.abs,
                      worst[w].width < minimum, std::nullopt});
  }
  return band;
}

}  // namespace

TeachInResult TeachIn(const Profile& profile, const std::string& test,
                      const std::vector<Trace>& good, const TeachInOptions& options,
                      const std::string& source) {
  std::vector<std::string> sources;
  for (std::size_t u = 0; u < good.size(); ++u) {
    std::string name = (source.empty() ? "" : source + " ") + "unit " + std::to_string(u + 1);
    if (const auto serial = good[u].meta("serial"); serial && !serial->empty()) {
      name += " (serial " + *serial + ")";
    }
    sources.push_back(std::move(name));
  }
  if (good.size() < kMinTeachInUnits) {
    throw InputError(source, "units",
                     "teach-in needs at least " + std::to_string(kMinTeachInUnits) +
                         " known-good units, got " + std::to_string(good.size()));
  }
  return TeachIn(profile, test, good, sources, options);
}

TeachInResult TeachIn(const Profile& profile, const std::string& test,
                      const std::vector<Trace>& good, const std::vector<std::string>& unit_sources,
                      const TeachInOptions& options) {
  ValidateOptions(options);
  profile.Test(test);  // an unknown test is bad input before anything else
  if (unit_sources.size() != good.size()) {
    throw std::invalid_argument("TeachIn: one source per unit is needed");
  }
  if (good.size() < kMinTeachInUnits) {
    throw InputError("", "units",
                     "teach-in needs at least " + std::to_string(kMinTeachInUnits) +
                         " known-good units, got " + std::to_string(good.size()));
  }
  // Each unit: of this test, following its excitation, on one common grid and channel set.
  std::vector<Measurement> units;
  for (std::size_t u = 0; u < good.size(); ++u) {
    Measurement m = CheckMeasurement(profile, good[u], unit_sources[u]);
    if (m.test != test) {
      throw InputError(
          unit_sources[u], "metadata 'test'",
          "the unit was measured on test '" + m.test + "', the teach-in is of '" + test + "'");
    }
    if (!units.empty()) {
      RequireChannels(m.trace, ComparedChannels(units.front().trace), unit_sources[u]);
      if (m.trace.channel("t") != units.front().trace.channel("t")) {
        throw InputError(unit_sources[u], "t",
                         "its sample times differ from those of " + unit_sources.front() + " (" +
                             std::to_string(m.trace.num_samples()) + " vs " +
                             std::to_string(units.front().trace.num_samples()) +
                             " samples); teach-in compares the units sample by sample");
      }
    }
    units.push_back(std::move(m));
  }
  const std::vector<std::string> channels = ComparedChannels(units.front().trace);
  const std::vector<double>& t = units.front().trace.channel("t");
  // A window must hold samples: at least the longest sample interval.
  double interval = 0;
  for (std::size_t i = 1; i < t.size(); ++i) interval = std::max(interval, t[i] - t[i - 1]);
  RequireOption(options.window >= interval * (1 - 1e-9), "window",
                "must be at least the sample interval of the units (" + FormatNumber(interval, 4) +
                    " s), got " + FormatNumber(options.window, 4) + " s");

  // Which parameters to band: validated before any work.
  std::vector<std::string> names = options.parameters;
  if (names.empty()) {
    CheckBandsAgainstModel(profile, test, "");
    if (const auto& bands = profile.Test(test).bands) {
      for (const ParameterBand& p : bands->parameters) names.push_back(p.name);
    }
  }
  for (const std::string& name : names) {
    const std::size_t index =
        profile.model.ParameterIndex(name, "", "option parameters (" + name + ")");
    if (profile.model.ParameterSpec(index).integer) {
      throw InputError("", "option parameters (" + name + ")",
                       "is discrete (an integer such as a cogging order): it has no band");
    }
  }

  // The metrics of each unit exactly as the check computes them: the check without bands.
  Profile unbanded = profile;
  unbanded.tests.at(test).bands.reset();
  const std::shared_ptr<const Benchmark> bench =
      PrepareBenchmark(unbanded, test, t, "", options.deadline);
  std::vector<json> metrics(units.size());
  for (std::size_t u = 0; u < units.size(); ++u) {
    metrics[u] = CheckUnit(unbanded, units[u].trace, *bench, unit_sources[u]).metrics;
  }

  TeachInResult out;
  out.test = test;
  out.units = units.size();
  TestBands bands;
  const double k = options.k;

  // Envelope per channel and window.
  for (const std::string& c : channels) {
    std::vector<const std::vector<double>*> ys;
    for (const Measurement& m : units) ys.push_back(&m.trace.channel(c));
    bands.envelope.push_back(
        TeachEnvelope(c, t, ys, bench->response.channel(c), options, out.limits));
  }

  // rms, max, lag: one-sided (the check compares |value|).
  for (const char* kind : {"rms", "max", "lag"}) {
    const std::string kind_name = kind;
    for (const std::string& c : channels) {
      std::vector<double> v;
      for (const json& m : metrics) v.push_back(m.at(kind).at(c).get<double>());
      const double minimum = kind_name == "rms"   ? MinimumOf(options.min_rms, c)
                             : kind_name == "max" ? MinimumOf(options.min_max, c)
                                                  : options.min_lag;
      TaughtLimit item;
      item.item = "metrics." + kind_name + "." + c;
      item.unit = kind_name == "lag" ? "s" : UnitOf(c);
      double spread = 0;
      if (kind_name == "rms") {
        // rms^2 = noise^2 + excess^2: the sensor noise adds in quadrature to the unit's own
        // deviation, which compresses the rms of the near-nominal units onto the noise floor
        // and makes the spread of the rms values understate the spread of the units. So the
        // statistics are of excess_u = sqrt(rms_u^2 - noise_u^2) (EstimateNoise on the unit's
        // trace), and limit = sqrt(noise^2 + (mean + k sigma)^2), noise the largest of the units.
        std::vector<double> excess;
        double noise = 0;
        for (std::size_t u = 0; u < units.size(); ++u) {
          const double n = EstimateNoise(units[u].trace.channel(c));
          noise = std::max(noise, n);
          excess.push_back(std::sqrt(std::max(0.0, v[u] * v[u] - n * n)));
        }
        std::tie(item.mean, item.sigma) = MeanSigma(excess);
        item.noise = noise;
        spread = std::hypot(noise, item.mean + k * item.sigma);
      } else {
        std::tie(item.mean, item.sigma) = MeanSigma(v);
        spread = std::abs(item.mean) + k * item.sigma;
      }
      double floor = minimum;
      if (kind_name == "max") {
        // The largest |deviation| is an extreme value whose spread ten units estimate poorly;
        // at the least, the sensor noise alone must exceed the limit somewhere on a trace of n
        // samples with probability below kMaxNoiseExceedance: n * 2 (1 - Phi(z)) = p.
        double noise = 0;
        for (const Measurement& m : units)
          noise = std::max(noise, EstimateNoise(m.trace.channel(c)));
        floor = std::max(floor, noise * NoiseExtremeFactor(t.size()));
      }
      item.upper = std::max(spread, floor);
      item.minimum_governed = spread < floor;
      bands.limits[kind][c] = item.upper;
      out.limits.push_back(std::move(item));
    }
  }

  // theta_sw_final, T_tb_peak: two-sided around the mean.
  for (const char* name : {"theta_sw_final", "T_tb_peak"}) {
    if (!metrics.front().contains(name)) continue;
    const bool final_angle = std::string(name) == "theta_sw_final";
    std::vector<double> v;
    for (const json& m : metrics) v.push_back(m.at(name).get<double>());
    const auto [mean, sigma] = MeanSigma(v);
    const double minimum = final_angle ? options.min_final_half_width : options.min_peak_half_width;
    const double half = std::max(k * sigma, minimum);
    const std::array<double, 2> range = {mean - half, mean + half};
    (final_angle ? bands.theta_sw_final : bands.T_tb_peak) = range;
    out.limits.push_back({std::string("metrics.") + name, final_angle ? "rad" : "N*m", mean, sigma,
                          range[0], range[1], k * sigma < minimum, std::nullopt});
  }

  // Parameters: fitted on each unit alone, in parallel (each fit on one thread).
  if (!names.empty()) {
    const int threads = ThreadCount(options.threads);
    std::vector<ProfileFit> fits(units.size());
    std::atomic<bool> late{false};
    ParallelFor(static_cast<int>(units.size()), threads, [&](int u) {
      if (std::chrono::steady_clock::now() > options.deadline) {
        late = true;
        return;
      }
      fits[u] = FitProfile(profile, {units[u]}, names, 1);
    });
    if (late) {
      throw DeadlineExceeded("teach-in: the deadline came before every unit's parameter fit");
    }
    for (std::size_t j = 0; j < names.size(); ++j) {
      std::vector<double> v;
      for (std::size_t u = 0; u < units.size(); ++u) {
        const FitResult& f = fits[u].fit;
        if (f.status == FitStatus::kNumericalFailure) {
          throw InputError(
              unit_sources[u], "parameter " + names[j],
              "the fit on this unit failed (" + f.message + "); is it a known-good unit?");
        }
        const FittedParameter& p = f.fitted[j];
        if (!p.identifiable) {
          throw InputError(unit_sources[u], "parameter " + names[j],
                           "the unit's trace does not identify it (" + p.problem +
                               "), so teach-in cannot set its band; name other parameters");
        }
        if (f.status == FitStatus::kMaxEvaluations && j == 0) {
          out.warnings.push_back(unit_sources[u] + ": " + f.message);
        }
        v.push_back(p.value);
      }
      const std::size_t index = profile.model.ParameterIndex(names[j]);
      const ParamSpec& ps = profile.model.ParameterSpec(index);
      const double nominal = profile.model.nominal()[index];
      const auto [mean, sigma] = MeanSigma(v);
      const double minimum = options.min_parameter_relative_half_width * std::abs(nominal);
      const double half = std::max(k * sigma, minimum);
      double lo = mean - half, hi = mean + half;
      if (std::isfinite(ps.lower)) lo = std::max(lo, ps.lower);
      if (std::isfinite(ps.upper)) hi = std::min(hi, ps.upper);
      bands.parameters.push_back({names[j], lo, hi});
      out.limits.push_back({"parameters." + names[j], ps.unit, mean, sigma, lo, hi,
                            k * sigma < minimum, std::nullopt});
    }
  }

  // What is written must read back as valid bands (a guard on this code, not on the input);
  // the bands read back, in the order a profile holds them.
  out.bands = ParseBands(json(bands), "teach-in", "tests." + test + ".bands");
  Profile taught = profile;
  taught.tests.at(test).bands = out.bands;
  CheckBandsAgainstModel(taught, test, "teach-in");
  return out;
}

json TeachInToJson(const TeachInResult& r) {
  json limits = json::array();
  for (const TaughtLimit& l : r.limits) {
    json j = {{"item", l.item},   {"unit", l.unit},   {"mean", l.mean},
              {"sigma", l.sigma}, {"upper", l.upper}, {"minimum_governed", l.minimum_governed}};
    if (l.lower) j["lower"] = *l.lower;
    if (l.noise) j["noise"] = *l.noise;
    limits.push_back(std::move(j));
  }
  return {{"test", r.test},
          {"units", r.units},
          {"bands", r.bands},
          {"limits", limits},
          {"warnings", r.warnings}};
}

std::string TeachInText(const TeachInResult& r) {
  std::ostringstream s;
  s << "teach-in of test '" << r.test << "' from " << r.units << " known-good units\n\n";
  s << fmt::format("{:<34} {:>12} {:>12} {:>12} {:>12}  {:<8} {}\n", "band item", "mean", "sigma",
                   "lower", "upper", "unit", "");
  // fmt::bytes: padded by bytes, as printf's %-34s was (a plain string pads by display width).
  for (const TaughtLimit& l : r.limits) {
    s << fmt::format("{:<34} {:>12.5g} {:>12.4g} {:>12} {:>12.5g}  {:<8} {}\n", fmt::bytes(l.item),
                     l.mean, l.sigma, l.lower ? FormatNumber(*l.lower, 5) : "", l.upper,
                     fmt::bytes(l.unit), l.minimum_governed ? "(minimum width)" : "");
  }
  for (const std::string& w : r.warnings) s << "warning: " << w << "\n";
  return s.str();
}

}  // namespace epsqc
