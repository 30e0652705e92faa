#pragma once
/// ISO-8601 times at the edges (station submissions, query parameters, reports, logs): strict
/// parsing of what arrives, one way of writing what leaves. Inside, an instant is UTC
/// milliseconds since the Unix epoch (db::Time is the same type).

#include <chrono>
#include <optional>
#include <string>
#include <string_view>

#include "server/time/time_zone.hpp"

namespace epsqc::times {

using Instant = std::chrono::sys_time<std::chrono::milliseconds>;

/// "2026-12-14T07:12:00Z", "2026-12-14T08:12:00.5+01:00", "2026-12-14 07:12:00z": a calendar
/// date, 'T' or ' ', hh:mm:ss (a leap second 60 is read as the next second), optional decimals
/// (truncated to milliseconds) and a zone, 'Z' or +hh:mm / -hh:mm. Nothing else: no time
/// without a zone (ambiguous on a plant network), no single-digit fields, no trailing text.
///
/// Why our own parser and not date::parse: date's %m and %d accept one digit, its %Ez no 'Z',
/// and it parses through an istream; what a station sends is checked here character by
/// character, with no allocation.
std::optional<Instant> ParseIsoTime(std::string_view text);

/// Whether FormatIsoUtc writes the milliseconds.
enum class Millis {
  kAlways,     ///< "2026-12-14T06:00:00.000Z": the API's and the logs' times
  kIfNotZero,  ///< "2026-12-14T06:00:00Z", "2026-12-14T06:00:01.005Z": reports
};

/// The UTC time of `t` in ISO-8601 with a 'Z'.
std::string FormatIsoUtc(Instant t, Millis millis = Millis::kAlways);

/// "2026-12-14T07:00:00+01:00": the wall clock of `zone` at `t`, with its offset (and ":ss"
/// after it for an offset of local mean time, before ~1900). Milliseconds as kIfNotZero.
std::string FormatIsoLocal(const TimeZone& zone, Instant t);

/// "2026-12-14": a civil date (a year before 1000 zero-padded to four digits).
std::string FormatDate(std::chrono::year_month_day date);

}  // namespace epsqc::times
