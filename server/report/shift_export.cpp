#include "server/report/shift_export.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <utility>

#include "core/common/utf8.hpp"
#include "core/model/bands.hpp"
#include "core/model/units.hpp"
#include "server/report/shift_report.hpp"
#include "server/time/iso_time.hpp"

namespace epsqc::report {
namespace {

using nlohmann::json;

// The order characteristics are listed in: by kind, then by name.
int ExportKindRank(const std::string& kind) {
  static const char* const kOrder[] = {"rms",       "max",      "lag", "theta_sw_final",
                                       "T_tb_peak", "parameter"};
  for (int i = 0; i < 6; ++i) {
    if (kind == kOrder[i]) return i;
  }
  return 6;
}

bool ExportCharacteristicBefore(const Characteristic& a, const Characteristic& b) {
  const int ra = ExportKindRank(a.kind), rb = ExportKindRank(b.kind);
  return ra != rb ? ra < rb : a.name < b.name;
}

// A name as an identifier: letters, digits and '_' ("lugre_worm.F_C" -> "lugre_worm_F_C").
std::string ExportIdentifier(std::string_view name) {
  std::string out;
  for (const char c : name) {
    const bool keep = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
    out += keep ? c : '_';
  }
  return out;
}

// A unit in a column name: "N*m" -> "Nm", "rad/s" -> "rad_per_s", "kg*m^2" -> "kgm2",
// "-" (dimensionless) -> "1".
std::string ExportUnitToken(std::string_view unit) {
  std::string out;
  for (const char c : unit) {
    if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9')) {
      out += c;
    } else if (c == '/') {
      out += "_per_";
    } else if (c == '*' || c == '^' || c == '.' || c == ' ') {
      // N*m, m^2: the factors run together
    } else {
      out += '_';
    }
  }
  return out.empty() ? "1" : out;
}

std::string ChannelUnit(const std::string& channel) {
  const ChannelInfo* info = FindChannel(channel);
  return info ? std::string(info->si_unit) : "";
}

// A characteristic with its unit (if the kind fixes it), CSV column and description.
Characteristic MakeCharacteristic(const std::string& kind, const std::string& name,
                                  const std::string& unit = "") {
  Characteristic c;
  c.kind = kind;
  c.name = name;
  if (kind == "rms" || kind == "max") {
    c.unit = ChannelUnit(name);
    c.description = kind == "rms" ? "rms deviation of " + name + " from its benchmark"
                                  : "largest |deviation| of " + name + " from its benchmark";
  } else if (kind == "lag") {
    c.unit = "s";
    c.description = "lag of " + name + " behind its benchmark";
  } else if (kind == "theta_sw_final") {
    c.unit = "rad";
    c.description = "steering wheel angle at the end (mean of the last 0.2 s)";
  } else if (kind == "T_tb_peak") {
    c.unit = "N*m";
    c.description = "peak |T_tb| (torsion bar torque)";
  } else {
    c.unit = unit;
    c.description = "parameter " + name + " identified on the unit's trace";
  }
  const std::string token = ExportUnitToken(c.unit);
  if (kind == "parameter") {
    c.column = "param_" + ExportIdentifier(name) + "_" + token;
  } else if (name.empty()) {
    c.column = kind + "_" + token;
  } else {
    c.column = kind + "_" + ExportIdentifier(name) + "_" + token;
  }
  return c;
}

std::optional<double> FiniteNumber(const json& j) {
  if (!j.is_number()) return std::nullopt;
  const double v = j.get<double>();
  return std::isfinite(v) ? std::optional(v) : std::nullopt;
}

// The stored metric object of `kind` ("rms", "parameters"), or null.
const json* MetricObject(const json& metrics, const char* kind) {
  if (!metrics.is_object()) return nullptr;
  const auto it = metrics.find(kind);
  return it != metrics.end() && it->is_object() ? &*it : nullptr;
}

// A string member of a stored JSON object, or "" (stored JSON is trusted for nothing).
std::string ExportStringField(const json& j, const char* key) {
  if (!j.is_object()) return "";
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

// ---------------------------------------------------------------------------------------------
// Text

// The first character of a cell a spreadsheet reads as the start of a formula (OWASP: = + - @
// tab CR; ASVS also NUL; LF for good measure) or its full-width form.
bool StartsFormula(char32_t cp) {
  switch (cp) {
    case U'=':
    case U'+':
    case U'-':
    case U'@':
    case U'\t':
    case U'\r':
    case U'\n':
    case U'\0':
    case U'\uFF1D':  // ＝
    case U'\uFF0B':  // ＋
    case U'\uFF0D':  // －
    case U'\uFF20':  // ＠
      return true;
    default:
      return false;
  }
}

std::string CsvNumber(double v) { return std::isfinite(v) ? fmt::format("{}", v) : ""; }

// ---------------------------------------------------------------------------------------------
// DFQ

// Characteristic codes (K2001, 20 characters) that stay unique when long names are cut: a cut
// one ends in "~" and its number.
std::vector<std::string> DfqCodes(const std::vector<Characteristic>& cs) {
  constexpr std::size_t kCodeChars = 20;
  std::vector<std::string> codes;
  std::set<std::string> used;
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const Characteristic& c = cs[i];
    std::string code = c.kind == "parameter" ? c.name
                       : c.name.empty()      ? c.kind
                                             : c.kind + "_" + c.name;
    code = DfqText(code, 1000);
    if (code.size() > kCodeChars || used.contains(code)) {
      const std::string suffix = "~" + std::to_string(i + 1);
      code = code.substr(0, kCodeChars - suffix.size()) + suffix;
    }
    used.insert(code);
    codes.push_back(code);
  }
  return codes;
}

// A measured value as written into K0001 with `decimals` (K2022); an exponent if it would
// not fit the field's 22 characters.
std::string DfqValue(double v, int decimals) {
  std::string s = fmt::format("{:.{}f}", v, decimals);
  if (s.size() > 22) s = fmt::format("{:.6E}", v);
  return s;
}

// "14.12.2026/07:12:00": `t` on the wall clock of `zone`, AQDEF's date/time (K0004).
std::string DfqDateTime(const times::TimeZone& zone, db::Time t) {
  const std::string iso = times::FormatIsoLocal(zone, t);  // 2026-12-14T07:12:00[.5]+01:00
  return iso.substr(8, 2) + "." + iso.substr(5, 2) + "." + iso.substr(0, 4) + "/" +
         iso.substr(11, 8);
}

void DfqLine(std::string& out, std::string_view key, std::size_t index, std::string_view value) {
  out += key;
  out += '/';
  out += std::to_string(index);
  out += ' ';
  out += value;
  out += "\r\n";
}

// The top probable cause as the shift report's Pareto names it ("rack_coulomb",
// "sensor_delay@T_tb", "lugre_worm.F_C"), or "".
std::string TopCauseLabel(const db::ResultRow& row) {
  if (!row.probable_causes.is_array() || row.probable_causes.empty()) return "";
  const json& c = row.probable_causes.front();
  const std::string kind = ExportStringField(c, "kind");
  const std::string label = ExportStringField(c, kind == "parameter" ? "parameter" : "effect");
  if (label.empty()) return "";
  const std::string channel = ExportStringField(c, "channel");
  return label + (channel.empty() ? "" : "@" + channel);
}

// "envelope T_tb; metric rms.T_tb": the distinct bands a result violated, in its order.
std::string ViolatedBands(const db::ResultRow& row) {
  std::string out;
  std::set<std::string> seen;
  if (!row.violations.is_array()) return out;
  for (const json& v : row.violations) {
    std::string band = ExportStringField(v, "kind") + " " + ExportStringField(v, "name");
    if (band == " ") band = "unspecified";
    if (!seen.insert(band).second) continue;
    out += (out.empty() ? "" : "; ") + band;
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Characteristics

std::string Characteristic::Key() const {
  if (kind == "parameter") return name;
  return name.empty() ? kind : kind + "." + name;
}

std::optional<double> CharacteristicValue(const db::ResultRow& row, const Characteristic& c) {
  const json& m = row.metrics;
  if (c.kind == "theta_sw_final" || c.kind == "T_tb_peak") {
    if (!m.is_object()) return std::nullopt;
    const auto it = m.find(c.kind);
    return it != m.end() ? FiniteNumber(*it) : std::nullopt;
  }
  const json* group = MetricObject(m, c.kind == "parameter" ? "parameters" : c.kind.c_str());
  if (!group) return std::nullopt;
  const auto it = group->find(c.name);
  if (it == group->end()) return std::nullopt;
  if (c.kind != "parameter") return FiniteNumber(*it);
  if (!it->is_object()) return std::nullopt;
  const auto value = it->find("value");
  return value != it->end() ? FiniteNumber(*value) : std::nullopt;
}

std::vector<Characteristic> CharacteristicsOf(const std::vector<const db::ResultRow*>& rows) {
  // (rank, name) -> characteristic; a parameter's unit from the first row that names one.
  std::map<std::pair<int, std::string>, Characteristic> found;
  const auto add = [&](const std::string& kind, const std::string& name, const std::string& unit) {
    const auto key = std::make_pair(ExportKindRank(kind), name);
    auto it = found.find(key);
    if (it == found.end()) {
      found.emplace(key, MakeCharacteristic(kind, name, unit));
    } else if (kind == "parameter" && it->second.unit.empty() && !unit.empty()) {
      it->second = MakeCharacteristic(kind, name, unit);
    }
  };
  for (const db::ResultRow* row : rows) {
    const json& m = row->metrics;
    if (!m.is_object()) continue;
    for (const char* kind : {"rms", "max", "lag"}) {
      if (const json* group = MetricObject(m, kind)) {
        for (const auto& [channel, value] : group->items()) {
          if (value.is_number()) add(kind, channel, "");
        }
      }
    }
    for (const char* kind : {"theta_sw_final", "T_tb_peak"}) {
      if (m.contains(kind) && m.at(kind).is_number()) add(kind, "", "");
    }
    if (const json* params = MetricObject(m, "parameters")) {
      for (const auto& [address, p] : params->items()) {
        if (p.is_object()) add("parameter", address, ExportStringField(p, "unit"));
      }
    }
  }
  std::vector<Characteristic> out;
  for (auto& [key, c] : found) out.push_back(std::move(c));
  return out;
}

void ApplyBands(std::vector<Characteristic>& cs, const json& test_bands,
                const std::vector<const db::ResultRow*>& rows) {
  if (test_bands.is_null()) return;
  const TestBands bands = ParseBands(test_bands, "profile version", "bands");
  const auto find = [&](const std::string& kind, const std::string& name) -> Characteristic& {
    for (Characteristic& c : cs) {
      if (c.kind == kind && c.name == name) return c;
    }
    cs.push_back(MakeCharacteristic(kind, name));
    return cs.back();
  };
  for (const auto& [kind, limits] : bands.limits) {
    for (const auto& [channel, limit] : limits) {
      Characteristic& c = find(kind, channel);
      c.upper = limit;
      // rms and max are >= 0 (one-sided); the limit on |lag| holds both ways.
      if (kind == "lag") c.lower = -limit;
    }
  }
  if (bands.theta_sw_final) {
    Characteristic& c = find("theta_sw_final", "");
    c.lower = (*bands.theta_sw_final)[0];
    c.upper = (*bands.theta_sw_final)[1];
  }
  if (bands.T_tb_peak) {
    Characteristic& c = find("T_tb_peak", "");
    c.lower = (*bands.T_tb_peak)[0];
    c.upper = (*bands.T_tb_peak)[1];
  }
  for (const ParameterBand& p : bands.parameters) {
    Characteristic& c = find("parameter", p.name);
    c.lower = p.lower;
    c.upper = p.upper;
  }
  // A parameter's nominal (and a unit the rows did not give yet) from the stored metrics.
  for (Characteristic& c : cs) {
    if (c.kind != "parameter") continue;
    for (const db::ResultRow* row : rows) {
      const json* params = MetricObject(row->metrics, "parameters");
      if (!params || !params->contains(c.name) || !params->at(c.name).is_object()) continue;
      const json& p = params->at(c.name);
      if (c.unit.empty() && !ExportStringField(p, "unit").empty()) {
        Characteristic with_unit =
            MakeCharacteristic("parameter", c.name, ExportStringField(p, "unit"));
        with_unit.lower = c.lower;
        with_unit.upper = c.upper;
        c = std::move(with_unit);
      }
      if (!c.nominal && p.contains("nominal")) c.nominal = FiniteNumber(p.at("nominal"));
      if (c.nominal && !c.unit.empty()) break;
    }
  }
  std::stable_sort(cs.begin(), cs.end(), ExportCharacteristicBefore);
}

std::vector<int> AttemptNumbers(const std::vector<const db::ResultRow*>& rows) {
  std::map<std::pair<std::string, std::string>, int> seen;
  std::vector<int> out;
  out.reserve(rows.size());
  for (const db::ResultRow* row : rows) {
    const int ordinal = ++seen[{row->serial, row->test}];
    out.push_back(row->attempt.value_or(ordinal));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// CSV

std::string CsvTextCell(std::string_view text) {
  std::string clean;
  clean.reserve(text.size() + 2);
  const std::vector<char32_t> cps = DecodeUtf8(text);
  for (const char32_t cp : cps) {
    const bool control = (cp < 0x20 && cp != U'\t' && cp != U'\r' && cp != U'\n') || cp == 0x7F;
    AppendUtf8(clean, control ? U'?' : cp);
  }
  bool formula = false;
  for (const char32_t cp : cps) {
    if (cp == U' ') continue;
    formula = StartsFormula(cp);
    break;
  }
  if (formula) clean.insert(clean.begin(), '\'');
  const bool quote = formula || clean.find_first_of(",\"\r\n") != std::string::npos;
  if (!quote) return clean;
  std::string out = "\"";
  for (const char c : clean) {
    out += c;
    if (c == '"') out += '"';
  }
  out += '"';
  return out;
}

std::string ShiftCsv(const std::vector<const db::ResultRow*>& rows, const ExportVersions& versions,
                     const std::vector<ShiftUnit>& units) {
  std::map<std::string, const ShiftUnit*> unit_of;
  for (const ShiftUnit& u : units) unit_of.emplace(u.serial, &u);
  const std::vector<Characteristic> cs = CharacteristicsOf(rows);
  const std::vector<int> attempts = AttemptNumbers(rows);
  std::string out =
      "measurement_id,serial,station,line,test,profile,profile_version,measured_at,attempt,"
      "verdict,unit_verdict,unit_deciding_test,unit_probable_cause";
  std::set<std::string> columns;
  for (const Characteristic& c : cs) {
    std::string column = c.column;
    for (int k = 2; columns.contains(column); ++k) column = c.column + "_" + std::to_string(k);
    columns.insert(column);
    out += "," + column;
  }
  out += ",violations,violated_bands,probable_cause,message\r\n";
  // Appends a cell after a comma (appending, not "," + cell: GCC 12 warns on the temporary).
  const auto cell = [&out](std::string_view text) {
    out += ',';
    out += text;
  };
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const db::ResultRow& row = *rows[i];
    const auto v = versions.find(row.profile_version_id);
    out += std::to_string(row.measurement_id);
    for (const std::string* text : {&row.serial, &row.station, &row.line, &row.test}) {
      cell(CsvTextCell(*text));
    }
    cell(v != versions.end() ? CsvTextCell(v->second.profile) : "");
    cell(v != versions.end() ? std::to_string(v->second.version) : "");
    cell(ReportUtcText(row.measured_at));
    cell(std::to_string(attempts[i]));
    cell(db::VerdictName(row.verdict));
    // The unit's verdict over its plan at the shift's end, beside each of its results.
    const auto unit = unit_of.find(row.serial);
    if (unit != unit_of.end()) {
      cell(UnitVerdictName(unit->second->judgement.verdict));
      cell(CsvTextCell(unit->second->judgement.deciding_test.value_or("")));
      cell(CsvTextCell(unit->second->top_cause));
    } else {
      cell("");
      cell("");
      cell("");
    }
    for (const Characteristic& c : cs) {
      const std::optional<double> value = CharacteristicValue(row, c);
      cell(value ? CsvNumber(*value) : "");
    }
    cell(std::to_string(row.violations.is_array() ? row.violations.size() : 0));
    cell(CsvTextCell(ViolatedBands(row)));
    cell(CsvTextCell(TopCauseLabel(row)));
    cell(CsvTextCell(row.message));
    out += "\r\n";
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// DFQ

std::vector<DfqPart> DfqParts(const std::vector<const db::ResultRow*>& rows,
                              const ExportVersions& versions) {
  std::map<std::pair<std::int64_t, std::string>, std::int64_t> counts;
  for (const db::ResultRow* row : rows) {
    if (row->verdict == db::Verdict::kInvalid) continue;
    ++counts[{row->profile_version_id, row->test}];
  }
  std::vector<DfqPart> parts;
  for (const auto& [key, n] : counts) {
    DfqPart p;
    p.version_id = key.first;
    p.test = key.second;
    p.results = n;
    if (const auto v = versions.find(key.first); v != versions.end()) {
      p.profile = v->second.profile;
      p.version = v->second.version;
    }
    parts.push_back(std::move(p));
  }
  std::sort(parts.begin(), parts.end(), [](const DfqPart& a, const DfqPart& b) {
    return std::tie(a.profile, a.version, a.test, a.version_id) <
           std::tie(b.profile, b.version, b.test, b.version_id);
  });
  return parts;
}

std::string DfqText(std::string_view text, std::size_t max_chars) {
  std::string out;
  for (const char32_t cp : DecodeUtf8(text)) {
    out += cp >= 0x20 && cp < 0x7F ? static_cast<char>(cp) : '?';
  }
  const auto first = out.find_first_not_of(' ');
  if (first == std::string::npos) return "";
  out = out.substr(first, max_chars);
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

int DfqDecimals(const Characteristic& c, const std::vector<double>& values) {
  double scale = 0;
  if (c.lower) scale = std::max(scale, std::abs(*c.lower));
  if (c.upper) scale = std::max(scale, std::abs(*c.upper));
  if (!(scale > 0)) {
    for (const double v : values) scale = std::max(scale, std::abs(v));
  }
  if (!(scale > 0) || !std::isfinite(scale)) return 6;
  // Six significant digits at that magnitude: 0.0075 -> 8 (0.00750000), 0.33 -> 6, 1.6 -> 5.
  const int decimals = 5 - static_cast<int>(std::floor(std::log10(scale)));
  return std::clamp(decimals, 0, 15);
}

std::string FixedShortest(double v) {
  if (!std::isfinite(v)) return "";
  const double magnitude = std::abs(v);
  if (magnitude >= 1e15 || (magnitude != 0 && magnitude < 1e-12)) return fmt::format("{}", v);
  for (int d = 0; d <= 17; ++d) {
    const std::string s = fmt::format("{:.{}f}", v, d);
    double back = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), back);
    if (ec == std::errc() && back == v) return s;
  }
  return fmt::format("{:.17f}", v);
}

std::string ShiftDfq(const std::vector<const db::ResultRow*>& rows, const DfqPart& part,
                     const ExportVersion& version, const DfqContext& ctx) {
  std::vector<const db::ResultRow*> sel;
  for (const db::ResultRow* row : rows) {
    if (row->verdict == db::Verdict::kInvalid) continue;
    if (row->profile_version_id != part.version_id || row->test != part.test) continue;
    sel.push_back(row);
  }
  std::vector<Characteristic> cs = CharacteristicsOf(sel);
  if (version.bands.is_object() && version.bands.contains(part.test)) {
    ApplyBands(cs, version.bands.at(part.test), sel);
  }
  const std::vector<std::string> codes = DfqCodes(cs);
  const std::vector<int> attempts = AttemptNumbers(sel);

  // The values by characteristic, for their decimals.
  std::vector<std::vector<std::optional<double>>> values(cs.size());
  std::vector<int> decimals(cs.size());
  for (std::size_t i = 0; i < cs.size(); ++i) {
    std::vector<double> present;
    for (const db::ResultRow* row : sel) {
      values[i].push_back(CharacteristicValue(*row, cs[i]));
      if (values[i].back()) present.push_back(*values[i].back());
    }
    decimals[i] = DfqDecimals(cs[i], present);
  }

  std::string out = "K0100 " + std::to_string(cs.size()) + "\r\n";
  DfqLine(out, "K1001", 1, DfqText(part.profile, 30));
  DfqLine(out, "K1002", 1, DfqText(part.profile + ", test " + part.test, 80));
  const ShiftWindow& w = ctx.window;
  DfqLine(
      out, "K1900", 1,
      DfqText(fmt::format("epsqc shift export: {} shift {} ({}-{} {}), {}, profile {} "
                          "version {}, test {}; {} results, invalid ones omitted; K0004 "
                          "is {} time",
                          w.date, w.shift.name, ClockText(w.shift.start_minute),
                          ClockText(w.shift.end_minute), ctx.time_zone.name(),
                          ctx.line ? "line " + *ctx.line : std::string("all lines"), part.profile,
                          part.version, part.test, sel.size(), ctx.time_zone.name()),
              255));
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const Characteristic& c = cs[i];
    const std::size_t k = i + 1;
    DfqLine(out, "K2001", k, codes[i]);
    DfqLine(out, "K2002", k, DfqText(c.description, 80));
    DfqLine(out, "K2022", k, std::to_string(decimals[i]));
    if (c.nominal) DfqLine(out, "K2101", k, FixedShortest(*c.nominal));
    if (c.lower) DfqLine(out, "K2110", k, FixedShortest(*c.lower));
    if (c.upper) DfqLine(out, "K2111", k, FixedShortest(*c.upper));
    DfqLine(out, "K2142", k, DfqText(c.unit, 20));
  }

  for (std::size_t r = 0; r < sel.size(); ++r) {
    const db::ResultRow& row = *sel[r];
    const std::string when = DfqDateTime(ctx.time_zone, row.measured_at);
    for (std::size_t i = 0; i < cs.size(); ++i) {
      if (i > 0) out += '\x0F';
      const std::optional<double>& v = values[i][r];
      // Value, attribute (0: a valid value, 255: an empty field), date/time.
      out += v ? DfqValue(*v, decimals[i]) : "";
      out += '\x14';
      out += v ? "0" : "255";
      out += '\x14';
      out += when;
    }
    out += "\r\n";
    const std::string note = DfqText(
        fmt::format("station {}, line {}, attempt {}, measurement {}, {}", row.station, row.line,
                    attempts[r], row.measurement_id, db::VerdictName(row.verdict)),
        255);
    const std::string serial = DfqText(row.serial, 40);
    for (std::size_t i = 0; i < cs.size(); ++i) {
      DfqLine(out, "K0009", i + 1, note);
      DfqLine(out, "K0014", i + 1, serial);
    }
  }
  return out;
}

std::vector<std::int64_t> DfqUnitBlocks(const std::vector<ShiftUnit>& units) {
  std::set<std::int64_t> ids;
  for (const ShiftUnit& u : units) ids.insert(UnitVersionId(u));
  return std::vector<std::int64_t>(ids.begin(), ids.end());
}

std::int64_t UnitVersionId(const ShiftUnit& u) {
  const db::ResultRow* newest = nullptr;
  for (const db::ResultRow* row : u.all) {
    if (!newest || row->measurement_id > newest->measurement_id) newest = row;
  }
  return newest ? newest->profile_version_id : 0;
}

std::string ShiftUnitsDfq(const std::vector<ShiftUnit>& units, const ExportVersions& versions,
                          const std::vector<std::int64_t>& blocks, const DfqContext& ctx) {
  std::string out;
  const ShiftWindow& w = ctx.window;
  for (const std::int64_t version_id : blocks) {
    // The block's units: those whose plan is this version's.
    std::vector<const ShiftUnit*> block;
    for (const ShiftUnit& u : units) {
      if (UnitVersionId(u) == version_id) block.push_back(&u);
    }
    if (block.empty()) continue;
    const auto v = versions.find(version_id);
    const ExportVersion version = v != versions.end() ? v->second : ExportVersion{};
    const std::vector<std::string>& plan = block.front()->plan;
    // Per test of the plan: the last result of each unit (pass or fail: an invalid result
    // measured nothing of the unit), and the test's characteristics with their limits.
    struct TestColumns {
      std::string test;
      std::vector<const db::ResultRow*> last;  ///< by unit of the block; nullptr: none
      std::vector<Characteristic> cs;
    };
    std::vector<TestColumns> columns;
    for (const std::string& test : plan) {
      TestColumns tc{test, {}, {}};
      std::vector<const db::ResultRow*> present;
      for (const ShiftUnit* u : block) {
        const UnitTestState* st = u->judgement.Test(test);
        const db::ResultRow* row = st && st->last_index
                                       ? u->all[static_cast<std::size_t>(*st->last_index)]
                                       : nullptr;
        if (row && row->verdict == db::Verdict::kInvalid) row = nullptr;
        tc.last.push_back(row);
        if (row) present.push_back(row);
      }
      tc.cs = CharacteristicsOf(present);
      if (version.bands.is_object() && version.bands.contains(test)) {
        ApplyBands(tc.cs, version.bands.at(test), present);
      }
      columns.push_back(std::move(tc));
    }
    // Every characteristic of the block, named by test ("pulse.rms_T_tb").
    std::vector<Characteristic> cs;
    std::vector<std::pair<std::size_t, std::size_t>> source;  // (test, characteristic)
    for (std::size_t t = 0; t < columns.size(); ++t) {
      for (std::size_t i = 0; i < columns[t].cs.size(); ++i) {
        Characteristic c = columns[t].cs[i];
        c.description = columns[t].test + ": " + c.description;
        cs.push_back(std::move(c));
        source.emplace_back(t, i);
      }
    }
    std::vector<std::string> codes;
    {
      std::vector<Characteristic> named = cs;
      // "pulse.rms_T_tb", "pulse.theta_sw_final", "pulse.lugre_worm.F_C".
      for (std::size_t k = 0; k < named.size(); ++k) {
        const std::string& test = columns[source[k].first].test;
        if (named[k].kind == "parameter") {
          named[k].name = test + "." + named[k].name;
        } else {
          named[k].kind = test + "." + named[k].kind;
        }
      }
      codes = DfqCodes(named);
    }
    // The values by characteristic, for their decimals.
    std::vector<std::vector<std::optional<double>>> values(cs.size());
    std::vector<int> decimals(cs.size());
    for (std::size_t k = 0; k < cs.size(); ++k) {
      const auto& [t, i] = source[k];
      std::vector<double> present;
      for (const db::ResultRow* row : columns[t].last) {
        values[k].push_back(row ? CharacteristicValue(*row, columns[t].cs[i]) : std::nullopt);
        if (values[k].back()) present.push_back(*values[k].back());
      }
      decimals[k] = DfqDecimals(cs[k], present);
    }

    std::string plan_text;
    for (const std::string& t : plan) plan_text += (plan_text.empty() ? "" : ", ") + t;
    out += "K0100 " + std::to_string(cs.size()) + "\r\n";
    DfqLine(out, "K1001", 1, DfqText(version.profile, 30));
    DfqLine(out, "K1002", 1,
            DfqText(version.profile + " version " + std::to_string(version.version) +
                        ", test plan " + plan_text,
                    80));
    DfqLine(out, "K1900", 1,
            DfqText(fmt::format("epsqc shift export: {} shift {} ({}-{} {}), {}, profile {} "
                                "version {}; one value line per unit, each test's last result "
                                "(invalid ones empty); {} units; K0004 is {} time",
                                w.date, w.shift.name, ClockText(w.shift.start_minute),
                                ClockText(w.shift.end_minute), ctx.time_zone.name(),
                                ctx.line ? "line " + *ctx.line : std::string("all lines"),
                                version.profile, version.version, block.size(),
                                ctx.time_zone.name()),
                    255));
    for (std::size_t k = 0; k < cs.size(); ++k) {
      const Characteristic& c = cs[k];
      DfqLine(out, "K2001", k + 1, codes[k]);
      DfqLine(out, "K2002", k + 1, DfqText(c.description, 80));
      DfqLine(out, "K2022", k + 1, std::to_string(decimals[k]));
      if (c.nominal) DfqLine(out, "K2101", k + 1, FixedShortest(*c.nominal));
      if (c.lower) DfqLine(out, "K2110", k + 1, FixedShortest(*c.lower));
      if (c.upper) DfqLine(out, "K2111", k + 1, FixedShortest(*c.upper));
      DfqLine(out, "K2142", k + 1, DfqText(c.unit, 20));
    }
    for (std::size_t r = 0; r < block.size(); ++r) {
      const ShiftUnit& u = *block[r];
      for (std::size_t k = 0; k < cs.size(); ++k) {
        if (k > 0) out += '\x0F';
        const std::optional<double>& value = values[k][r];
        const db::ResultRow* row = columns[source[k].first].last[r];
        // Value, attribute (0: a valid value, 255: an empty field), date/time of its result.
        out += value ? DfqValue(*value, decimals[k]) : "";
        out += '\x14';
        out += value ? "0" : "255";
        out += '\x14';
        out += DfqDateTime(ctx.time_zone, row ? row->measured_at : u.in_shift.back()->measured_at);
      }
      out += "\r\n";
      const db::ResultRow& last = *u.in_shift.back();
      const std::string note = DfqText(
          fmt::format("unit {}{}{}, station {}, line {}, results {}",
                      UnitVerdictName(u.judgement.verdict),
                      u.judgement.deciding_test ? " (" + *u.judgement.deciding_test + ")" : "",
                      u.top_cause.empty() ? "" : ", probable cause " + u.top_cause, last.station,
                      last.line, u.in_shift.size()),
          255);
      const std::string serial = DfqText(u.serial, 40);
      for (std::size_t k = 0; k < cs.size(); ++k) {
        DfqLine(out, "K0009", k + 1, note);
        DfqLine(out, "K0014", k + 1, serial);
      }
    }
  }
  return out;
}

std::string ExportFileName(const ShiftWindow& window, const std::optional<std::string>& line,
                           const std::vector<std::string>& parts, const std::string& extension) {
  const auto safe = [](std::string_view text) {
    std::string out;
    for (const char c : text.substr(0, 64)) {
      const bool keep = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                        (c >= '0' && c <= '9') || c == '.' || c == '-' || c == '_';
      out += keep ? c : '_';
    }
    return out;
  };
  std::string name = "epsqc-shift-" + safe(window.date) + "-" + safe(window.shift.name);
  if (line) name += "-" + safe(*line);
  for (const std::string& p : parts) name += "-" + safe(p);
  return name + "." + extension;
}

}  // namespace epsqc::report
