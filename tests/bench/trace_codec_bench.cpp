// Speed and size of the stored trace encodings (db/trace_codec.hpp) on a unit's trace of the
// paper profile as a station sends it: 4 channels (t, T_in, T_tb, theta_sw) at 1 kHz, the 10 s
// chirp (10 001 samples a channel) and the 2 s pulse, with the station noise (0.005 N*m on T_tb,
// 0.0005 rad on theta_sw) or without, every value printed with 7 significant digits and parsed
// back. Encodes and decodes every channel of the trace per iteration; bytes/s is raw samples (8
// bytes each) per second; counters: raw_bytes, encoded_bytes (the blobs of all 4 channels) and
// ratio = encoded/raw. Asserts nothing.
//
//   build/release/tests/bench/epsqc_trace_codec_bench

#include <benchmark/benchmark.h>

#include <charconv>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "db/trace_codec.hpp"
#include "tests/support/station_util.hpp"

namespace epsqc::db {
namespace {

using Blob = std::vector<unsigned char>;

// The value a station sends: printed with 7 significant digits, parsed back.
double BenchStationValue(double x) {
  char text[32];
  const auto printed = std::to_chars(text, text + sizeof text, x, std::chars_format::general, 7);
  double parsed = 0;
  std::from_chars(text, printed.ptr, parsed);
  return parsed;
}

const Trace& BenchTrace(const std::string& test, bool noisy) {
  static std::map<std::pair<std::string, bool>, Trace> cache;
  const auto key = std::pair{test, noisy};
  if (!cache.contains(key)) {
    testing::StationNoise noise;
    if (!noisy) noise = {0.0, 0.0};
    Trace trace =
        testing::SyntheticMeasurement(testing::Paper(), testing::Paper().model, test, 5, noise)
            .trace;
    for (std::vector<double>& column : trace.columns) {
      for (double& x : column) x = BenchStationValue(x);
    }
    cache[key] = std::move(trace);
  }
  return cache.at(key);
}

void SizeCounters(benchmark::State& state, const Trace& trace, const std::vector<Blob>& blobs) {
  double raw = 0, encoded = 0;
  for (std::size_t c = 0; c < trace.columns.size(); ++c) {
    raw += 8.0 * static_cast<double>(trace.columns[c].size());
    encoded += static_cast<double>(blobs[c].size());
  }
  state.counters["raw_bytes"] = raw;
  state.counters["encoded_bytes"] = encoded;
  state.counters["ratio"] = encoded / raw;
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * raw));
}

void BM_Encode(benchmark::State& state, SampleEncoding encoding, const std::string& test,
               bool noisy) {
  const Trace& trace = BenchTrace(test, noisy);
  std::vector<Blob> blobs(trace.columns.size());
  for (auto _ : state) {
    for (std::size_t c = 0; c < trace.columns.size(); ++c) {
      blobs[c] = EncodeSamples(trace.columns[c], encoding);
    }
    benchmark::DoNotOptimize(blobs.data());
  }
  SizeCounters(state, trace, blobs);
}

void BM_Decode(benchmark::State& state, SampleEncoding encoding, const std::string& test,
               bool noisy) {
  const Trace& trace = BenchTrace(test, noisy);
  std::vector<Blob> blobs;
  for (const std::vector<double>& column : trace.columns) {
    blobs.push_back(EncodeSamples(column, encoding));
  }
  for (auto _ : state) {
    for (std::size_t c = 0; c < blobs.size(); ++c) {
      std::vector<double> samples = DecodeSamples(blobs[c], encoding, trace.columns[c].size());
      benchmark::DoNotOptimize(samples.data());
    }
  }
  SizeCounters(state, trace, blobs);
}

constexpr auto kRaw = SampleEncoding::kFloat64Le;
constexpr auto kPacked = SampleEncoding::kShuffleDeflate;

BENCHMARK_CAPTURE(BM_Encode, f64le / chirp_station, kRaw, "chirp", true);
BENCHMARK_CAPTURE(BM_Encode, shuffle_deflate / chirp_station, kPacked, "chirp", true);
BENCHMARK_CAPTURE(BM_Decode, f64le / chirp_station, kRaw, "chirp", true);
BENCHMARK_CAPTURE(BM_Decode, shuffle_deflate / chirp_station, kPacked, "chirp", true);
BENCHMARK_CAPTURE(BM_Encode, shuffle_deflate / chirp_clean, kPacked, "chirp", false);
BENCHMARK_CAPTURE(BM_Decode, shuffle_deflate / chirp_clean, kPacked, "chirp", false);
BENCHMARK_CAPTURE(BM_Encode, shuffle_deflate / pulse_station, kPacked, "pulse", true);
BENCHMARK_CAPTURE(BM_Decode, shuffle_deflate / pulse_station, kPacked, "pulse", true);
BENCHMARK_CAPTURE(BM_Encode, shuffle_deflate / pulse_clean, kPacked, "pulse", false);
BENCHMARK_CAPTURE(BM_Decode, shuffle_deflate / pulse_clean, kPacked, "pulse", false);

}  // namespace
}  // namespace epsqc::db

BENCHMARK_MAIN();
