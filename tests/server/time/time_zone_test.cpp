/// Tests of the time zones (server/time/time_zone.hpp, on Howard Hinnant's date): the DST nights
/// of 2026 in Europe/Berlin by hand, every offset and abbreviation against glibc's localtime_r
/// (which reads the same files) for zones of every kind from 1970 to 2100 (beyond 2037 the POSIX
/// rule of the file's footer decides), the footer rule alone against the file's explicit
/// transitions, the local-to-UTC mapping across gaps and overlaps, and names that are no zone.

#include "server/time/time_zone.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/common/error.hpp"

namespace epsqc::times {
namespace {

// Seconds since the epoch of a UTC civil time.
std::int64_t Utc(int y, unsigned mo, unsigned d, int h = 0, int mi = 0, int s = 0) {
  namespace chr = std::chrono;
  const chr::sys_days date{chr::year{y} / chr::month{mo} / chr::day{d}};
  return date.time_since_epoch().count() * 86400LL + h * 3600LL + mi * 60LL + s;
}

// The same fields read as a wall clock (seconds since 1970-01-01T00:00 local).
std::int64_t Local(int y, unsigned mo, unsigned d, int h = 0, int mi = 0, int s = 0) {
  return Utc(y, mo, d, h, mi, s);
}

std::string ReadZoneFile(const std::string& name) {
  std::ifstream in("/usr/share/zoneinfo/" + name, std::ios::binary);
  std::stringstream b;
  b << in.rdbuf();
  return b.str();
}

// The POSIX rule in a TZif file's footer (its last line).
std::string Footer(const std::string& bytes) {
  const std::size_t end = bytes.size() - 1;  // the final '\n'
  const std::size_t start = bytes.rfind('\n', end - 1) + 1;
  return bytes.substr(start, end - start);
}

// Sets an environment variable while alive (these tests run on one thread), and tells glibc.
class ScopedEnv {
 public:
  ScopedEnv(std::string name, const std::string& value) : name_(std::move(name)) {
    if (const char* old = std::getenv(name_.c_str())) old_ = old;
    setenv(name_.c_str(), value.c_str(), 1);
    tzset();
  }
  ~ScopedEnv() {
    if (old_) {
      setenv(name_.c_str(), old_->c_str(), 1);
    } else {
      unsetenv(name_.c_str());
    }
    tzset();
  }

 private:
  std::string name_;
  std::optional<std::string> old_;
};

TEST(TimeZone, UtcIsBuiltInAndZeroEverywhere) {
  const TimeZone utc = TimeZone::Load("UTC");
  EXPECT_EQ(utc.name(), "UTC");
  for (std::int64_t t : {std::int64_t{-5000000000}, std::int64_t{0}, Utc(2026, 3, 29, 1),
                         std::int64_t{5000000000}}) {
    EXPECT_EQ(utc.OffsetAt(t), 0);
    EXPECT_EQ(utc.FirstInstantAtOrAfter(t), t);
  }
  EXPECT_EQ(utc.AbbreviationAt(0), "UTC");
}

TEST(TimeZone, BerlinOnTheDstNightsOf2026) {
  const TimeZone berlin = TimeZone::Load("Europe/Berlin");
  // Spring: at 01:00 UTC on Sunday 29 March the clocks go from 02:00 CET to 03:00 CEST.
  const std::int64_t spring = Utc(2026, 3, 29, 1);
  EXPECT_EQ(berlin.OffsetAt(spring - 1), 3600);
  EXPECT_EQ(berlin.AbbreviationAt(spring - 1), "CET");
  EXPECT_EQ(berlin.OffsetAt(spring), 7200);
  EXPECT_EQ(berlin.AbbreviationAt(spring), "CEST");
  // Autumn: at 01:00 UTC on Sunday 25 October from 03:00 CEST back to 02:00 CET.
  const std::int64_t autumn = Utc(2026, 10, 25, 1);
  EXPECT_EQ(berlin.OffsetAt(autumn - 1), 7200);
  EXPECT_EQ(berlin.OffsetAt(autumn), 3600);
  EXPECT_EQ(berlin.AbbreviationAt(autumn), "CET");
  // Winter and summer.
  EXPECT_EQ(berlin.OffsetAt(Utc(2026, 12, 14, 6)), 3600);
  EXPECT_EQ(berlin.OffsetAt(Utc(2026, 7, 1, 12)), 7200);
}

TEST(TimeZone, LocalTimesInGapsAndOverlapsMapToTheirFirstInstant) {
  const TimeZone berlin = TimeZone::Load("Europe/Berlin");
  // Ordinary: 06:00 CET = 05:00 UTC.
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 12, 14, 6)), Utc(2026, 12, 14, 5));
  // 02:00..03:00 on 29 March does not exist: each maps to the jump at 01:00 UTC.
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 3, 29, 2)), Utc(2026, 3, 29, 1));
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 3, 29, 2, 30)), Utc(2026, 3, 29, 1));
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 3, 29, 3)), Utc(2026, 3, 29, 1));
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 3, 29, 1, 59, 59)),
            Utc(2026, 3, 29, 0, 59, 59));
  // 02:00..03:00 on 25 October happens twice: the first time (CEST) counts.
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 10, 25, 2, 30)), Utc(2026, 10, 25, 0, 30));
  EXPECT_EQ(berlin.FirstInstantAtOrAfter(Local(2026, 10, 25, 3)), Utc(2026, 10, 25, 2));
  // Monotonic over both nights, minute by minute.
  for (std::int64_t night : {Local(2026, 3, 29), Local(2026, 10, 25)}) {
    std::int64_t previous = berlin.FirstInstantAtOrAfter(night - 60);
    for (std::int64_t m = 0; m < 6 * 60; ++m) {
      const std::int64_t t = berlin.FirstInstantAtOrAfter(night + 60 * m);
      EXPECT_GE(t, previous) << m;
      previous = t;
    }
  }
}

TEST(TimeZone, OffsetsAndAbbreviationsAgreeWithGlibcFrom1970To2100) {
  // Zones of every kind: northern and southern DST, half-hour and 45-minute offsets, a
  // 30-minute DST (Lord Howe), negative DST in the data (Dublin), DST abolished (Sao Paulo,
  // Istanbul), a far-future explicit table (Casablanca), west of UTC.
  const std::vector<std::string> zones = {
      "Europe/Berlin",    "America/New_York",  "Australia/Sydney",  "Australia/Lord_Howe",
      "Europe/Dublin",    "America/Sao_Paulo", "Asia/Kolkata",      "Asia/Kathmandu",
      "Pacific/Chatham",  "America/St_Johns",  "Africa/Casablanca", "Europe/Istanbul",
      "America/Santiago", "Pacific/Apia",      "Etc/UTC",           "Asia/Tehran"};
  std::mt19937_64 rng(20261025);
  std::uniform_int_distribution<std::int64_t> jitter(0, 3 * 3600);
  for (const std::string& name : zones) {
    SCOPED_TRACE(name);
    const TimeZone zone = TimeZone::Load(name);
    const ScopedEnv tz("TZ", ":" + name);
    int mismatches = 0;
    for (std::int64_t t = Utc(1970, 1, 1); t < Utc(2100, 1, 1) && mismatches < 5;
         t += 5 * 3600 + jitter(rng)) {
      const std::time_t tt = static_cast<std::time_t>(t);
      std::tm tm{};
      ASSERT_NE(localtime_r(&tt, &tm), nullptr);
      if (zone.OffsetAt(t) != tm.tm_gmtoff || zone.AbbreviationAt(t) != tm.tm_zone) {
        ++mismatches;
        ADD_FAILURE() << "at " << t << ": " << zone.OffsetAt(t) << " " << zone.AbbreviationAt(t)
                      << ", glibc " << tm.tm_gmtoff << " " << tm.tm_zone;
      }
    }
  }
}

TEST(TimeZone, TheFooterRuleAloneReproducesTheExplicitTransitions) {
  // Fat TZif files list transitions up to 2037; the footer rule must give the same offsets
  // wherever it is the rule in force (2012 on for all of these: St. John's moved its transitions
  // from 00:01 to 02:00 in 2011).
  for (const std::string name :
       {"Europe/Berlin", "America/New_York", "Australia/Sydney", "Australia/Lord_Howe",
        "Europe/Dublin", "Pacific/Chatham", "America/St_Johns"}) {
    SCOPED_TRACE(name);
    const std::string bytes = ReadZoneFile(name);
    const TimeZone file = TimeZone::Load(name);
    const TimeZone rule = TimeZone::FromPosixRule(name, Footer(bytes));
    int mismatches = 0;
    for (std::int64_t t = Utc(2012, 1, 1); t < Utc(2037, 1, 1) && mismatches < 5; t += 1800) {
      if (file.OffsetAt(t) != rule.OffsetAt(t)) {
        ++mismatches;
        ADD_FAILURE() << "at " << t << ": file " << file.OffsetAt(t) << ", rule "
                      << rule.OffsetAt(t) << " (" << Footer(bytes) << ")";
      }
    }
  }
}

TEST(TimeZone, PosixRules) {
  // Quoted abbreviations and no DST.
  const TimeZone plus3 = TimeZone::FromPosixRule("x", "<+03>-3");
  EXPECT_EQ(plus3.OffsetAt(0), 3 * 3600);
  EXPECT_EQ(plus3.AbbreviationAt(0), "+03");
  // Julian days: J60 is 1 March in every year; 59 (zero-based) is 29 February in a leap year.
  const TimeZone julian = TimeZone::FromPosixRule("x", "AAA0BBB,J60/0,300/0");
  EXPECT_EQ(julian.OffsetAt(Utc(2028, 2, 29, 23, 59, 59)), 0);
  EXPECT_EQ(julian.OffsetAt(Utc(2028, 3, 1)), 3600);
  const TimeZone zero_based = TimeZone::FromPosixRule("x", "AAA0BBB,59/0,300/0");
  EXPECT_EQ(zero_based.OffsetAt(Utc(2028, 2, 28, 23, 59, 59)), 0);
  EXPECT_EQ(zero_based.OffsetAt(Utc(2028, 2, 29)), 3600);
  // Negative DST as Dublin's footer has it: IST in summer, GMT (the "daylight" name) in winter.
  const TimeZone dublin = TimeZone::FromPosixRule("x", "IST-1GMT0,M10.5.0,M3.5.0/1");
  EXPECT_EQ(dublin.OffsetAt(Utc(2026, 7, 1)), 3600);
  EXPECT_EQ(dublin.AbbreviationAt(Utc(2026, 12, 1)), "GMT");
  EXPECT_EQ(dublin.OffsetAt(Utc(2026, 12, 1)), 0);
  // What date's parser refuses is an InputError (the rules come from the system's tzdata, so
  // these are about a damaged file, never about what a station sends).
  for (const std::string bad :
       {"", "E5", "EST", "EST5EDT,M3.2.0", "<+0>3", "EST5EDT,M3.2.0/200,M11.1.0", "EST5x"}) {
    EXPECT_THROW(TimeZone::FromPosixRule("x", bad), InputError) << bad;
  }
}

TEST(TimeZone, UnknownAndMalformedZonesAreRefusedByName) {
  try {
    TimeZone::Load("Europe/Berln", "plant.json", "field time_zone");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), "plant.json");
    EXPECT_EQ(e.location(), "field time_zone");
    EXPECT_NE(e.problem().find("unknown time zone 'Europe/Berln'"), std::string::npos) << e.what();
  }
  // Anything that is not a name of the system's database, paths and other zone files included.
  for (const std::string& bad : std::vector<std::string>{
           "", "../../etc/passwd", "/etc/localtime", "Europe/../UTC", "Europe//Berlin",
           "Europe/Berlin ", "Europe/Berlin/", "CET;", "zone.tab", "tzdata.zi", "posixrules",
           "posix/Europe/Berlin", "Europe", std::string(10000, 'x')}) {
    try {
      TimeZone::Load(bad);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(e.problem().find("unknown time zone"), std::string::npos) << e.what();
      EXPECT_LT(e.problem().size(), 300u) << "a hostile name is quoted short";
    }
  }
  // Leap-second zones, where installed.
  if (std::filesystem::exists("/usr/share/zoneinfo/right/Europe/Berlin")) {
    EXPECT_THROW(TimeZone::Load("right/Europe/Berlin"), InputError);
  }
}

}  // namespace
}  // namespace epsqc::times
