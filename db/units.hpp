#pragma once
/// Units (table `units`, schema version 6): each serial's unit verdict over the test plan
/// (core/eol/unit_verdict.hpp), kept up to date in the transaction that stores each of its
/// results, with the unit's probable causes (from all its tests' traces) when they were
/// searched. The verdict is always the one JudgeUnit gives over the stored results: this table
/// is what the units search filters on and what the unit page reads, never a second definition.

#include <chrono>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/eol/unit_verdict.hpp"
#include "db/database.hpp"

namespace epsqc::db {

/// As store.hpp: UTC to the millisecond.
using Time = std::chrono::sys_time<std::chrono::milliseconds>;

/// A serial's results judged over its plan.
struct JudgedUnit {
  std::string serial;
  UnitJudgement judgement;
  /// The plan is the one of the profile version of the unit's most recently stored result (the
  /// version it was last checked against).
  std::vector<std::string> plan;
  std::int64_t plan_version_id = 0;
  std::int64_t last_measurement_id = 0;  ///< its most recently stored measurement
};

/// A unit as stored.
struct UnitRecord {
  JudgedUnit unit;
  Time updated_at{};
  /// The unit's probable causes (core/eol/unit_causes.hpp), from the last result of each
  /// required test together, searched when the last of them came in and the unit failed; an
  /// empty array when none was searched or none found (see cause_search).
  nlohmann::json probable_causes = nlohmann::json::array();
  /// How that search went ({"measurements": [ids], "evaluations", "partial", ...}), or null when
  /// none ran for the unit's current results.
  nlohmann::json cause_search = nullptr;
};

namespace units {

/// The test plan of a stored profile version (its document's `test_plan`, or every test).
std::vector<std::string> PlanOfVersion(Database& db, std::int64_t version_id);

/// Judges `serial` over its stored results. `pending`, if given, is the verdict of a measurement
/// stored in this transaction whose result is not written yet. Nothing if the serial has none.
std::optional<JudgedUnit> Judge(Database& db, const std::string& serial,
                                std::optional<std::pair<std::int64_t, Verdict>> pending = {});

/// Writes the unit's row (insert or replace), with its causes (an array) and how they were
/// searched (null: none).
void Write(Database& db, const JudgedUnit& unit, Time at, const nlohmann::json& probable_causes,
           const nlohmann::json& cause_search);

/// The unit's row, if it has one.
std::optional<UnitRecord> Read(Database& db, const std::string& serial);

/// Fills `units` from the stored results (the migration to version 6); each serial once, as of
/// its last received measurement.
void Backfill(Database& db);

}  // namespace units
}  // namespace epsqc::db
