#pragma once
/// IANA time zones for the shift calendar: the plant's local wall clock at the edges, UTC
/// everywhere inside. The zones are the system's (/usr/share/zoneinfo, Debian `tzdata`, kept up
/// to date by the system), read by Howard Hinnant's date library (zone_rules.hpp).
///
/// Why not the process's TZ: localtime_r/mktime is global state (setenv is not thread-safe, one
/// zone per process) and mktime's choice in a DST gap or overlap is unspecified; GCC 12's
/// libstdc++ has no std::chrono::locate_zone. A TimeZone is immutable and shared by every
/// thread. Leap seconds are not used: "right/" zones are not offered.

#include <cstdint>
#include <memory>
#include <string>

namespace epsqc::times {

namespace detail {
class ZoneRules;
}

class TimeZone {
 public:
  /// UTC: offset 0 at all times; needs no tzdata.
  static TimeZone Utc();

  /// The zone `name` ("Europe/Berlin", "UTC") of the system's zone database. Throws
  /// InputError(source, location, ...) for a name the database does not have (anything that is
  /// not an IANA name, paths included) or a zone file that cannot be read.
  static TimeZone Load(const std::string& name, const std::string& source = "",
                       const std::string& location = "field time_zone");

  /// The zone given by a POSIX TZ rule alone, e.g. "CET-1CEST,M3.5.0,M10.5.0/3", as the footer
  /// of a system TZif file has it (trusted input: see zone_rules.hpp). Throws InputError if
  /// date's parser refuses it.
  static TimeZone FromPosixRule(const std::string& name, const std::string& rule);

  const std::string& name() const { return name_; }

  /// The UTC offset [s] (local = UTC + offset) in force at the UTC instant `utc` [s since the
  /// Unix epoch].
  std::int64_t OffsetAt(std::int64_t utc) const;

  /// The zone's abbreviation at `utc` ("CET", "CEST"; "+03" for zones without letters).
  std::string AbbreviationAt(std::int64_t utc) const;

  /// The first UTC instant [s] at which the local wall clock shows `local` or later, `local`
  /// being seconds since 1970-01-01T00:00 on the wall clock. An ordinary local time maps to its
  /// one instant; one that occurs twice (clocks go back) to its first occurrence; one that does
  /// not exist (clocks go forward) to the instant of the jump. Monotonic in `local`, so
  /// consecutive shifts meet without a gap or an overlap on every night.
  std::int64_t FirstInstantAtOrAfter(std::int64_t local) const;

 private:
  TimeZone(std::string name, std::shared_ptr<const detail::ZoneRules> rules);
  std::string name_;
  std::shared_ptr<const detail::ZoneRules> rules_;  // null: UTC
};

/// a / b rounded towards minus infinity (b != 0): the day or second an instant before 1970 falls
/// in, where C++'s division would round towards zero.
inline std::int64_t FloorDiv(std::int64_t a, std::int64_t b) {
  return a / b - ((a % b != 0) && ((a < 0) != (b < 0)) ? 1 : 0);
}

}  // namespace epsqc::times
