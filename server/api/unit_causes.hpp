#pragma once
/// The probable causes of a *unit* (issue 28), as the daemon searches them: when a submission
/// completes the test plan of a unit that fails, one search over the last trace of each
/// required test together (core/eol/unit_causes.hpp, FindUnitCauses: the pulse and the chirp),
/// so the unit gets one cause whatever test shows it best. Bounded by the profile's work
/// (`probable_causes.max_evaluations`), the daemon's `cause_budget` only its wall-clock guard.
/// Runs on the submission's worker thread (the route is heavy).

#include <chrono>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/trace/trace.hpp"
#include "db/store.hpp"
#include "server/api/benchmark_cache.hpp"

namespace epsqc::api {

/// The unit's causes as stored with it: `probable_causes` (an array, as a result's) and
/// `search` (FindUnitCauses' probable_cause_search, with `measurements`: the other tests'
/// measurement ids; the store adds the current one's).
struct UnitCauseSearch {
  nlohmann::json probable_causes = nlohmann::json::array();
  nlohmann::json search = nlohmann::json::object();
};

/// What the submission of `trace` (test `test` of `serial`, verdict `verdict`, measured at
/// `measured_at`, checked against `version`) makes of its unit: nothing unless the unit fails
/// and every required test of the version's plan has a result with it (the others' last
/// results read from `store`); then the search over the last trace of each.
std::optional<UnitCauseSearch> SearchUnitCauses(db::Store& store, BenchmarkCache& benchmarks,
                                                const CachedVersion& version,
                                                const std::string& serial, const std::string& test,
                                                Verdict verdict, db::Time measured_at,
                                                const Trace& trace, double guard_seconds,
                                                std::chrono::steady_clock::time_point deadline);

}  // namespace epsqc::api
