#include "server/report/time_zone.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>

#include "core/common/error.hpp"

namespace epsqc::report {
namespace {

namespace chr = std::chrono;

constexpr std::int64_t kDay = 86400;
// RFC 8536 §3.2: a UTC offset SHOULD lie in -89999..93599 s; anything beyond 26 h is refused,
// which bounds the search in FirstInstantAtOrAfter.
constexpr std::int64_t kMaxOffset = 26 * 3600;

struct LocalType {
  std::int64_t utoff = 0;  // [s], local = UTC + utoff
  bool is_dst = false;
  std::string abbreviation;
};

// A date of a POSIX TZ rule: Jn (1..365, Feb 29 never counted), n (0..365, Feb 29 counted) or
// Mm.w.d (day d (0 = Sunday) of week w (5 = last) of month m).
struct RuleDate {
  enum class Kind { kJulian1, kJulian0, kMonthWeekDay } kind = Kind::kMonthWeekDay;
  int day = 0, month = 0, week = 0;
};

// A POSIX TZ rule (the TZif footer): standard time, and optionally daylight time between two
// dates each year, the transition times given in the local time in force before them.
struct PosixRule {
  LocalType standard, daylight;
  bool has_dst = false;
  RuleDate start, end;
  std::int64_t start_time = 7200, end_time = 7200;  // [s] after local midnight, -167 h..167 h
};

std::int64_t DaysOf(chr::year_month_day ymd) {
  return chr::sys_days(ymd).time_since_epoch().count();
}

int YearOf(std::int64_t utc) {
  // Clamped to +-20000 years, inside std::chrono::year's range: a damaged file may hold any
  // transition time, and which year's rule applies that far out does not matter.
  constexpr std::int64_t kLimit = 20000LL * 31556952;
  const chr::sys_days day{chr::days{FloorDiv(std::clamp(utc, -kLimit, kLimit), kDay)}};
  return static_cast<int>(chr::year_month_day(day).year());
}

// Days since the epoch of a rule date in `year`.
std::int64_t RuleDay(const RuleDate& d, int year) {
  const chr::year y{year};
  const std::int64_t jan1 = DaysOf(y / chr::January / 1);
  switch (d.kind) {
    case RuleDate::Kind::kJulian1:
      return jan1 + (d.day - 1) + (y.is_leap() && d.day >= 60 ? 1 : 0);
    case RuleDate::Kind::kJulian0:
      return jan1 + d.day;
    case RuleDate::Kind::kMonthWeekDay: {
      const chr::year_month ym = y / chr::month{static_cast<unsigned>(d.month)};
      const std::int64_t first = DaysOf(ym / 1);
      const int weekday_of_first =
          static_cast<int>(chr::weekday(chr::sys_days{chr::days{first}}).c_encoding());
      int day = 1 + (d.day - weekday_of_first + 7) % 7 + 7 * (d.week - 1);
      const int last = static_cast<int>(unsigned((ym / chr::last).day()));
      while (day > last) day -= 7;  // week 5: the last such weekday of the month
      return first + day - 1;
    }
  }
  return jan1;
}

// The rule's two transitions of `year` as (UTC instant, is it the start of daylight time).
std::array<std::pair<std::int64_t, bool>, 2> RuleTransitions(const PosixRule& r, int year) {
  return {{{RuleDay(r.start, year) * kDay + r.start_time - r.standard.utoff, true},
           {RuleDay(r.end, year) * kDay + r.end_time - r.daylight.utoff, false}}};
}

// ---------------------------------------------------------------------------------------------
// POSIX TZ rule parser (POSIX.1-2017 §8.3 with the RFC 8536 §3.3.1 extensions).

class RuleParser {
 public:
  RuleParser(std::string_view text, std::string source, std::string location)
      : text_(text), source_(std::move(source)), location_(std::move(location)) {}

  PosixRule Parse() {
    PosixRule r;
    r.standard.abbreviation = Name();
    r.standard.utoff = -Offset(24);
    if (AtEnd()) return r;
    r.has_dst = true;
    r.daylight.is_dst = true;
    r.daylight.abbreviation = Name();
    r.daylight.utoff = r.standard.utoff + 3600;
    if (!AtEnd() && Peek() != ',') r.daylight.utoff = -Offset(24);
    if (AtEnd()) {
      // No dates: POSIX leaves them to the implementation; tzcode (and so glibc) takes the US
      // rules, and so do we.
      r.start = {RuleDate::Kind::kMonthWeekDay, 0, 3, 2};
      r.end = {RuleDate::Kind::kMonthWeekDay, 0, 11, 1};
      return r;
    }
    Expect(',');
    r.start = Date();
    if (Accept('/')) r.start_time = Offset(167);
    Expect(',');
    r.end = Date();
    if (Accept('/')) r.end_time = Offset(167);
    if (!AtEnd()) Fail("unexpected '" + std::string(1, Peek()) + "'");
    return r;
  }

 private:
  bool AtEnd() const { return pos_ >= text_.size(); }
  char Peek() const { return AtEnd() ? '\0' : text_[pos_]; }
  bool Accept(char c) {
    if (Peek() != c) return false;
    ++pos_;
    return true;
  }
  void Expect(char c) {
    if (!Accept(c)) Fail(std::string("expected '") + c + "'");
  }
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(source_, location_,
                     "malformed POSIX TZ rule '" + std::string(text_) + "' at character " +
                         std::to_string(pos_ + 1) + ": " + what);
  }

  std::string Name() {
    std::string name;
    if (Accept('<')) {
      while (!AtEnd() && Peek() != '>') {
        const char c = text_[pos_++];
        if (!std::isalnum(static_cast<unsigned char>(c)) && c != '+' && c != '-') {
          Fail("bad character in a quoted zone abbreviation");
        }
        name += c;
      }
      Expect('>');
    } else {
      while (std::isalpha(static_cast<unsigned char>(Peek()))) name += text_[pos_++];
    }
    if (name.size() < 3) Fail("a zone abbreviation needs at least 3 characters");
    return name;
  }

  int Digits(int max_digits) {
    int value = 0, n = 0;
    while (n < max_digits && std::isdigit(static_cast<unsigned char>(Peek()))) {
      value = value * 10 + (text_[pos_++] - '0');
      ++n;
    }
    if (n == 0) Fail("expected a number");
    return value;
  }

  // [+-]hh[:mm[:ss]] in seconds; the POSIX sign convention (positive west of Greenwich) is the
  // caller's business.
  std::int64_t Offset(int max_hours) {
    int sign = 1;
    if (Accept('-')) {
      sign = -1;
    } else {
      Accept('+');
    }
    const int hours = Digits(3);
    int minutes = 0, seconds = 0;
    if (Accept(':')) {
      minutes = Digits(2);
      if (Accept(':')) seconds = Digits(2);
    }
    if (hours > max_hours || minutes > 59 || seconds > 59) Fail("time out of range");
    return sign * (hours * 3600LL + minutes * 60LL + seconds);
  }

  RuleDate Date() {
    RuleDate d;
    if (Accept('J')) {
      d.kind = RuleDate::Kind::kJulian1;
      d.day = Digits(3);
      if (d.day < 1 || d.day > 365) Fail("Jn needs 1 <= n <= 365");
    } else if (Accept('M')) {
      d.kind = RuleDate::Kind::kMonthWeekDay;
      d.month = Digits(2);
      Expect('.');
      d.week = Digits(1);
      Expect('.');
      d.day = Digits(1);
      if (d.month < 1 || d.month > 12 || d.week < 1 || d.week > 5 || d.day > 6) {
        Fail("Mm.w.d needs 1 <= m <= 12, 1 <= w <= 5, 0 <= d <= 6");
      }
    } else {
      d.kind = RuleDate::Kind::kJulian0;
      d.day = Digits(3);
      if (d.day > 365) Fail("n needs 0 <= n <= 365");
    }
    return d;
  }

  std::string_view text_;
  std::string source_, location_;
  std::size_t pos_ = 0;
};

// ---------------------------------------------------------------------------------------------
// TZif reader (RFC 8536).

class TzifReader {
 public:
  TzifReader(std::string_view bytes, std::string source, std::string location)
      : bytes_(bytes), source_(std::move(source)), location_(std::move(location)) {}

  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(source_, location_, "not a usable TZif time zone file: " + what);
  }
  std::string_view Take(std::size_t n) {
    if (bytes_.size() - pos_ < n) Fail("truncated");
    const std::string_view out = bytes_.substr(pos_, n);
    pos_ += n;
    return out;
  }
  std::uint64_t Unsigned(std::size_t width) {
    std::uint64_t v = 0;
    for (char c : Take(width)) v = (v << 8) | static_cast<unsigned char>(c);
    return v;
  }
  std::int64_t Signed(std::size_t width) {
    const std::uint64_t v = Unsigned(width);
    if (width == 4) return static_cast<std::int32_t>(static_cast<std::uint32_t>(v));
    return static_cast<std::int64_t>(v);
  }
  std::size_t remaining() const { return bytes_.size() - pos_; }
  const std::string& source() const { return source_; }
  const std::string& location() const { return location_; }

 private:
  std::string_view bytes_;
  std::string source_, location_;
  std::size_t pos_ = 0;
};

struct TzifCounts {
  char version = 0;
  std::uint64_t isut = 0, isstd = 0, leap = 0, time = 0, type = 0, chars = 0;
};

TzifCounts ReadHeader(TzifReader& in) {
  if (in.Take(4) != "TZif") in.Fail("no TZif magic");
  TzifCounts c;
  c.version = in.Take(1)[0];
  if (c.version != '\0' && (c.version < '2' || c.version > '4')) in.Fail("unknown version");
  in.Take(15);
  c.isut = in.Unsigned(4);
  c.isstd = in.Unsigned(4);
  c.leap = in.Unsigned(4);
  c.time = in.Unsigned(4);
  c.type = in.Unsigned(4);
  c.chars = in.Unsigned(4);
  if (c.type == 0 || c.type > 256 || c.chars == 0 || (c.isut != 0 && c.isut != c.type) ||
      (c.isstd != 0 && c.isstd != c.type) || c.time > 1000000 || c.chars > 65536) {
    in.Fail("inconsistent header counts");
  }
  if (c.leap != 0) in.Fail("it has leap seconds (a \"right/\" zone); use the zone without right/");
  return c;
}

std::uint64_t BlockSize(const TzifCounts& c, std::size_t time_width) {
  return c.time * time_width + c.time + c.type * 6 + c.chars + c.leap * (time_width + 4) + c.isstd +
         c.isut;
}

}  // namespace

struct TimeZone::Data {
  std::string name;
  std::vector<std::int64_t> transitions;  // UTC [s], strictly ascending
  std::vector<std::uint8_t> transition_types;
  std::vector<LocalType> types;   // types[0]: before the first transition
  std::optional<PosixRule> rule;  // after the last transition (or always, if there are none)

  const LocalType& RuleTypeAt(std::int64_t utc) const {
    if (!rule->has_dst) return rule->standard;
    // The last rule transition at or before `utc`, among those of the neighbouring years (a
    // transition of year Y may fall in Y - 1 or Y + 1 in UTC).
    const int year = YearOf(utc);
    std::optional<std::pair<std::int64_t, bool>> last;
    for (int y = year - 1; y <= year + 1; ++y) {
      for (const auto& t : RuleTransitions(*rule, y)) {
        if (t.first <= utc && (!last || t.first >= last->first)) last = t;
      }
    }
    return last && last->second ? rule->daylight : rule->standard;
  }

  const LocalType& TypeAt(std::int64_t utc) const {
    if (transitions.empty() || utc >= transitions.back()) {
      if (rule) return RuleTypeAt(utc);
      if (transitions.empty()) return types[0];
    }
    if (utc < transitions.front()) return types[0];
    const auto after = std::upper_bound(transitions.begin(), transitions.end(), utc);
    return types[transition_types[static_cast<std::size_t>(after - transitions.begin()) - 1]];
  }
};

TimeZone::TimeZone(std::shared_ptr<const Data> data) : data_(std::move(data)) {}

TimeZone TimeZone::Utc() {
  static const std::shared_ptr<const Data> utc = [] {
    auto d = std::make_shared<Data>();
    d->name = "UTC";
    d->types.push_back({0, false, "UTC"});
    return d;
  }();
  return TimeZone(utc);
}

TimeZone TimeZone::FromPosixRule(const std::string& name, const std::string& rule) {
  auto d = std::make_shared<Data>();
  d->name = name;
  d->rule = RuleParser(rule, "", "time zone " + name).Parse();
  for (const LocalType* t : {&d->rule->standard, &d->rule->daylight}) {
    if (std::abs(t->utoff) >= kMaxOffset) {
      throw InputError("", "time zone " + name, "UTC offset beyond 26 h in '" + rule + "'");
    }
  }
  d->types.push_back(d->rule->standard);
  return TimeZone(std::move(d));
}

TimeZone TimeZone::FromTzif(const std::string& name, std::string_view bytes,
                            const std::string& source, const std::string& location) {
  TzifReader in(bytes, source, location);
  TzifCounts c = ReadHeader(in);
  std::size_t time_width = 4;
  if (c.version != '\0') {
    // Version 2+: skip the 32-bit block; the second header and the 64-bit block follow.
    const std::uint64_t v1 = BlockSize(c, 4);
    if (v1 > in.remaining()) in.Fail("truncated");
    in.Take(static_cast<std::size_t>(v1));
    c = ReadHeader(in);
    time_width = 8;
  }
  if (BlockSize(c, time_width) > in.remaining()) in.Fail("truncated");

  auto d = std::make_shared<Data>();
  d->name = name;
  for (std::uint64_t k = 0; k < c.time; ++k) {
    d->transitions.push_back(in.Signed(time_width));
    if (k && d->transitions[k] <= d->transitions[k - 1]) in.Fail("transitions out of order");
  }
  for (std::uint64_t k = 0; k < c.time; ++k) {
    d->transition_types.push_back(static_cast<std::uint8_t>(in.Unsigned(1)));
    if (d->transition_types.back() >= c.type) in.Fail("a transition names a missing type");
  }
  std::vector<std::size_t> abbreviation_index;
  for (std::uint64_t k = 0; k < c.type; ++k) {
    LocalType t;
    t.utoff = in.Signed(4);
    t.is_dst = in.Unsigned(1) != 0;
    abbreviation_index.push_back(in.Unsigned(1));
    if (std::abs(t.utoff) >= kMaxOffset) in.Fail("a UTC offset beyond 26 h");
    d->types.push_back(t);
  }
  const std::string_view chars = in.Take(static_cast<std::size_t>(c.chars));
  for (std::size_t k = 0; k < d->types.size(); ++k) {
    const std::size_t at = abbreviation_index[k];
    const std::size_t nul = chars.find('\0', at);
    if (at >= chars.size() || nul == std::string_view::npos) in.Fail("bad abbreviation index");
    d->types[k].abbreviation = std::string(chars.substr(at, nul - at));
  }
  in.Take(static_cast<std::size_t>(c.isstd + c.isut));  // only for POSIX-rule emulation

  if (time_width == 8) {
    // The footer: "\n" POSIX-TZ-rule "\n"; an empty rule means none.
    if (in.Take(1) != "\n") in.Fail("no footer");
    std::string rule;
    for (char ch = in.Take(1)[0]; ch != '\n'; ch = in.Take(1)[0]) rule += ch;
    if (!rule.empty()) {
      d->rule = RuleParser(rule, source, location).Parse();
      if (std::abs(d->rule->standard.utoff) >= kMaxOffset ||
          std::abs(d->rule->daylight.utoff) >= kMaxOffset) {
        in.Fail("a UTC offset beyond 26 h in the footer");
      }
    }
  }
  return TimeZone(std::move(d));
}

TimeZone TimeZone::Load(const std::string& name, const std::string& source,
                        const std::string& location) {
  if (name == "UTC") return Utc();
  // A zone name is a relative path of letters, digits and _ + -; nothing that could leave the
  // zoneinfo directory.
  bool valid = !name.empty() && name.size() <= 255 && name.front() != '/' && name.back() != '/';
  for (char c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '/' && c != '_' && c != '+' &&
        c != '-') {
      valid = false;
    }
  }
  if (name.find("//") != std::string::npos || name.find("..") != std::string::npos) valid = false;
  if (!valid) {
    throw InputError(source, location,
                     "'" + name + "' is not an IANA time zone name (e.g. Europe/Berlin, UTC)");
  }
  const char* tzdir = std::getenv("TZDIR");
  const std::filesystem::path dir = tzdir && *tzdir ? tzdir : "/usr/share/zoneinfo";
  const std::filesystem::path path = dir / name;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(source, location,
                     "unknown time zone '" + name + "' (no file " + path.string() +
                         "; IANA names look like Europe/Berlin; is the tzdata package installed?)");
  }
  std::ifstream file(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  if (!file && !file.eof()) {
    throw InputError(source, location, "cannot read the time zone file " + path.string());
  }
  try {
    return FromTzif(name, bytes, source, location);
  } catch (const InputError& e) {
    throw InputError(source, location,
                     "time zone '" + name + "' (" + path.string() + "): " + e.problem());
  }
}

const std::string& TimeZone::name() const { return data_->name; }

std::int64_t TimeZone::OffsetAt(std::int64_t utc) const { return data_->TypeAt(utc).utoff; }

std::string TimeZone::AbbreviationAt(std::int64_t utc) const {
  return data_->TypeAt(utc).abbreviation;
}

bool TimeZone::NextTransition(std::int64_t utc, std::int64_t* at) const {
  const Data& d = *data_;
  const auto after = std::upper_bound(d.transitions.begin(), d.transitions.end(), utc);
  if (after != d.transitions.end()) {
    *at = *after;
    return true;
  }
  if (!d.rule || !d.rule->has_dst) return false;
  const int year = YearOf(utc);
  bool found = false;
  for (int y = year - 1; y <= year + 2; ++y) {
    for (const auto& t : RuleTransitions(*d.rule, y)) {
      if (t.first > utc && (!found || t.first < *at)) {
        *at = t.first;
        found = true;
      }
    }
  }
  return found;
}

std::int64_t TimeZone::FirstInstantAtOrAfter(std::int64_t local) const {
  // Walk the intervals of constant offset from an instant whose wall clock is surely before
  // `local` (|offset| < 26 h). In the interval [t, next) the wall clock u + offset rises, so the
  // first instant in it showing `local` or later is max(t, local - offset), if that lies in it.
  std::int64_t t = local - kMaxOffset - 1;
  for (int interval = 0; interval < 256; ++interval) {
    const std::int64_t candidate = std::max(t, local - OffsetAt(t));
    std::int64_t next = 0;
    if (!NextTransition(t, &next) || candidate < next) return candidate;
    t = next;
  }
  return local - OffsetAt(local);  // unreachable for any real zone (a few transitions a day)
}

}  // namespace epsqc::report
