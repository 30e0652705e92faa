#pragma once
/// The probable causes of a *unit* (issue 28): when a submission completes the test plan of a
/// unit that fails, one screening over the last trace of each required test together (the pulse
/// and the chirp), so the unit gets one cause whatever test shows it best. Bounded by the
/// profile's cause-search work, with the daemon's wall-clock budget only as a guard that marks
/// the search partial. Runs on the submission's worker thread (the route is heavy).

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"
#include "db/store.hpp"

namespace epsqc::api {

/// The unit's causes as stored with it: `probable_causes` (an array, as a result's) and
/// `search` ({"measurements": [the other tests' measurement ids], "tests", "evaluations",
/// "partial", ...}; the store adds the current measurement's id).
struct UnitCauseSearch {
  nlohmann::json probable_causes = nlohmann::json::array();
  nlohmann::json search = nlohmann::json::object();
};

/// What the submission of `trace` (test `test` of `serial`, verdict `verdict`, measured at
/// `measured_at`) makes of its unit: nothing unless the unit fails and every required test of
/// `profile`'s plan has a result with it; then the search over the last result of each.
std::optional<UnitCauseSearch> SearchUnitCauses(db::Store& store, const Profile& profile,
                                                const std::string& serial,
                                                const std::string& test, Verdict verdict,
                                                db::Time measured_at, const Trace& trace,
                                                double guard_seconds);

}  // namespace epsqc::api
