#pragma once
/// A shift's results as files for other programs (docs/exports.md): a CSV for spreadsheets and
/// scripts, and a Q-DAS AQDEF file (DFQ) with the characteristic values per unit, the format
/// plant CAQ systems import. Pure functions from the rows of Store::ListResults and what the
/// profile versions say, no HTTP: the daemon's routes (GET /api/v1/reports/shift.csv, .dfq)
/// resolve the shift, bound and load the rows and hand them here.
///
/// The characteristics of a result are the scalar metrics core/eol/check.cpp stores with it,
/// all SI: per compared channel CH `rms.CH` and `max.CH` (of meas - bench, CH's unit) and
/// `lag.CH` [s]; `theta_sw_final` [rad]; `T_tb_peak` [N*m]; and every identified parameter
/// `parameters.ADDR` [its unit]. Their limits are the bands of the result's profile version and
/// test (core/model/bands.hpp): rms and max have an upper limit (they are >= 0), lag the limit
/// on |lag| (so [-limit, +limit]), the final angle, the peak torque and the parameters a range.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "db/store.hpp"
#include "server/report/shift_calendar.hpp"
#include "server/report/shift_report.hpp"

namespace epsqc::report {

/// At most this many results are exported in one file: beyond it the route refuses (422
/// `too_many_results`, counted before any row is loaded) rather than cut the file short. A
/// shift of a busy line has a few thousand results; the bound keeps the rows held in memory
/// while the file is written (a pulse's metrics parse to about 3.7 KB) to about 250 MB.
inline constexpr std::int64_t kMaxExportResults = 50000;

/// What an export needs of a profile version.
struct ExportVersion {
  std::string profile;  ///< the profile's name
  int version = 0;      ///< the version's number within the profile
  /// The bands by test, as db::ProfileVersion::bands (`{"pulse": {...}}`).
  nlohmann::json bands = nlohmann::json::object();
};
/// By profile version id (db::ResultRow::profile_version_id).
using ExportVersions = std::map<std::int64_t, ExportVersion>;

/// One characteristic: a scalar metric of a result.
struct Characteristic {
  /// "rms", "max", "lag" (of a channel), "theta_sw_final", "T_tb_peak", "parameter".
  std::string kind;
  std::string name;         ///< the channel or parameter address; empty for the two metrics
  std::string unit;         ///< SI, as epsqc writes it ("N*m", "rad", "s", "kg*m^2", "-")
  std::string column;       ///< its CSV column: "rms_T_tb_Nm", "param_lugre_worm_F_C_Nm"
  std::string description;  ///< a sentence fragment: "rms deviation of T_tb from its benchmark"
  std::optional<double> lower, upper;  ///< its limits from the bands [unit]
  std::optional<double> nominal;       ///< a parameter's nominal (the profile's value) [unit]

  /// "rms.T_tb", "theta_sw_final", "lugre_worm.F_C": the name check.cpp's violations use.
  std::string Key() const;
};

/// Its value in `row`'s metrics [unit], if the row has a finite one.
std::optional<double> CharacteristicValue(const db::ResultRow& row, const Characteristic& c);

/// The characteristics any of `rows` has, in a fixed order: rms, max and lag by channel, then
/// theta_sw_final and T_tb_peak, then the parameters by address. No limits.
std::vector<Characteristic> CharacteristicsOf(const std::vector<const db::ResultRow*>& rows);

/// Sets the limits of `characteristics` from the bands of one test (`tests.T.bands` of a
/// profile document), adding any characteristic the bands limit that the list lacks (a band on
/// a parameter no row identified); a parameter's nominal comes from the rows' metrics. Throws
/// InputError as ParseBands for malformed bands.
void ApplyBands(std::vector<Characteristic>& characteristics, const nlohmann::json& test_bands,
                const std::vector<const db::ResultRow*>& rows);

/// Each row's attempt number: the one the station was answered (db::ResultRow::attempt), or,
/// for a result stored without one, its ordinal among the rows of the same serial and test.
std::vector<int> AttemptNumbers(const std::vector<const db::ResultRow*>& rows);

// ---------------------------------------------------------------------------------------------
// CSV

/// One text cell of RFC 4180: quoted (and its quotes doubled) if it has a comma, a quote, CR or
/// LF; a cell that a spreadsheet would take for a formula (its first character, after any
/// spaces, is = + - @, a tab, CR, LF or NUL, or their full-width forms ＝ ＋ － ＠) is
/// prefixed with an apostrophe, as OWASP's CSV-injection advice has it. Invalid UTF-8 becomes
/// U+FFFD and other control characters (except tab, CR, LF) '?'. Only for text from outside:
/// numbers are written as numbers.
std::string CsvTextCell(std::string_view text);

/// The shift's results as CSV (docs/exports.md): a header, then one row per result (every
/// attempt) in measurement order, with its unit's verdict over the plan at the shift's end
/// (`units`, UnitsInShift) beside it; CRLF line ends, UTF-8 without a BOM. The characteristic
/// columns are those any row has (CharacteristicsOf); a row without a value leaves the cell
/// empty.
std::string ShiftCsv(const std::vector<const db::ResultRow*>& rows, const ExportVersions& versions,
                     const std::vector<ShiftUnit>& units = {});

// ---------------------------------------------------------------------------------------------
// Q-DAS AQDEF (DFQ)

/// One part of a DFQ: a profile version and test of the shift's results. A DFQ has one, since
/// the characteristics and their limits differ per test and version.
struct DfqPart {
  std::int64_t version_id = 0;
  std::string profile;
  int version = 0;
  std::string test;
  std::int64_t results = 0;  ///< the rows that go into it (pass and fail)
};
/// The parts `rows` hold, by profile, version and test. Invalid results (the station did not
/// apply the test's excitation: no measurement of the unit) are left out of a DFQ and so count
/// for no part.
std::vector<DfqPart> DfqParts(const std::vector<const db::ResultRow*>& rows,
                              const ExportVersions& versions);

/// A text for a DFQ field: printable ASCII only (a UTF-8 character outside it, a control
/// character, CR, LF and the separators 0x0F and 0x14 become '?'), at most `max_chars`
/// characters (the field's AQDEF length), no leading or trailing spaces.
std::string DfqText(std::string_view text, std::size_t max_chars);

/// What a DFQ says about where its values come from.
struct DfqContext {
  ShiftWindow window;
  std::optional<std::string> line;
  times::TimeZone time_zone = times::TimeZone::Utc();  ///< K0004 is the plant's wall clock
};

/// The results of `part` among `rows` as a DFQ (docs/exports.md): K0100, the part (K1001,
/// K1002, K1900), per characteristic K2001, K2002, K2022, K2101, K2110, K2111, K2142, then one
/// value line per result (the characteristics' portions separated by 0x0F, within a portion
/// value, attribute and date/time separated by 0x14) followed by its K0014 (serial) and K0009
/// (station, line, attempt, measurement id, verdict) per characteristic. CRLF line ends,
/// ASCII. `version` is the part's. Throws InputError as ParseBands for malformed bands.
std::string ShiftDfq(const std::vector<const db::ResultRow*>& rows, const DfqPart& part,
                     const ExportVersion& version, const DfqContext& context);

/// The profile version a unit is exported under: that of its most recently stored result,
/// whose test plan it was judged over.
std::int64_t UnitVersionId(const ShiftUnit& unit);
/// The version ids of the blocks a units DFQ of `units` has, ascending.
std::vector<std::int64_t> DfqUnitBlocks(const std::vector<ShiftUnit>& units);

/// The shift's units as a DFQ (docs/exports.md): one part block per profile version (K0100,
/// K1001 the profile, K1002 its version and plan, K1900), its characteristics every metric and
/// identified parameter of every test of the plan (K2001 "pulse.rms_T_tb", limits of that
/// version's bands), then one value line per unit holding each test's last result before the
/// shift's end (an invalid or missing one: an empty field, attribute 255), with its K0009 (unit
/// verdict, station, line) and K0014 (serial). Blocks follow each other in `blocks`' order, each
/// with its own K0100, as AQDEF files of several parts do.
std::string ShiftUnitsDfq(const std::vector<ShiftUnit>& units, const ExportVersions& versions,
                          const std::vector<std::int64_t>& blocks, const DfqContext& context);

/// The decimal places a characteristic's values are written with (its K2022): six significant
/// digits at the magnitude of its limits (else of its largest |value|), 0..15.
int DfqDecimals(const Characteristic& c, const std::vector<double>& values);

/// `v` in fixed notation with the fewest decimals (up to 17) that read back as `v`: the DFQ's
/// limits and nominals ("0.0075", "-0.003", "1.6", "200000").
std::string FixedShortest(double v);

/// A file name for an export: "epsqc-shift-2026-12-14-A[-L1][-PARTS...].EXT", every part
/// reduced to letters, digits, '.', '-' and '_' (others '_', at most 64 characters each).
std::string ExportFileName(const ShiftWindow& window, const std::optional<std::string>& line,
                           const std::vector<std::string>& parts, const std::string& extension);

}  // namespace epsqc::report
