// Compiled as C++17: see zone_rules.hpp.
#include "server/time/zone_rules.hpp"

#include <date/ptz.h>
#include <date/tz.h>

#include <algorithm>
#include <fstream>
#include <iterator>

namespace epsqc::times::detail {
namespace {

// Where date's OS-tzdb reader finds the zones on Linux (its discover_tz_dir(), no $TZDIR).
constexpr const char* kZoneDirectory = "/usr/share/zoneinfo";

std::int64_t Seconds(date::sys_seconds t) { return t.time_since_epoch().count(); }

// date's calendar arithmetic works on years of +-32767; +-9999 years is far beyond any shift.
date::sys_seconds Clamped(std::int64_t utc) {
  constexpr std::int64_t kLimit = 9999LL * 31556952;  // [s], 9999 mean Gregorian years
  return date::sys_seconds{std::chrono::seconds{std::clamp(utc, -kLimit, kLimit)}};
}

Period FromInfo(const date::sys_info& info) {
  return {Seconds(info.begin), Seconds(info.end), info.offset.count(), info.abbrev};
}

// The end that date's reader gives the period after a zone's last explicit transition.
std::int64_t Forever() { return Seconds(date::sys_days(date::year::max() / date::December / 31)); }

class PosixRules final : public ZoneRules {
 public:
  explicit PosixRules(const std::string& rule) : zone_(rule) {}
  Period At(std::int64_t utc) const override { return FromInfo(zone_.get_info(Clamped(utc))); }

 private:
  Posix::time_zone zone_;
};

class SystemZone final : public ZoneRules {
 public:
  SystemZone(const date::time_zone* zone, std::shared_ptr<const ZoneRules> tail)
      : zone_(zone), tail_(std::move(tail)), forever_(Forever()) {}

  Period At(std::int64_t utc) const override {
    const date::sys_info info = zone_->get_info(Clamped(utc));
    if (!tail_ || Seconds(info.end) < forever_) return FromInfo(info);
    // Past the last explicit transition the footer's rule is in force (RFC 8536 §3.3).
    Period p = tail_->At(utc);
    p.begin = std::max(p.begin, Seconds(info.begin));
    return p;
  }

 private:
  const date::time_zone* zone_;  // owned by date's database, which lives as long as the process
  std::shared_ptr<const ZoneRules> tail_;
  std::int64_t forever_;
};

// The POSIX rule in the footer of a version 2+ TZif file (RFC 8536 §3.3: its last line), or ""
// if it has none. A zone file is a few kB; anything over 1 MiB is not one.
std::string Footer(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes;
  char chunk[4096];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    bytes.append(chunk, static_cast<std::size_t>(in.gcount()));
    if (bytes.size() > (1u << 20)) return "";
  }
  if (bytes.size() < 6 || bytes.compare(0, 4, "TZif") != 0 || bytes[4] < '2') return "";
  if (bytes.back() != '\n') return "";
  const std::size_t start = bytes.rfind('\n', bytes.size() - 2);
  if (start == std::string::npos) return "";
  return bytes.substr(start + 1, bytes.size() - start - 2);
}

}  // namespace

std::shared_ptr<const ZoneRules> LoadSystemZone(const std::string& name) {
  const date::time_zone* zone = nullptr;
  try {
    zone = date::locate_zone(name);
  } catch (const std::exception& e) {
    throw UnknownZone(e.what());
  }
  std::shared_ptr<const ZoneRules> tail;
  try {
    zone->get_info(date::sys_seconds{});  // date reads the file on first use: do it now
    // `name` is one date found in its database, so the path stays inside the zone directory.
    const std::string rule = Footer(std::string(kZoneDirectory) + "/" + name);
    if (!rule.empty()) tail = std::make_shared<PosixRules>(rule);
  } catch (const std::exception& e) {
    throw UnusableZone(e.what());
  }
  return std::make_shared<SystemZone>(zone, std::move(tail));
}

std::shared_ptr<const ZoneRules> PosixZone(const std::string& rule) {
  return std::make_shared<PosixRules>(rule);
}

}  // namespace epsqc::times::detail
