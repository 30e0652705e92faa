#include "server/api/benchmark_cache.hpp"

#include <algorithm>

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

}  // namespace epsqc::api
