#include "server/api/metrics.hpp"

#include <sstream>

namespace epsqc::api {
namespace {

// A label value escaped as the exposition format requires (backslash, quote, newline).
std::string Label(const std::string& value) {
  std::string out;
  for (char c : value) {
    if (c == '\\' || c == '"') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out;
}

std::string Number(double v) {
  std::ostringstream s;
  s.precision(9);
  s << v;
  return s.str();
}

}  // namespace

void Metrics::Histogram::Observe(double seconds) {
  std::size_t i = 0;
  while (i < kBuckets.size() && seconds > kBuckets[i]) ++i;
  if (i < kBuckets.size()) ++counts[i];
  ++count;
  sum += seconds;
}

void Metrics::ObserveRequest(const std::string& route, int status, double seconds) {
  std::lock_guard lock(mutex_);
  ++requests_[{route, status}];
  latency_[route].Observe(seconds);
}

void Metrics::CountVerdict(Verdict verdict) {
  std::lock_guard lock(mutex_);
  ++verdicts_[static_cast<std::size_t>(verdict)];
}

void Metrics::CountUnitVerdict(UnitVerdict verdict) {
  std::lock_guard lock(mutex_);
  ++unit_verdicts_[static_cast<std::size_t>(verdict)];
}

void Metrics::ObserveDatabase(const std::string& operation, double seconds) {
  std::lock_guard lock(mutex_);
  database_[operation].Observe(seconds);
}

void Metrics::ObserveBenchmark(bool cache_hit, double seconds) {
  std::lock_guard lock(mutex_);
  if (cache_hit) {
    ++benchmark_hits_;
  } else {
    benchmark_prepare_.Observe(seconds);
  }
}

void Metrics::SetBenchmarkCache(std::size_t bytes, std::size_t entries) {
  std::lock_guard lock(mutex_);
  benchmark_cache_bytes_ = bytes;
  benchmark_cache_entries_ = entries;
}

void Metrics::ObserveCauseSearch(double seconds, bool partial) {
  std::lock_guard lock(mutex_);
  cause_search_.Observe(seconds);
  if (partial) ++cause_search_partial_;
}

void Metrics::CountJob(const std::string& state) {
  std::lock_guard lock(mutex_);
  ++jobs_[state];
}

void Metrics::CountConnectionAtLimit(bool shed) {
  std::lock_guard lock(mutex_);
  ++(shed ? connections_shed_ : connections_refused_);
}

std::string Metrics::Exposition() const {
  std::lock_guard lock(mutex_);
  std::ostringstream out;
  auto histogram = [&](const std::string& name, const std::string& labels, const Histogram& h) {
    std::uint64_t cumulative = 0;
    const std::string sep = labels.empty() ? "" : ",";
    for (std::size_t i = 0; i < kBuckets.size(); ++i) {
      cumulative += h.counts[i];
      out << name << "_bucket{" << labels << sep << "le=\"" << Number(kBuckets[i]) << "\"} "
          << cumulative << "\n";
    }
    out << name << "_bucket{" << labels << sep << "le=\"+Inf\"} " << h.count << "\n";
    const std::string braces = labels.empty() ? "" : "{" + labels + "}";
    out << name << "_sum" << braces << " " << Number(h.sum) << "\n";
    out << name << "_count" << braces << " " << h.count << "\n";
  };

  out << "# HELP epsqc_http_requests_total HTTP requests answered, by route and status code.\n"
      << "# TYPE epsqc_http_requests_total counter\n";
  for (const auto& [key, n] : requests_) {
    out << "epsqc_http_requests_total{route=\"" << Label(key.first) << "\",status=\"" << key.second
        << "\"} " << n << "\n";
  }
  out << "# HELP epsqc_http_connections_shed_total Idle connections closed to make room for a "
         "new one at max_connections.\n"
      << "# TYPE epsqc_http_connections_shed_total counter\n"
      << "epsqc_http_connections_shed_total " << connections_shed_ << "\n"
      << "# HELP epsqc_http_connections_refused_total New connections refused (503 busy) at "
         "max_connections, every open one busy with a request.\n"
      << "# TYPE epsqc_http_connections_refused_total counter\n"
      << "epsqc_http_connections_refused_total " << connections_refused_ << "\n";
  out << "# HELP epsqc_http_request_duration_seconds Time from request read to response ready.\n"
      << "# TYPE epsqc_http_request_duration_seconds histogram\n";
  for (const auto& [route, h] : latency_) {
    histogram("epsqc_http_request_duration_seconds", "route=\"" + Label(route) + "\"", h);
  }
  out << "# HELP epsqc_verdicts_total Verdicts given to stations.\n"
      << "# TYPE epsqc_verdicts_total counter\n";
  for (std::size_t v = 0; v < verdicts_.size(); ++v) {
    out << "epsqc_verdicts_total{verdict=\"" << kVerdictNames[v] << "\"} " << verdicts_[v] << "\n";
  }
  out << "# HELP epsqc_unit_verdicts_total Units judged over their whole test plan, by unit "
         "verdict (a retest that re-decides a unit counts again).\n"
      << "# TYPE epsqc_unit_verdicts_total counter\n";
  for (std::size_t v = 0; v + 1 < unit_verdicts_.size(); ++v) {  // incomplete: never counted
    out << "epsqc_unit_verdicts_total{verdict=\"" << kUnitVerdictNames[v] << "\"} "
        << unit_verdicts_[v] << "\n";
  }
  out << "# HELP epsqc_db_duration_seconds Time spent in the database (SQLite or PostgreSQL), by "
         "operation.\n"
      << "# TYPE epsqc_db_duration_seconds histogram\n";
  for (const auto& [op, h] : database_) {
    histogram("epsqc_db_duration_seconds", "operation=\"" + Label(op) + "\"", h);
  }
  out << "# HELP epsqc_benchmark_prepare_seconds Time to simulate a benchmark not in the cache.\n"
      << "# TYPE epsqc_benchmark_prepare_seconds histogram\n";
  histogram("epsqc_benchmark_prepare_seconds", "", benchmark_prepare_);
  out << "# HELP epsqc_benchmark_cache_hits_total Submissions whose benchmark was cached.\n"
      << "# TYPE epsqc_benchmark_cache_hits_total counter\n"
      << "epsqc_benchmark_cache_hits_total " << benchmark_hits_ << "\n";
  out << "# HELP epsqc_benchmark_cache_bytes Samples of the prepared benchmarks kept.\n"
      << "# TYPE epsqc_benchmark_cache_bytes gauge\n"
      << "epsqc_benchmark_cache_bytes " << benchmark_cache_bytes_ << "\n"
      << "# HELP epsqc_benchmark_cache_entries Prepared benchmarks kept.\n"
      << "# TYPE epsqc_benchmark_cache_entries gauge\n"
      << "epsqc_benchmark_cache_entries " << benchmark_cache_entries_ << "\n";
  out << "# HELP epsqc_cause_search_seconds Probable-cause search of a failed unit.\n"
      << "# TYPE epsqc_cause_search_seconds histogram\n";
  histogram("epsqc_cause_search_seconds", "", cause_search_);
  out << "# HELP epsqc_cause_search_partial_total Cause searches cut short by their budget.\n"
      << "# TYPE epsqc_cause_search_partial_total counter\n"
      << "epsqc_cause_search_partial_total " << cause_search_partial_ << "\n";
  out << "# HELP epsqc_lab_jobs_total Lab jobs by the state they reached.\n"
      << "# TYPE epsqc_lab_jobs_total counter\n";
  for (const auto& [state, n] : jobs_) {
    out << "epsqc_lab_jobs_total{state=\"" << Label(state) << "\"} " << n << "\n";
  }
  return out.str();
}

}  // namespace epsqc::api
