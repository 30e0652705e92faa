#pragma once
/// The daemon's counters for `GET /metrics` (Prometheus text exposition format 0.0.4): requests
/// and their latency by route, verdicts, database time, lab jobs. Thread-safe; each observation
/// takes one short lock (a few hundred per second, far from contention).

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>

#include "core/eol/unit_verdict.hpp"

#include "core/eol/verdict.hpp"

namespace epsqc::api {

class Metrics {
 public:
  /// A finished request: its route pattern ("POST /api/v1/measurements"; "unmatched" for a
  /// path no route knows), status code and latency [s].
  void ObserveRequest(const std::string& route, int status, double seconds);
  /// A verdict given to a station.
  void CountVerdict(Verdict verdict);
  /// A unit judged over its whole plan by a submission (the one that completed or re-decided
  /// it: every required test has a result), by its unit verdict.
  void CountUnitVerdict(UnitVerdict verdict);
  /// Time spent in the database for one operation ("record_measurement", ...) [s].
  void ObserveDatabase(const std::string& operation, double seconds);
  /// Time to prepare a benchmark (simulate the profile's test) [s], and cache hits.
  void ObserveBenchmark(bool cache_hit, double seconds);
  /// The benchmark cache's size now: [bytes] of samples and prepared benchmarks.
  void SetBenchmarkCache(std::size_t bytes, std::size_t entries);
  /// The probable-cause search of a failed unit: its time [s] and whether its budget cut it
  /// short (then the causes come from the candidates it reached).
  void ObserveCauseSearch(double seconds, bool partial);
  /// A lab job changed state ("queued", "running", "done", "failed").
  void CountJob(const std::string& state);
  /// A connection over `max_connections`: an idle one was closed to make room for it (`shed`),
  /// or it was refused with 503.
  void CountConnectionAtLimit(bool shed);

  /// Everything in the Prometheus text format.
  std::string Exposition() const;

  /// Upper bounds [s] of the latency histogram buckets (then +Inf).
  static constexpr std::array<double, 14> kBuckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};

 private:
  struct Histogram {
    std::array<std::uint64_t, kBuckets.size()> counts{};  // non-cumulative, per bucket
    std::uint64_t count = 0;
    double sum = 0;
    void Observe(double seconds);
  };
  mutable std::mutex mutex_;
  std::map<std::pair<std::string, int>, std::uint64_t> requests_;  // (route, status)
  std::map<std::string, Histogram> latency_;                       // by route
  std::array<std::uint64_t, kVerdictNames.size()> verdicts_{};     // by Verdict
  std::array<std::uint64_t, kUnitVerdictNames.size()> unit_verdicts_{};  // by UnitVerdict
  std::map<std::string, Histogram> database_;
  Histogram benchmark_prepare_;
  std::uint64_t benchmark_hits_ = 0;
  std::size_t benchmark_cache_bytes_ = 0, benchmark_cache_entries_ = 0;
  std::map<std::string, std::uint64_t> jobs_;
  Histogram cause_search_;
  std::uint64_t cause_search_partial_ = 0;
  std::uint64_t connections_shed_ = 0, connections_refused_ = 0;
};

}  // namespace epsqc::api
