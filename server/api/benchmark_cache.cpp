#include "server/api/benchmark_cache.hpp"

#include <algorithm>
#include <chrono>

#include "server/api/metrics.hpp"

namespace epsqc::api {

std::shared_ptr<const CachedVersion> BenchmarkCache::Version(const db::ProfileVersion& version) {
  {
    std::lock_guard lock(mutex_);
    if (auto it = versions_.find(version.id); it != versions_.end()) {
      order_.remove(version.id);
      order_.push_front(version.id);
      return it->second;
    }
  }
  // Parse outside the lock: two requests may parse the same version once each, which is
  // harmless (the result is the same) and keeps a slow parse from blocking other versions.
  auto parsed = std::make_shared<CachedVersion>(CachedVersion{
      version, ParseProfile(version.Document(),
                            version.profile_name + " version " + std::to_string(version.version))});
  std::lock_guard lock(mutex_);
  versions_[version.id] = parsed;
  order_.remove(version.id);
  order_.push_front(version.id);
  while (order_.size() > capacity_) {
    versions_.erase(order_.back());
    order_.pop_back();
  }
  return parsed;
}

std::shared_ptr<const Benchmark> BenchmarkCache::Prepared(
    const CachedVersion& version, const std::string& test, const std::vector<double>& t,
    std::chrono::steady_clock::time_point deadline) {
  const BenchmarkKey key{version.version.id, test, SampleGridHash(t)};
  const auto start = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(mutex_);
    if (auto it = benchmarks_.find(key); it != benchmarks_.end() && it->second->MatchesGrid(t)) {
      benchmark_order_.remove(key);
      benchmark_order_.push_front(key);
      metrics_.ObserveBenchmark(true, 0);
      return it->second;
    }
  }
  // Simulated outside the lock (a few ms): other versions and tests are not held up; two
  // requests that miss at once both simulate, with the same result.
  auto prepared = PrepareBenchmark(
      version.profile, test, t,
      version.version.profile_name + " version " + std::to_string(version.version.version),
      deadline);
  metrics_.ObserveBenchmark(
      false, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  std::lock_guard lock(mutex_);
  const std::size_t size = prepared->Bytes();
  if (size > max_bytes_) return prepared;  // used for this request only
  if (auto it = benchmarks_.find(key); it != benchmarks_.end()) {
    bytes_ -= it->second->Bytes();  // a concurrent miss stored it first, or another grid
    benchmark_order_.remove(key);
  }
  benchmarks_[key] = prepared;
  bytes_ += size;
  benchmark_order_.push_front(key);
  while (bytes_ > max_bytes_ || benchmark_order_.size() > 4 * capacity_) {
    const auto last = benchmarks_.find(benchmark_order_.back());
    bytes_ -= last->second->Bytes();
    benchmarks_.erase(last);
    benchmark_order_.pop_back();
  }
  metrics_.SetBenchmarkCache(bytes_, benchmarks_.size());
  return prepared;
}

std::size_t BenchmarkCache::bytes() const {
  std::lock_guard lock(mutex_);
  return bytes_;
}

}  // namespace epsqc::api
