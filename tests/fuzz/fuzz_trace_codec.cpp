// The stored trace decoder (db/trace_codec.cpp, DecodeSamples) on arbitrary blobs: the samples
// or CorruptSamplesError, nothing else, and never more memory than the count allows.
// Input: byte 0 picks the encoding (low bit: 0 f64le, 1 f64le-shuffle-deflate), bytes 1-2 the
// expected sample count (uint16 little-endian), the rest is the blob.
#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "db/trace_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  const auto encoding = (data[0] & 1) != 0 ? epsqc::db::SampleEncoding::kShuffleDeflate
                                           : epsqc::db::SampleEncoding::kFloat64Le;
  const std::size_t expected_count = std::size_t{data[1]} | std::size_t{data[2]} << 8;
  const std::span<const unsigned char> blob(data + 3, size - 3);
  try {
    const std::vector<double> samples = epsqc::db::DecodeSamples(blob, encoding, expected_count);
    if (samples.size() != expected_count) __builtin_trap();
    // What decodes is a trace the encoder writes back to the same bits.
    const std::vector<double> again = epsqc::db::DecodeSamples(
        epsqc::db::EncodeSamples(samples, encoding), encoding, expected_count);
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (std::bit_cast<std::uint64_t>(samples[i]) != std::bit_cast<std::uint64_t>(again[i])) {
        __builtin_trap();
      }
    }
    // f64le has one blob per trace: the same bytes.
    if (encoding == epsqc::db::SampleEncoding::kFloat64Le &&
        epsqc::db::EncodeSamples(samples, encoding) !=
            std::vector<unsigned char>(blob.begin(), blob.end())) {
      __builtin_trap();
    }
  } catch (const epsqc::db::CorruptSamplesError&) {
  }
  return 0;
}
