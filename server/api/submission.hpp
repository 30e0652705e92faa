#pragma once
/// A station's submission (`POST /api/v1/measurements`), read from JSON or CSV into a Trace in
/// SI units with its metadata. Pure: no database, no clock; every problem is an ApiError naming
/// the field (JSON) or the line and column (CSV).
///
/// JSON (interface.md):
///   {"serial", "station", "profile", "test", "measured_at", "idempotency_key", "line",
///    "channels": {"t": [...], "T_in": [...], ...}, "units": {"theta_sw": "deg"}}
/// CSV: the trace file of interface.md with the same keys as `# key: value` lines.

#include <optional>
#include <string>

#include "core/trace/trace.hpp"
#include "db/store.hpp"
#include "server/api/http_types.hpp"

namespace epsqc::api {

struct Submission {
  std::string serial, station, line, profile, test;
  std::optional<db::Time> measured_at;  ///< nothing: the time it was received
  std::optional<std::string> idempotency_key;
  Trace trace;  ///< SI; metadata test, serial, station, profile (and line) set
};

/// Reads a submission. 415 for a content type other than JSON or CSV, 400 for a JSON body that
/// does not parse (with the offset), 422 for a CSV problem (with its line and column) and for a
/// well-formed but invalid trace: a missing or non-string field, ragged channels, a non-number or
/// non-finite sample, t not strictly increasing, an unknown channel or unit.
Submission ParseSubmission(const Request& request);

/// The line a station belongs to when the submission names none: the part of the station name
/// before its first '-' ("L1-EOL-03" -> "L1"); the whole name if it has no '-'.
std::string LineOfStation(const std::string& station);

}  // namespace epsqc::api
