#pragma once
/// IANA time zones read from the system's TZif files (RFC 8536), for the shift calendar: the
/// plant's local wall clock at the edges, UTC everywhere inside.
///
/// Why our own reader: GCC 12's libstdc++ has no std::chrono::locate_zone, and the other ways
/// are worse for a daemon. localtime_r/mktime with the process TZ is global state (setenv is not
/// thread-safe, one zone per process, and mktime's choice in a DST gap or overlap is
/// unspecified); Boost.DateTime's zone database is a CSV of current rules only, with no history
/// and no tzdata updates. A TZif file is a sorted table of transitions (UTC instant, UTC offset)
/// plus, for instants after the last one, a POSIX TZ rule such as "CET-1CEST,M3.5.0,M10.5.0/3";
/// both are read here into an immutable object, so one TimeZone can be shared by every thread
/// and follows the tzdata package (Debian `tzdata`) that the system keeps up to date. Leap
/// seconds are not used: a "right/" zone is refused.

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace epsqc::report {

class TimeZone {
 public:
  /// UTC: offset 0 at all times; needs no tzdata.
  static TimeZone Utc();

  /// The zone `name` ("Europe/Berlin", "UTC") from the zoneinfo directory ($TZDIR if set, else
  /// /usr/share/zoneinfo). "UTC" is built in. Throws InputError(source, location, ...) for a
  /// malformed name, an unknown zone or a file that is not a usable TZif file.
  static TimeZone Load(const std::string& name, const std::string& source = "",
                       const std::string& location = "field time_zone");

  /// The zone described by the bytes of a TZif file (version 1, 2, 3 or 4). Throws
  /// InputError(source, location, ...) if they are malformed.
  static TimeZone FromTzif(const std::string& name, std::string_view bytes,
                           const std::string& source = "", const std::string& location = "");

  /// The zone given by a POSIX TZ rule alone, e.g. "CET-1CEST,M3.5.0,M10.5.0/3" (a TZif file's
  /// footer). Throws InputError if it is malformed.
  static TimeZone FromPosixRule(const std::string& name, const std::string& rule);

  const std::string& name() const;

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
  struct Data;
  explicit TimeZone(std::shared_ptr<const Data> data);
  // The first transition strictly after `utc`, if there is one within ~2 years.
  bool NextTransition(std::int64_t utc, std::int64_t* at) const;
  std::shared_ptr<const Data> data_;
};

/// a / b rounded towards minus infinity (b != 0): the day or second an instant before 1970 falls
/// in, where C++'s division would round towards zero.
inline std::int64_t FloorDiv(std::int64_t a, std::int64_t b) {
  return a / b - ((a % b != 0) && ((a < 0) != (b < 0)) ? 1 : 0);
}

}  // namespace epsqc::report
