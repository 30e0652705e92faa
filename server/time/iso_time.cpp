#include "server/time/iso_time.hpp"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <cstdlib>

namespace epsqc::times {
namespace {

namespace chr = std::chrono;

constexpr std::int64_t kDaySeconds = 86400;

// `value` in at least `width` characters, zero-padded after the sign (printf's %0*d).
void AppendPadded(std::string& out, std::int64_t value, int width) {
  char digits[24];
  const auto [end, ec] = std::to_chars(digits, digits + sizeof digits, value < 0 ? -value : value);
  (void)ec;  // 24 characters hold any int64
  const int count = static_cast<int>(end - digits) + (value < 0 ? 1 : 0);
  if (value < 0) out += '-';
  out.append(static_cast<std::size_t>(std::max(0, width - count)), '0');
  out.append(digits, end);
}

void AppendDate(std::string& out, chr::year_month_day ymd) {
  AppendPadded(out, static_cast<int>(ymd.year()), 4);
  out += '-';
  AppendPadded(out, static_cast<unsigned>(ymd.month()), 2);
  out += '-';
  AppendPadded(out, static_cast<unsigned>(ymd.day()), 2);
}

// The civil fields of `seconds` since 1970-01-01T00:00 (on the UTC or a local wall clock) and
// `ms` (0..999): "2026-12-14T06:00:00", ".mmm" after it if `with_ms`.
std::string CivilText(std::int64_t seconds, std::int64_t ms, bool with_ms) {
  const std::int64_t days = FloorDiv(seconds, kDaySeconds);
  const std::int64_t second_of_day = seconds - days * kDaySeconds;
  std::string out;
  out.reserve(32);
  AppendDate(out, chr::year_month_day{chr::sys_days{chr::days{days}}});
  out += 'T';
  AppendPadded(out, second_of_day / 3600, 2);
  out += ':';
  AppendPadded(out, second_of_day / 60 % 60, 2);
  out += ':';
  AppendPadded(out, second_of_day % 60, 2);
  if (with_ms) {
    out += '.';
    AppendPadded(out, ms, 3);
  }
  return out;
}

std::int64_t Ms(Instant t) { return t.time_since_epoch().count(); }

}  // namespace

std::string FormatDate(chr::year_month_day date) {
  std::string out;
  AppendDate(out, date);
  return out;
}

std::string FormatIsoUtc(Instant t, Millis millis) {
  const std::int64_t ms = Ms(t);
  const std::int64_t s = FloorDiv(ms, 1000);
  const std::int64_t fraction = ms - s * 1000;
  return CivilText(s, fraction, millis == Millis::kAlways || fraction != 0) + "Z";
}

std::string FormatIsoLocal(const TimeZone& zone, Instant t) {
  const std::int64_t ms = Ms(t);
  const std::int64_t s = FloorDiv(ms, 1000);
  const std::int64_t offset = zone.OffsetAt(s);
  const std::int64_t magnitude = std::abs(offset);
  std::string out = CivilText(s + offset, ms - s * 1000, ms - s * 1000 != 0);
  out += offset < 0 ? '-' : '+';
  AppendPadded(out, magnitude / 3600, 2);
  out += ':';
  AppendPadded(out, magnitude / 60 % 60, 2);
  if (magnitude % 60 != 0) {  // local mean time before ~1900
    out += ':';
    AppendPadded(out, magnitude % 60, 2);
  }
  return out;
}

std::optional<Instant> ParseIsoTime(std::string_view s) {
  auto digits = [&](std::size_t pos, std::size_t n, int& out) {
    if (pos + n > s.size()) return false;
    out = 0;
    for (std::size_t i = pos; i < pos + n; ++i) {
      if (s[i] < '0' || s[i] > '9') return false;
      out = out * 10 + (s[i] - '0');
    }
    return true;
  };
  int Y, M, D, h, m, sec;
  if (!digits(0, 4, Y) || s.size() < 19 || s[4] != '-' || !digits(5, 2, M) || s[7] != '-' ||
      !digits(8, 2, D) || (s[10] != 'T' && s[10] != ' ') || !digits(11, 2, h) || s[13] != ':' ||
      !digits(14, 2, m) || s[16] != ':' || !digits(17, 2, sec)) {
    return std::nullopt;
  }
  const chr::year_month_day ymd{chr::year{Y}, chr::month{static_cast<unsigned>(M)},
                                chr::day{static_cast<unsigned>(D)}};
  if (!ymd.ok() || h > 23 || m > 59 || sec > 60) return std::nullopt;
  std::size_t pos = 19;
  long ms = 0;
  if (pos < s.size() && s[pos] == '.') {
    ++pos;
    int scale = 100, count = 0;
    while (pos < s.size() && s[pos] >= '0' && s[pos] <= '9') {
      if (scale > 0) ms += (s[pos] - '0') * scale;
      scale /= 10;
      ++pos;
      ++count;
    }
    if (count == 0) return std::nullopt;
  }
  long offset_minutes = 0;
  if (pos < s.size() && (s[pos] == 'Z' || s[pos] == 'z')) {
    ++pos;
  } else if (pos < s.size() && (s[pos] == '+' || s[pos] == '-')) {
    int oh, om;
    const int sign = s[pos] == '-' ? -1 : 1;
    if (!digits(pos + 1, 2, oh) || pos + 3 >= s.size() || s[pos + 3] != ':' ||
        !digits(pos + 4, 2, om) || oh > 23 || om > 59) {
      return std::nullopt;
    }
    offset_minutes = sign * (oh * 60 + om);
    pos += 6;
  } else {
    return std::nullopt;  // a time without a zone is ambiguous on a plant network
  }
  if (pos != s.size()) return std::nullopt;
  const auto t = chr::sys_days{ymd} + chr::hours{h} + chr::minutes{m} + chr::seconds{sec} +
                 chr::milliseconds{ms} - chr::minutes{offset_minutes};
  return chr::time_point_cast<chr::milliseconds>(t);
}

}  // namespace epsqc::times
