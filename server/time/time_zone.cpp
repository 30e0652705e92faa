#include "server/time/time_zone.hpp"

#include <algorithm>

#include "core/common/error.hpp"
#include "server/time/zone_rules.hpp"

namespace epsqc::times {
namespace {

// RFC 8536 §3.2: a UTC offset SHOULD lie in -89999..93599 s. The wall clock of an instant is
// therefore never more than 26 h from UTC, which bounds the search in FirstInstantAtOrAfter.
constexpr std::int64_t kMaxOffset = 26 * 3600;  // [s]

// A name quoted in a message: at most 64 characters, so a hostile config stays one line.
std::string Quoted(const std::string& name) {
  return "'" + (name.size() > 64 ? name.substr(0, 64) + "..." : name) + "'";
}

}  // namespace

TimeZone::TimeZone(std::string name, std::shared_ptr<const detail::ZoneRules> rules)
    : name_(std::move(name)), rules_(std::move(rules)) {}

TimeZone TimeZone::Utc() { return TimeZone("UTC", nullptr); }

TimeZone TimeZone::Load(const std::string& name, const std::string& source,
                        const std::string& location) {
  if (name == "UTC") return Utc();
  try {
    return TimeZone(name, detail::LoadSystemZone(name));
  } catch (const detail::UnknownZone&) {
    throw InputError(source, location,
                     "unknown time zone " + Quoted(name) +
                         " (IANA names look like Europe/Berlin; the zones are the system's, "
                         "/usr/share/zoneinfo: is the tzdata package installed?)");
  } catch (const detail::UnusableZone& e) {
    throw InputError(source, location,
                     "time zone " + Quoted(name) + " is not a usable TZif file: " + e.what());
  }
}

TimeZone TimeZone::FromPosixRule(const std::string& name, const std::string& rule) {
  try {
    return TimeZone(name, detail::PosixZone(rule));
  } catch (const std::exception& e) {
    throw InputError("", "", "'" + rule + "' is not a POSIX TZ rule: " + e.what());
  }
}

std::int64_t TimeZone::OffsetAt(std::int64_t utc) const {
  return rules_ ? rules_->At(utc).offset : 0;
}

std::string TimeZone::AbbreviationAt(std::int64_t utc) const {
  return rules_ ? rules_->At(utc).abbreviation : "UTC";
}

std::int64_t TimeZone::FirstInstantAtOrAfter(std::int64_t local) const {
  if (!rules_) return local;
  // Walk the periods of constant offset from an instant whose wall clock is surely before
  // `local` (|offset| < 26 h). In a period [begin, end) the wall clock u + offset rises with u,
  // so the first instant in it showing `local` or later is max(t, local - offset), if that
  // lies before its end; otherwise the next period starts at its end.
  std::int64_t t = local - kMaxOffset - 1;
  for (int period = 0; period < 256; ++period) {
    const detail::Period p = rules_->At(t);
    const std::int64_t candidate = std::max(t, local - p.offset);
    if (candidate < p.end || p.end <= t) return candidate;
    t = p.end;
  }
  return local - OffsetAt(local);  // unreachable for any real zone (a few transitions a day)
}

}  // namespace epsqc::times
