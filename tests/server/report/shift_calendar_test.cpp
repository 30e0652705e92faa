/// Tests of the shift calendar (server/report/shift_calendar.hpp): the calendar config and each
/// of its errors, shift windows (C across midnight, Europe/Berlin on the DST nights of 2026),
/// and the shift of an instant.

#include "server/report/shift_calendar.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/server/report/shift_test_util.hpp"

namespace epsqc::report {
namespace {

using namespace epsqc::report::shift_testing;

TEST(ShiftCalendar, TheDefaultIsTheInterfacesCalendarInUtc) {
  const ShiftCalendar c;
  ASSERT_EQ(c.shifts.size(), 3u);
  EXPECT_EQ(c.time_zone.name(), "UTC");
  EXPECT_EQ(c.Describe(), "A (06:00-14:00), B (14:00-22:00), C (22:00-06:00)");
  EXPECT_EQ(ShiftCalendarJson(ParseShiftCalendar(json::object(), "plant.json")),
            ShiftCalendarJson(c));
}

TEST(ShiftCalendar, ParsesAConfigInTheOrderOfTheDay) {
  const ShiftCalendar c = ParseShiftCalendar(BerlinConfig(), "plant.json");
  EXPECT_EQ(c.time_zone.name(), "Europe/Berlin");
  EXPECT_EQ(c.Describe(), "A (06:00-14:00), B (14:00-22:00), C (22:00-06:00)");
  ASSERT_NE(c.Find("C"), nullptr);
  EXPECT_EQ(c.Find("C")->start_minute, 22 * 60);
  EXPECT_EQ(c.Find("C")->end_minute, 6 * 60);
  EXPECT_EQ(c.Find("c"), nullptr);  // names are exact
  EXPECT_EQ(ShiftCalendarJson(c)["shifts"][2],
            json({{"name", "C"}, {"start", "22:00"}, {"end", "06:00"}}));
  // A time zone alone keeps the default shifts; 24:00 ends a shift at midnight; gaps are fine.
  const ShiftCalendar two = ParseShiftCalendar(
      json::parse(R"({"shifts": [{"name": "early", "start": "06:00", "end": "14:30"},
                                 {"name": "late_2", "start": "14:30", "end": "24:00"}]})"),
      "plant.json");
  EXPECT_EQ(two.Describe(), "early (06:00-14:30), late_2 (14:30-00:00)");
  EXPECT_EQ(ParseShiftCalendar(json{{"time_zone", "America/New_York"}}, "").shifts.size(), 3u);
  // One shift of 24 hours.
  EXPECT_EQ(ParseShiftCalendar(json::parse(R"({"shifts": [{"name": "D", "start": "06:00",
                                                             "end": "06:00"}]})"),
                               "")
                .shifts.size(),
            1u);
}

TEST(ShiftCalendar, EveryErrorNamesTheFieldAndTheProblem) {
  const auto parse = [](const std::string& text) {
    return [text] { ParseShiftCalendar(json::parse(text), "plant.json"); };
  };
  const auto shift = [](const std::string& fields) {
    return R"({"shifts": [{"name": "A", "start": "06:00", "end": "14:00"}, {)" + fields + "}]}";
  };
  ExpectInputError([] { ParseShiftCalendar(json::array(), "plant.json"); }, "",
                   {"plant.json", "must be an object"});
  ExpectInputError([] { ParseShiftCalendar(json::array(), "plant.json", "shift_calendar."); },
                   "field shift_calendar", {"must be an object"});
  ExpectInputError(parse(R"({"timezone": "UTC"})"), "field timezone",
                   {"plant.json", "unknown key", "time_zone"});
  ExpectInputError(parse(R"({"time_zone": 1})"), "field time_zone", {"IANA time zone name"});
  ExpectInputError(parse(R"({"time_zone": "Europe/Berln"})"), "field time_zone",
                   {"unknown time zone 'Europe/Berln'", "tzdata"});
  ExpectInputError(parse(R"({"time_zone": "../../etc/passwd"})"), "field time_zone",
                   {"unknown time zone"});
  ExpectInputError(parse(R"({"shifts": []})"), "field shifts", {"non-empty array"});
  ExpectInputError(parse(R"({"shifts": {"A": 1}})"), "field shifts", {"non-empty array"});
  ExpectInputError(parse(R"({"shifts": ["A"]})"), "field shifts[0]", {"must be an object"});
  ExpectInputError(parse(shift(R"("name": "B", "start": "14:00", "end": "22:00", "len": 8)")),
                   "field shifts[1].len", {"unknown key"});
  ExpectInputError(parse(shift(R"("start": "14:00", "end": "22:00")")), "field shifts[1].name",
                   {"is missing"});
  ExpectInputError(parse(shift(R"("name": "B", "end": "22:00")")), "field shifts[1].start",
                   {"is missing"});
  ExpectInputError(parse(shift(R"("name": "B", "start": "14:00")")), "field shifts[1].end",
                   {"is missing"});
  for (const std::string bad : {R"("")", R"("late shift")", R"(7)", R"("<b>")",
                                R"("a_name_that_is_far_too_long_for_a_shift")"}) {
    ExpectInputError(parse(shift(R"("name": )" + bad + R"(, "start": "14:00", "end": "22:00")")),
                     "field shifts[1].name", {"letters, digits"});
  }
  ExpectInputError(parse(shift(R"("name": "A", "start": "14:00", "end": "22:00")")),
                   "field shifts[1].name", {"duplicate shift name 'A'"});
  for (const std::string bad : {R"("6:00")", R"("24:00")", R"("23:60")", R"("25:00")",
                                R"("14:00:00")", R"(840)", R"("14.00")", R"("")", R"(" 14:00")"}) {
    ExpectInputError(parse(shift(R"("name": "B", "start": )" + bad + R"(, "end": "22:00")")),
                     "field shifts[1].start", {"HH:MM", "24-hour", bad});
  }
  ExpectInputError(parse(shift(R"("name": "B", "start": "14:00", "end": "24:01")")),
                   "field shifts[1].end", {"HH:MM", "24:00"});
  // Overlaps, also across midnight and with a 24-hour shift.
  ExpectInputError(parse(shift(R"("name": "X", "start": "13:00", "end": "15:00")")),
                   "field shifts[1]",
                   {"'X' (13:00-15:00) overlaps shift 'A' (06:00-14:00)", "from 13:00"});
  ExpectInputError(parse(R"({"shifts": [{"name": "C", "start": "22:00", "end": "06:00"},
                                        {"name": "D", "start": "05:00", "end": "07:00"}]})"),
                   "field shifts[1]", {"overlaps shift 'C'", "from 05:00"});
  ExpectInputError(parse(shift(R"("name": "D", "start": "20:00", "end": "20:00")")),
                   "field shifts[1]", {"overlaps shift 'A'"});
  // Where the calendar sits in a larger config.
  ExpectInputError(
      [] {
        ParseShiftCalendar(json::parse(R"({"shifts": [{"name": "A", "start": "6", "end": "7"}]})"),
                           "epsqc.json", "shift_calendar.");
      },
      "field shift_calendar.shifts[0].start", {"epsqc.json: field shift_calendar.shifts[0].start"});
}

// ---------------------------------------------------------------------------------------------
// Shift windows

TEST(ResolveShift, TheDefaultCalendarInUtcWithCAcrossMidnight) {
  const ShiftCalendar c;
  const ShiftWindow a = ResolveShift(c, "2026-12-14", "A");
  EXPECT_EQ(a.from, At(2026, 12, 14, 6));
  EXPECT_EQ(a.to, At(2026, 12, 14, 14));
  const ShiftWindow night = ResolveShift(c, "2026-12-14", "C");
  EXPECT_EQ(night.date, "2026-12-14");
  EXPECT_EQ(night.from, At(2026, 12, 14, 22));
  EXPECT_EQ(night.to, At(2026, 12, 15, 6));
  // The calendar's year turns inside C.
  EXPECT_EQ(ResolveShift(c, "2026-12-31", "C").to, At(2027, 1, 1, 6));
  EXPECT_EQ(ResolveShift(c, "2028-02-29", "A").from, At(2028, 2, 29, 6));  // a leap day
}

TEST(ResolveShift, BadDatesAndUnknownShiftsNameTheQueryField) {
  const ShiftCalendar c;
  for (const std::string bad : {"14.12.2026", "2026-2-3", "", "2026-12-14T06:00", "2026/12/14",
                                "20261214", " 2026-12-14", "2026-12-1x", "-026-12-14"}) {
    ExpectInputError([&] { ResolveShift(c, bad, "A"); }, "date",
                     {"date: must be a date YYYY-MM-DD, got '" + bad + "'"});
  }
  ExpectInputError([&] { ResolveShift(c, "2026-02-30", "A"); }, "date",
                   {"'2026-02-30' is not a date", "28 days"});
  ExpectInputError([&] { ResolveShift(c, "2026-02-29", "A"); }, "date", {"28 days"});
  ExpectInputError([&] { ResolveShift(c, "2026-04-31", "A"); }, "date", {"30 days"});
  ExpectInputError([&] { ResolveShift(c, "2026-13-01", "A"); }, "date", {"01..12"});
  ExpectInputError([&] { ResolveShift(c, "2026-12-00", "A"); }, "date", {"31 days"});
  ExpectInputError([&] { ResolveShift(c, std::string(5000, 'x'), "A"); }, "date",
                   {"got 'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...'"});
  for (const std::string bad : {"D", "a", "", "A "}) {
    ExpectInputError([&] { ResolveShift(c, "2026-12-14", bad); }, "shift",
                     {"shift: unknown shift '" + bad + "'",
                      "A (06:00-14:00), B (14:00-22:00), C (22:00-06:00)"});
  }
}

TEST(ResolveShift, BerlinOnTheDstNightsOf2026) {
  const ShiftCalendar c = ParseShiftCalendar(BerlinConfig(), "plant.json");
  // Night into Sunday 29 March: 22:00 CET to 06:00 CEST is 7 hours.
  const ShiftWindow spring = ResolveShift(c, "2026-03-28", "C");
  EXPECT_EQ(spring.from, At(2026, 3, 28, 21));
  EXPECT_EQ(spring.to, At(2026, 3, 29, 4));
  // Night into Sunday 25 October: 22:00 CEST to 06:00 CET is 9 hours.
  const ShiftWindow autumn = ResolveShift(c, "2026-10-24", "C");
  EXPECT_EQ(autumn.from, At(2026, 10, 24, 20));
  EXPECT_EQ(autumn.to, At(2026, 10, 25, 5));
  // The day shifts around them are 8 hours in the new offset.
  EXPECT_EQ(ResolveShift(c, "2026-03-29", "A").from, At(2026, 3, 29, 4));
  EXPECT_EQ(ResolveShift(c, "2026-03-29", "A").to, At(2026, 3, 29, 12));
  EXPECT_EQ(ResolveShift(c, "2026-10-25", "A").from, At(2026, 10, 25, 5));
  EXPECT_EQ(ResolveShift(c, "2026-03-28", "A").from, At(2026, 3, 28, 5));  // still CET
  EXPECT_EQ(ResolveShift(c, "2026-12-14", "A").from, At(2026, 12, 14, 5));
}

TEST(ResolveShift, ConsecutiveShiftsMeetOnEveryDayOfTheYear) {
  const ShiftCalendar c = ParseShiftCalendar(BerlinConfig(), "plant.json");
  ShiftWindow w = ResolveShift(c, "2026-01-01", "A");
  int short_nights = 0, long_nights = 0;
  for (int k = 0; k < 3 * 366; ++k) {
    const ShiftWindow next = NextShift(c, w);
    ASSERT_EQ(next.from, w.to) << w.date << " " << w.shift.name;
    EXPECT_EQ(PreviousShift(c, next).from, w.from);
    const auto hours = chr::duration_cast<chr::hours>(w.to - w.from).count();
    if (hours == 7) ++short_nights;
    if (hours == 9) ++long_nights;
    if (hours != 8) {
      EXPECT_EQ(w.shift.name, "C") << w.date;
    }
    w = next;
  }
  EXPECT_EQ(short_nights, 1);
  EXPECT_EQ(long_nights, 1);
}

TEST(ResolveShift, ABoundaryInTheSpringGapIsTheJump) {
  // A shift starting at 02:30 local: on 29 March that wall time never shows; the shift starts
  // when the clocks jump (01:00 UTC), and the shift before it ends there.
  const ShiftCalendar c =
      ParseShiftCalendar(json::parse(R"({"time_zone": "Europe/Berlin", "shifts": [
          {"name": "N", "start": "02:30", "end": "10:30"},
          {"name": "D", "start": "10:30", "end": "02:30"}]})"),
                         "plant.json");
  EXPECT_EQ(ResolveShift(c, "2026-03-29", "N").from, At(2026, 3, 29, 1));
  EXPECT_EQ(ResolveShift(c, "2026-03-28", "D").to, At(2026, 3, 29, 1));
  // In the autumn overlap 02:30 happens twice: the first (CEST) counts.
  EXPECT_EQ(ResolveShift(c, "2026-10-25", "N").from, At(2026, 10, 25, 0, 30));
}

TEST(ShiftAt, FindsTheShiftOfAnInstant) {
  const ShiftCalendar utc;
  auto w = ShiftAt(utc, At(2026, 12, 14, 5, 59, 59, 999));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->date, "2026-12-13");
  EXPECT_EQ(w->shift.name, "C");
  w = ShiftAt(utc, At(2026, 12, 14, 6));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->shift.name, "A");
  const ShiftCalendar berlin = ParseShiftCalendar(BerlinConfig(), "plant.json");
  w = ShiftAt(berlin, At(2026, 3, 29, 2));  // 04:00 CEST
  ASSERT_TRUE(w);
  EXPECT_EQ(w->date, "2026-03-28");
  EXPECT_EQ(w->shift.name, "C");
  const ShiftCalendar day_only = ParseShiftCalendar(
      json::parse(R"({"shifts": [{"name": "A", "start": "06:00", "end": "14:00"}]})"), "");
  EXPECT_FALSE(ShiftAt(day_only, At(2026, 12, 14, 3)));
  EXPECT_EQ(NextShift(day_only, ResolveShift(day_only, "2026-12-14", "A")).date, "2026-12-15");
}

}  // namespace
}  // namespace epsqc::report
