/// Tests of the ISO-8601 edge (server/time/iso_time.hpp): what stations and people may send is
/// read exactly, everything else is refused; what we write has one form.

#include "server/time/iso_time.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <random>
#include <string>

namespace epsqc::times {
namespace {

namespace chr = std::chrono;

Instant At(int y, unsigned mo, unsigned d, int h = 0, int mi = 0, int s = 0, int ms = 0) {
  return Instant(chr::sys_days{chr::year{y} / chr::month{mo} / chr::day{d}}) + chr::hours{h} +
         chr::minutes{mi} + chr::seconds{s} + chr::milliseconds{ms};
}

TEST(ParseIsoTime, ReadsADateATimeAndAZone) {
  EXPECT_EQ(ParseIsoTime("2026-12-14T07:12:00Z"), At(2026, 12, 14, 7, 12));
  EXPECT_EQ(ParseIsoTime("2026-12-14 07:12:00z"), At(2026, 12, 14, 7, 12));
  EXPECT_EQ(ParseIsoTime("2026-12-14T08:12:00+01:00"), At(2026, 12, 14, 7, 12));
  EXPECT_EQ(ParseIsoTime("2026-12-14T03:42:00-03:30"), At(2026, 12, 14, 7, 12));
  // Decimals are truncated to milliseconds, however many there are.
  EXPECT_EQ(ParseIsoTime("2026-12-14T07:12:00.5Z"), At(2026, 12, 14, 7, 12, 0, 500));
  EXPECT_EQ(ParseIsoTime("2026-12-14T07:12:00.123456789Z"), At(2026, 12, 14, 7, 12, 0, 123));
  // A leap second is the next second; 29 February only in a leap year.
  EXPECT_EQ(ParseIsoTime("2016-12-31T23:59:60Z"), At(2017, 1, 1));
  EXPECT_EQ(ParseIsoTime("2028-02-29T00:00:00Z"), At(2028, 2, 29));
  EXPECT_EQ(ParseIsoTime("1969-12-31T23:59:59.999Z"), Instant(chr::milliseconds(-1)));
}

TEST(ParseIsoTime, RefusesEverythingElse) {
  for (const std::string bad : {"",
                                "2026-12-14",
                                "2026-12-14T07:12:00",
                                "2026-12-14T07:12Z",
                                "2026-1-14T07:12:00Z",
                                "2026-12-4T07:12:00Z",
                                "2026-12-14T7:12:00Z",
                                "2026-13-14T07:12:00Z",
                                "2027-02-29T00:00:00Z",
                                "2026-12-14T24:00:00Z",
                                "2026-12-14T07:60:00Z",
                                "2026-12-14T07:12:61Z",
                                "2026-12-14T07:12:00.Z",
                                "2026-12-14T07:12:00+01",
                                "2026-12-14T07:12:00+0100",
                                "2026-12-14T07:12:00+24:00",
                                "2026-12-14T07:12:00+01:60",
                                "2026-12-14T07:12:00ZZ",
                                "2026-12-14T07:12:00Z ",
                                " 2026-12-14T07:12:00Z",
                                "2026-12-14t07:12:00Z",
                                "+2026-12-14T07:12:00Z",
                                "2026/12/14T07:12:00Z",
                                "2026-12-14T07:12:00 Z"}) {
    EXPECT_FALSE(ParseIsoTime(bad)) << bad;
  }
}

TEST(ParseIsoTime, ArbitraryBytesNeverCrashAndRoundTripsAreExact) {
  std::mt19937_64 rng(20261217);
  std::uniform_int_distribution<int> byte(0, 255), length(0, 40);
  const std::string alphabet = "0123456789-:T.Z+ z";
  std::uniform_int_distribution<std::size_t> pick(0, alphabet.size() - 1);
  for (int trial = 0; trial < 20000; ++trial) {
    std::string s(static_cast<std::size_t>(length(rng)), ' ');
    for (char& c : s) c = trial % 2 ? static_cast<char>(byte(rng)) : alphabet[pick(rng)];
    const auto t = ParseIsoTime(s);
    // Whatever it accepts, it reads back identically from our own writing of it.
    if (t) {
      EXPECT_EQ(ParseIsoTime(FormatIsoUtc(*t)), t) << s;
    }
  }
  std::uniform_int_distribution<std::int64_t> instant(-2208988800000, 7258118400000);  // 1900..2200
  for (int trial = 0; trial < 20000; ++trial) {
    const Instant t{chr::milliseconds(instant(rng))};
    EXPECT_EQ(ParseIsoTime(FormatIsoUtc(t, Millis::kAlways)), t);
    EXPECT_EQ(ParseIsoTime(FormatIsoUtc(t, Millis::kIfNotZero)), t);
  }
}

TEST(FormatIso, UtcAndLocalWithOffsets) {
  EXPECT_EQ(FormatIsoUtc(At(2026, 12, 14, 6)), "2026-12-14T06:00:00.000Z");
  EXPECT_EQ(FormatIsoUtc(At(2026, 12, 14, 6), Millis::kIfNotZero), "2026-12-14T06:00:00Z");
  EXPECT_EQ(FormatIsoUtc(At(2026, 12, 14, 6, 0, 1, 5), Millis::kIfNotZero),
            "2026-12-14T06:00:01.005Z");
  EXPECT_EQ(FormatIsoUtc(Instant(chr::milliseconds(-1)), Millis::kIfNotZero),
            "1969-12-31T23:59:59.999Z");
  EXPECT_EQ(FormatIsoUtc(At(999, 1, 2)), "0999-01-02T00:00:00.000Z");
  const TimeZone berlin = TimeZone::Load("Europe/Berlin");
  EXPECT_EQ(FormatIsoLocal(berlin, At(2026, 3, 29, 0, 59, 59)), "2026-03-29T01:59:59+01:00");
  EXPECT_EQ(FormatIsoLocal(berlin, At(2026, 3, 29, 1)), "2026-03-29T03:00:00+02:00");
  EXPECT_EQ(FormatIsoLocal(berlin, At(2026, 3, 29, 1, 0, 0, 250)), "2026-03-29T03:00:00.250+02:00");
  EXPECT_EQ(FormatIsoLocal(TimeZone::Load("America/St_Johns"), At(2026, 12, 14, 12)),
            "2026-12-14T08:30:00-03:30");
  // Local mean time: Berlin was UTC+0:53:28 until 1893.
  EXPECT_EQ(FormatIsoLocal(berlin, At(1890, 1, 1)), "1890-01-01T00:53:28+00:53:28");
  EXPECT_EQ(FormatIsoLocal(TimeZone::Utc(), At(2026, 12, 14, 6)), "2026-12-14T06:00:00+00:00");
  EXPECT_EQ(FormatDate(chr::year{2026} / 3 / 9), "2026-03-09");
}

}  // namespace
}  // namespace epsqc::times
