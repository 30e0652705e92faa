#pragma once
/// The time-zone rules behind TimeZone (time_zone.hpp), read by Howard Hinnant's date library
/// (Debian libhowardhinnant-date-dev, built with USE_OS_TZDB: it reads the system's TZif files
/// in /usr/share/zoneinfo, kept current by the tzdata package). Internal to server/time.
///
/// Why this seam: date 3.0.1's POSIX-rule zone (date/ptz.h) does not compile as C++20 (an
/// ambiguous hh_mm_ss between date:: and std::chrono:: in Posix::time_zone::name()), so the one
/// file that includes date's headers, zone_rules.cpp, is compiled as C++17
/// (server/CMakeLists.txt) and this header, plain C++17, is all the rest of the code sees.

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

namespace epsqc::times::detail {

/// A stretch of constant UTC offset, [begin, end) in UTC seconds since the Unix epoch.
struct Period {
  std::int64_t begin = 0, end = 0;
  std::int64_t offset = 0;   ///< [s], local wall clock = UTC + offset
  std::string abbreviation;  ///< "CET", "CEST", "+03"
};

/// The rules of one zone: the period in force at any UTC instant.
class ZoneRules {
 public:
  virtual ~ZoneRules() = default;
  /// The period containing `utc` [s since the epoch]. Instants beyond +-9999 years are clamped.
  virtual Period At(std::int64_t utc) const = 0;
};

/// The zone is not in the system's zone database (what() says which name).
struct UnknownZone : std::runtime_error {
  using std::runtime_error::runtime_error;
};
/// The zone is listed but its file cannot be read as a TZif file.
struct UnusableZone : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The zone `name` ("Europe/Berlin") of the system's database: the explicit transitions of its
/// TZif file and, past the last of them (2037 in Debian's "fat" files), the POSIX rule of the
/// file's footer, which date's OS-tzdb reader does not apply by itself. Throws UnknownZone or
/// UnusableZone.
std::shared_ptr<const ZoneRules> LoadSystemZone(const std::string& name);

/// The zone of a POSIX TZ rule alone ("CET-1CEST,M3.5.0,M10.5.0/3"), as a TZif footer gives it.
/// Trusted input only (the system's tzdata): date's parser refuses malformed syntax
/// (std::runtime_error) but not every out-of-range field (a month 13).
std::shared_ptr<const ZoneRules> PosixZone(const std::string& rule);

}  // namespace epsqc::times::detail
