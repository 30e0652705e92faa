#pragma once
/// Re-evaluation: stored measurements of a profile re-checked against a draft (a stored version
/// that need not be active, or a document not stored at all), to see how the verdicts would
/// change before the draft is activated. Nothing is stored. Up to kMaxReevaluated units, each
/// read from the store and checked, take minutes: it runs as a background job (LabJobs, kind
/// "reevaluate"), never inside a request.

#include <atomic>
#include <chrono>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/model/profile.hpp"
#include "db/store.hpp"

namespace epsqc::api {

/// Most measurements one re-evaluation takes (a filter matching more is refused).
inline constexpr std::size_t kMaxReevaluated = 5000;

struct ReevaluationInput {
  Profile draft;
  nlohmann::json draft_label;            ///< the stored version's number, or "document"
  std::vector<db::MeasurementRow> rows;  ///< the measurements to re-check, in time order
};

/// Re-checks every row's stored trace against the draft (verdicts and bands only: no
/// probable-cause search, ~1 s a failed unit) and returns
/// {"profile", "draft", "measurements", "stored": {"pass", "fail", "invalid"}, "with_draft":
/// {...}, "changed": [{"id", "serial", "test", "measured_at", "stored", "draft",
/// "first_violation"}], "violations_by_band": {"envelope:T_tb": 12, ...}}. Calls progress(done)
/// after each unit. Throws Cancelled once `cancel` is set, DeadlineExceeded at `deadline`
/// (saying how far it got), db::SqlError when the store fails.
nlohmann::json Reevaluate(const std::string& profile, const ReevaluationInput& input,
                          db::Store& store, std::chrono::steady_clock::time_point deadline,
                          const std::atomic<bool>& cancel,
                          const std::function<void(std::size_t done)>& progress);

}  // namespace epsqc::api
