#include "core/model/bands.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <utility>

#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc {
namespace {

using nlohmann::json;

// Throws InputError naming `field` for any key of object `j` not in `allowed`.
void RejectUnknownKeys(const json& j, std::initializer_list<const char*> allowed,
                       const std::string& source, const std::string& field) {
  for (const auto& item : j.items()) {
    const std::string& key = item.key();
    if (std::find_if(allowed.begin(), allowed.end(), [&](const char* a) { return key == a; }) !=
        allowed.end()) {
      continue;
    }
    std::string list;
    for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
    throw InputError(source, "field " + field + "." + key,
                     "unknown key '" + key + "' (allowed: " + list + ")");
  }
}

// [lo, hi] from a JSON pair, or InputError naming the field.
std::array<double, 2> Range(const json& j, const std::string& source, const std::string& field) {
  if (!j.is_array() || j.size() != 2 || !j[0].is_number() || !j[1].is_number() ||
      !std::isfinite(j[0].get<double>()) || !std::isfinite(j[1].get<double>()) ||
      !(j[0].get<double>() <= j[1].get<double>())) {
    throw InputError(source, "field " + field, "must be [lower, upper] with lower <= upper");
  }
  return {j[0].get<double>(), j[1].get<double>()};
}

double Number(const json& j, const std::string& source, const std::string& field) {
  if (!j.is_number() || !std::isfinite(j.get<double>()) || j.get<double>() < 0) {
    throw InputError(source, "field " + field, "must be a number >= 0");
  }
  return j.get<double>();
}

const json& ObjectAt(const json& parent, const char* key, const std::string& source,
                     const std::string& field) {
  static const json kEmpty = json::object();
  if (!parent.contains(key)) return kEmpty;
  const json& j = parent.at(key);
  if (!j.is_object()) throw InputError(source, "field " + field, "must be an object");
  return j;
}

EnvelopeBand ParseEnvelope(const std::string& channel, const json& band, const std::string& source,
                           const std::string& field) {
  if (!band.is_object()) {
    throw InputError(source, "field " + field,
                     "must be an object {\"abs\": ..., \"rel\": ..., \"windows\": [...]}");
  }
  RejectUnknownKeys(band, {"abs", "rel", "windows"}, source, field);
  EnvelopeBand e;
  e.channel = channel;
  e.abs = Number(band.value("abs", json(0.0)), source, field + ".abs");
  e.rel = Number(band.value("rel", json(0.0)), source, field + ".rel");
  if (!band.contains("windows")) return e;
  const json& windows = band.at("windows");
  if (!windows.is_array()) {
    throw InputError(source, "field " + field + ".windows",
                     "must be an array of {\"from\": s, \"to\": s, \"abs\": ..., \"rel\": ...}");
  }
  std::vector<std::pair<EnvelopeWindow, std::size_t>> parsed;  // with its index in the file
  for (std::size_t i = 0; i < windows.size(); ++i) {
    const std::string wf = field + ".windows[" + std::to_string(i) + "]";
    const json& w = windows[i];
    if (!w.is_object()) throw InputError(source, "field " + wf, "must be an object");
    RejectUnknownKeys(w, {"from", "to", "abs", "rel"}, source, wf);
    for (const char* key : {"from", "to"}) {
      if (!w.contains(key)) {
        throw InputError(source, "field " + wf + "." + key, "is required (a time in s)");
      }
    }
    EnvelopeWindow out;
    out.from = Number(w.at("from"), source, wf + ".from");
    out.to = Number(w.at("to"), source, wf + ".to");
    if (!(out.from < out.to)) {
      throw InputError(source, "field " + wf + ".to",
                       "must be greater than from (" + FormatNumber(out.from, 4) + " s), got " +
                           FormatNumber(out.to, 4) + " s");
    }
    // A key the window omits keeps the band's value.
    out.abs = Number(w.value("abs", json(e.abs)), source, wf + ".abs");
    out.rel = Number(w.value("rel", json(e.rel)), source, wf + ".rel");
    parsed.emplace_back(out, i);
  }
  std::sort(parsed.begin(), parsed.end(),
            [](const auto& a, const auto& b) { return a.first.from < b.first.from; });
  for (std::size_t i = 0; i + 1 < parsed.size(); ++i) {
    const auto& [a, ia] = parsed[i];
    const auto& [b, ib] = parsed[i + 1];
    if (b.from < a.to) {
      throw InputError(source, "field " + field + ".windows[" + std::to_string(ib) + "]",
                       "[" + FormatNumber(b.from, 4) + ", " + FormatNumber(b.to, 4) +
                           ") s overlaps windows[" + std::to_string(ia) + "] [" +
                           FormatNumber(a.from, 4) + ", " + FormatNumber(a.to, 4) + ") s");
    }
  }
  for (const auto& [w, i] : parsed) e.windows.push_back(w);
  return e;
}

}  // namespace

int EnvelopeBand::WindowAt(double t) const {
  // The last window starting at or before t, if it has not ended yet.
  const auto it = std::upper_bound(windows.begin(), windows.end(), t,
                                   [](double v, const EnvelopeWindow& w) { return v < w.from; });
  if (it == windows.begin()) return -1;
  const auto w = std::prev(it);
  return t < w->to ? static_cast<int>(w - windows.begin()) : -1;
}

TestBands ParseBands(const json& bands, const std::string& source, const std::string& where) {
  TestBands out;
  if (!bands.is_object()) throw InputError(source, "field " + where, "must be an object");
  RejectUnknownKeys(bands, {"envelope", "metrics", "parameters"}, source, where);

  const json& envelope = ObjectAt(bands, "envelope", source, where + ".envelope");
  for (const auto& [channel, band] : envelope.items()) {
    out.envelope.push_back(ParseEnvelope(channel, band, source, where + ".envelope." + channel));
  }

  const json& metrics = ObjectAt(bands, "metrics", source, where + ".metrics");
  RejectUnknownKeys(metrics, {"rms", "max", "lag", "theta_sw_final", "T_tb_peak"}, source,
                    where + ".metrics");
  for (const char* kind : {"rms", "max", "lag"}) {
    const std::string field = where + ".metrics." + kind;
    if (metrics.contains(kind) && !metrics.at(kind).is_object()) {
      throw InputError(source, "field " + field, "must be an object of channel limits");
    }
    const json& limits = ObjectAt(metrics, kind, source, field);
    for (const auto& [c, limit] : limits.items()) {
      out.limits[kind][c] = Number(limit, source, field + "." + c);
    }
  }
  if (metrics.contains("theta_sw_final")) {
    out.theta_sw_final =
        Range(metrics.at("theta_sw_final"), source, where + ".metrics.theta_sw_final");
  }
  if (metrics.contains("T_tb_peak")) {
    out.T_tb_peak = Range(metrics.at("T_tb_peak"), source, where + ".metrics.T_tb_peak");
  }

  const json& parameters = ObjectAt(bands, "parameters", source, where + ".parameters");
  for (const auto& [name, range] : parameters.items()) {
    const auto [lo, hi] = Range(range, source, where + ".parameters." + name);
    out.parameters.push_back({name, lo, hi});
  }
  return out;
}

void to_json(json& out, const TestBands& bands) {
  out = json::object();
  for (const EnvelopeBand& e : bands.envelope) {
    json band = {{"abs", e.abs}, {"rel", e.rel}};
    if (!e.windows.empty()) {
      band["windows"] = json::array();
      for (const EnvelopeWindow& w : e.windows) {
        band["windows"].push_back({{"from", w.from}, {"to", w.to}, {"abs", w.abs}, {"rel", w.rel}});
      }
    }
    out["envelope"][e.channel] = band;
  }
  for (const auto& [kind, limits] : bands.limits) {
    for (const auto& [c, limit] : limits) out["metrics"][kind][c] = limit;
  }
  if (bands.theta_sw_final) out["metrics"]["theta_sw_final"] = *bands.theta_sw_final;
  if (bands.T_tb_peak) out["metrics"]["T_tb_peak"] = *bands.T_tb_peak;
  for (const ParameterBand& p : bands.parameters) {
    out["parameters"][p.name] = {p.lower, p.upper};
  }
}

}  // namespace epsqc
