#pragma once
/// Parsed profile versions and their prepared benchmarks, shared by every request. A profile
/// version is immutable, so its parse and its simulated benchmark response never go stale: the
/// cache is keyed by the version's id and only evicts by size (least recently used).

#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>

#include "core/profile.hpp"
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
  explicit BenchmarkCache(Metrics& metrics, std::size_t capacity = 32)
      : metrics_(metrics), capacity_(capacity) {}

  /// The parsed version (parsing it on first use). Throws InputError if the stored document
  /// does not parse (a version stored by an older epsqc with another schema).
  std::shared_ptr<const CachedVersion> Version(const db::ProfileVersion& version);

 private:
  Metrics& metrics_;
  std::size_t capacity_;
  std::mutex mutex_;
  std::list<std::int64_t> order_;  // most recently used first
  std::unordered_map<std::int64_t, std::shared_ptr<const CachedVersion>> versions_;
};

}  // namespace epsqc::api
