#pragma once
/// Parsed profile versions and their prepared benchmarks, shared by every request. A profile
/// version is immutable, so its parse and its simulated benchmark response never go stale: the
/// cache is keyed by the version's id and only evicts by size (least recently used).

#include <chrono>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>

#include "core/eol/check.hpp"
#include "core/model/profile.hpp"
#include "db/store.hpp"

namespace epsqc::api {

class Metrics;

/// One profile version, parsed.
struct CachedVersion {
  db::ProfileVersion version;
  Profile profile;
};

class BenchmarkCache {
 public:
  /// `capacity`: parsed versions kept; `max_bytes`: samples of prepared benchmarks kept
  /// (least recently used evicted first; one larger than it is used once and not kept).
  explicit BenchmarkCache(Metrics& metrics, std::size_t capacity = 32,
                          std::size_t max_bytes = 256u * 1024 * 1024)
      : metrics_(metrics), capacity_(capacity), max_bytes_(max_bytes) {}

  /// [bytes] of the prepared benchmarks kept now.
  std::size_t bytes() const;

  /// The parsed version (parsing it on first use). Throws InputError if the stored document
  /// does not parse (a version stored by an older epsqc with another schema).
  std::shared_ptr<const CachedVersion> Version(const db::ProfileVersion& version);

  /// The prepared benchmark of `test` of a version on the sample grid `t` (simulating it on
  /// first use: ~2 ms for a 2 s pulse). Stations of one line sample on one grid, so a version
  /// and test usually have one entry. Only grids CheckTestGrid accepts for the test are
  /// prepared (GridMismatchError otherwise), so a station cannot fill the cache with others.
  std::shared_ptr<const Benchmark> Prepared(const CachedVersion& version, const std::string& test,
                                            const std::vector<double>& t,
                                            std::chrono::steady_clock::time_point deadline =
                                                std::chrono::steady_clock::time_point::max());

 private:
  struct BenchmarkKey {
    std::int64_t version_id;
    std::string test;
    std::uint64_t grid_hash;
    bool operator==(const BenchmarkKey&) const = default;
  };
  struct KeyHash {
    std::size_t operator()(const BenchmarkKey& k) const {
      return std::hash<std::int64_t>()(k.version_id) ^ (std::hash<std::string>()(k.test) << 1) ^
             (k.grid_hash << 2);
    }
  };
  std::list<BenchmarkKey> benchmark_order_;  // most recently used first
  std::unordered_map<BenchmarkKey, std::shared_ptr<const Benchmark>, KeyHash> benchmarks_;

  Metrics& metrics_;
  std::size_t capacity_;
  std::size_t max_bytes_;
  std::size_t bytes_ = 0;  // of the benchmarks in benchmarks_
  mutable std::mutex mutex_;
  std::list<std::int64_t> order_;  // most recently used first
  std::unordered_map<std::int64_t, std::shared_ptr<const CachedVersion>> versions_;
};

}  // namespace epsqc::api
