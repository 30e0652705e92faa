#include "db/trace_codec.hpp"

#define ZLIB_CONST  // next_in is const Bytef*: the input is never written
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>

namespace epsqc::db {
namespace {

constexpr std::string_view kFloat64LeName = "f64le";
constexpr std::string_view kShuffleDeflateName = "f64le-shuffle-deflate";

// kShuffleDeflate's header: 1 byte version, then the sample count as uint64 little-endian.
constexpr unsigned char kShuffleDeflateVersion = 1;
constexpr std::size_t kShuffleDeflateHeaderSize = 1 + 8;
// zlib level 6 (zlib's default), measured on station traces (db/README.md "Trace encoding"):
// level 1 leaves them ~1 % larger, 9 makes them no smaller and encodes ~25 % slower.
constexpr int kShuffleDeflateLevel = 6;
// Deflate's largest expansion: a 258-byte match takes at least 2 bits (a 1-bit length code
// and a 1-bit distance code), so one compressed byte inflates to at most 4 * 258 = 1032 bytes
// (RFC 1951; zlib's FAQ). A blob of L bytes can hold no more than 1032 * L bytes of samples.
constexpr std::size_t kDeflateMaxRatio = 1032;
// zlib counts in uInt (32 bits): larger buffers go through it in pieces of this size.
constexpr std::size_t kZlibChunk = std::size_t{1} << 30;

[[noreturn]] void ThrowCorrupt(std::string_view encoding, const std::string& what) {
  throw CorruptSamplesError(std::string(encoding) + " samples: " + what);
}

std::uint64_t CodecLoadLe64(const unsigned char* p) {
  std::uint64_t v = 0;
  for (int b = 0; b < 8; ++b) v |= std::uint64_t{p[b]} << (8 * b);
  return v;
}

void CodecStoreLe64(std::uint64_t v, unsigned char* p) {
  for (int b = 0; b < 8; ++b) p[b] = static_cast<unsigned char>(v >> (8 * b));
}

// Lets zlib see the next piece of [*next, *next + *left) in (zlib_next, zlib_avail) when it
// has consumed the previous one.
template <typename Byte>
void FeedZlib(Byte*& next, std::size_t& left, Byte*& zlib_next, uInt& zlib_avail) {
  if (zlib_avail != 0 || left == 0) return;
  const std::size_t piece = std::min(left, kZlibChunk);
  zlib_next = next;
  zlib_avail = static_cast<uInt>(piece);
  next += piece;
  left -= piece;
}

// --- f64le --------------------------------------------------------------------------------

std::vector<unsigned char> EncodeFloat64Le(std::span<const double> samples) {
  std::vector<unsigned char> bytes(samples.size() * 8);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    CodecStoreLe64(std::bit_cast<std::uint64_t>(samples[i]), &bytes[8 * i]);
  }
  return bytes;
}

std::vector<double> DecodeFloat64Le(std::span<const unsigned char> bytes,
                                    std::size_t expected_count) {
  if (bytes.size() % 8 != 0) {
    ThrowCorrupt(kFloat64LeName,
                 std::to_string(bytes.size()) + " bytes is not a whole number of 8-byte samples");
  }
  if (bytes.size() / 8 != expected_count) {
    ThrowCorrupt(kFloat64LeName, "the blob holds " + std::to_string(bytes.size() / 8) +
                                     " samples, " + std::to_string(expected_count) + " expected");
  }
  std::vector<double> samples(expected_count);
  for (std::size_t i = 0; i < expected_count; ++i) {
    samples[i] = std::bit_cast<double>(CodecLoadLe64(&bytes[8 * i]));
  }
  return samples;
}

// --- f64le-shuffle-deflate ----------------------------------------------------------------
// Filter: the bit pattern of each sample as a 64-bit integer minus the previous one's (the
// first minus 0), wrapping, zigzagged (d >= 0 -> 2d, d < 0 -> -2d - 1) so that a small step
// down is as small as a step up. Neighbouring samples share sign, exponent and leading mantissa
// bits, so the high bytes of the steps are mostly 0, and a uniform grid (t) has one step.
// Shuffle: byte b of step i goes to b * n + i, so those zeros (and the slowly changing middle
// bytes) form long runs that deflate codes in a few bits each.
// (Measured against XOR with the previous sample and a plain delta: db/README.md.)

std::uint64_t ZigzagStep(std::uint64_t bits, std::uint64_t previous) {
  const std::uint64_t d = bits - previous;  // mod 2^64
  // (d << 1) XOR (all ones if d is negative as int64): 0, -1, 1, -2, ... -> 0, 1, 2, 3, ...
  return (d << 1) ^ (std::uint64_t{0} - (d >> 63));
}

std::uint64_t UnzigzagStep(std::uint64_t step, std::uint64_t previous) {
  const std::uint64_t d = (step >> 1) ^ (std::uint64_t{0} - (step & 1));
  return previous + d;  // mod 2^64
}

std::vector<unsigned char> DeltaShuffle(std::span<const double> samples) {
  const std::size_t n = samples.size();
  std::vector<unsigned char> shuffled(n * 8);
  std::uint64_t previous = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto bits = std::bit_cast<std::uint64_t>(samples[i]);
    const std::uint64_t step = ZigzagStep(bits, previous);
    previous = bits;
    for (std::size_t b = 0; b < 8; ++b) {
      shuffled[b * n + i] = static_cast<unsigned char>(step >> (8 * b));
    }
  }
  return shuffled;
}

std::vector<double> UnshuffleDelta(const std::vector<unsigned char>& shuffled, std::size_t n) {
  std::vector<double> samples(n);
  std::uint64_t previous = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t step = 0;
    for (std::size_t b = 0; b < 8; ++b) step |= std::uint64_t{shuffled[b * n + i]} << (8 * b);
    previous = UnzigzagStep(step, previous);
    samples[i] = std::bit_cast<double>(previous);
  }
  return samples;
}

struct DeflateStream {
  z_stream z{};
  DeflateStream() {
    if (deflateInit(&z, kShuffleDeflateLevel) != Z_OK) throw std::bad_alloc();
  }
  ~DeflateStream() { deflateEnd(&z); }
  DeflateStream(const DeflateStream&) = delete;
  DeflateStream& operator=(const DeflateStream&) = delete;
};

struct InflateStream {
  z_stream z{};
  InflateStream() {
    if (inflateInit(&z) != Z_OK) throw std::bad_alloc();
  }
  ~InflateStream() { inflateEnd(&z); }
  InflateStream(const InflateStream&) = delete;
  InflateStream& operator=(const InflateStream&) = delete;
};

std::vector<unsigned char> EncodeShuffleDeflate(std::span<const double> samples) {
  const std::vector<unsigned char> shuffled = DeltaShuffle(samples);
  DeflateStream stream;
  z_stream& z = stream.z;
  std::vector<unsigned char> blob(kShuffleDeflateHeaderSize + deflateBound(&z, shuffled.size()));
  blob[0] = kShuffleDeflateVersion;
  CodecStoreLe64(samples.size(), &blob[1]);

  const unsigned char* in = shuffled.data();
  std::size_t in_left = shuffled.size();
  std::size_t written = kShuffleDeflateHeaderSize;
  for (;;) {
    FeedZlib(in, in_left, z.next_in, z.avail_in);
    if (written == blob.size()) blob.resize(blob.size() + blob.size() / 2);  // past the bound
    const std::size_t out_room = std::min(blob.size() - written, kZlibChunk);
    z.next_out = blob.data() + written;
    z.avail_out = static_cast<uInt>(out_room);
    const int rc = deflate(&z, in_left == 0 ? Z_FINISH : Z_NO_FLUSH);
    written += out_room - z.avail_out;
    if (rc == Z_STREAM_END) break;
    if (rc != Z_OK && rc != Z_BUF_ERROR) {
      throw std::logic_error("deflate failed (" + std::to_string(rc) + ")");
    }
  }
  blob.resize(written);
  return blob;
}

std::vector<double> DecodeShuffleDeflate(std::span<const unsigned char> bytes,
                                         std::size_t expected_count) {
  const std::string_view name = kShuffleDeflateName;
  if (bytes.size() < kShuffleDeflateHeaderSize) {
    ThrowCorrupt(name, std::to_string(bytes.size()) + " bytes, shorter than its " +
                           std::to_string(kShuffleDeflateHeaderSize) + "-byte header");
  }
  if (bytes[0] != kShuffleDeflateVersion) {
    ThrowCorrupt(name, "version " + std::to_string(bytes[0]) + " in byte 0 (this epsqc reads " +
                           std::to_string(kShuffleDeflateVersion) + ")");
  }
  const std::uint64_t count = CodecLoadLe64(&bytes[1]);
  if (count != expected_count) {
    ThrowCorrupt(name, "the header says " + std::to_string(count) + " samples, " +
                           std::to_string(expected_count) + " expected");
  }
  const std::span<const unsigned char> stream_bytes = bytes.subspan(kShuffleDeflateHeaderSize);
  // Before any allocation: expected_count * 8 bytes must be within what the stream's length
  // can inflate to (and within size_t), so neither a hostile count nor a zip bomb allocates more
  // than 1032 times the blob.
  if (expected_count > std::numeric_limits<std::size_t>::max() / 8 ||
      expected_count * 8 / kDeflateMaxRatio > stream_bytes.size()) {
    ThrowCorrupt(name, std::to_string(stream_bytes.size()) + " bytes of zlib stream cannot hold " +
                           std::to_string(expected_count) + " samples (deflate expands at most " +
                           std::to_string(kDeflateMaxRatio) + ":1)");
  }
  const std::size_t raw_size = expected_count * 8;
  std::vector<unsigned char> shuffled(raw_size);

  InflateStream stream;
  z_stream& z = stream.z;
  const unsigned char* in = stream_bytes.data();
  std::size_t in_left = stream_bytes.size();
  std::size_t produced = 0;
  // The 1 byte inflate may write after `shuffled` is full: written only by a stream too long.
  unsigned char beyond = 0;
  for (;;) {
    FeedZlib(in, in_left, z.next_in, z.avail_in);
    const std::size_t out_room = std::min(raw_size - produced, kZlibChunk);
    z.next_out = out_room != 0 ? shuffled.data() + produced : &beyond;
    z.avail_out = out_room != 0 ? static_cast<uInt>(out_room) : 1;
    const int rc = inflate(&z, Z_NO_FLUSH);
    if (out_room == 0) {
      if (z.avail_out == 0) {
        ThrowCorrupt(name, "the zlib stream inflates to more than " +
                               std::to_string(expected_count) + " samples (" +
                               std::to_string(raw_size) + " bytes)");
      }
    } else {
      produced += out_room - z.avail_out;
    }
    if (rc == Z_STREAM_END) break;
    if (rc == Z_OK) continue;
    if (rc == Z_MEM_ERROR) throw std::bad_alloc();
    // There is always room for output (`beyond` at the end), so no progress means no input.
    if (rc == Z_BUF_ERROR) {
      ThrowCorrupt(name, "the zlib stream is truncated: it ends after " + std::to_string(produced) +
                             " of " + std::to_string(raw_size) + " bytes");
    }
    ThrowCorrupt(name, "corrupt zlib stream after " + std::to_string(produced) + " of " +
                           std::to_string(raw_size) + " bytes (" +
                           (z.msg != nullptr ? z.msg : "zlib error " + std::to_string(rc)) + ")");
  }
  if (produced != raw_size) {
    ThrowCorrupt(name, "the zlib stream inflates to " + std::to_string(produced) + " bytes, " +
                           std::to_string(raw_size) + " expected (" +
                           std::to_string(expected_count) + " samples)");
  }
  const std::size_t trailing = z.avail_in + in_left;
  if (trailing != 0) {
    ThrowCorrupt(name, std::to_string(trailing) + " bytes after the end of the zlib stream");
  }
  return UnshuffleDelta(shuffled, expected_count);
}

}  // namespace

std::string_view SampleEncodingName(SampleEncoding encoding) {
  switch (encoding) {
    case SampleEncoding::kFloat64Le:
      return kFloat64LeName;
    case SampleEncoding::kShuffleDeflate:
      return kShuffleDeflateName;
  }
  throw std::invalid_argument("unknown SampleEncoding " +
                              std::to_string(static_cast<int>(encoding)));
}

std::optional<SampleEncoding> FindSampleEncoding(std::string_view name) {
  if (name == kFloat64LeName) return SampleEncoding::kFloat64Le;
  if (name == kShuffleDeflateName) return SampleEncoding::kShuffleDeflate;
  return std::nullopt;
}

SampleEncoding ParseSampleEncoding(std::string_view name) {
  if (const auto encoding = FindSampleEncoding(name)) return *encoding;
  throw Error("unknown sample encoding '" + std::string(name) + "' (this epsqc knows '" +
              std::string(kFloat64LeName) + "' and '" + std::string(kShuffleDeflateName) + "')");
}

std::vector<unsigned char> EncodeSamples(std::span<const double> samples, SampleEncoding encoding) {
  switch (encoding) {
    case SampleEncoding::kFloat64Le:
      return EncodeFloat64Le(samples);
    case SampleEncoding::kShuffleDeflate:
      return EncodeShuffleDeflate(samples);
  }
  throw std::invalid_argument("unknown SampleEncoding " +
                              std::to_string(static_cast<int>(encoding)));
}

std::vector<double> DecodeSamples(std::span<const unsigned char> bytes, SampleEncoding encoding,
                                  std::size_t expected_count) {
  switch (encoding) {
    case SampleEncoding::kFloat64Le:
      return DecodeFloat64Le(bytes, expected_count);
    case SampleEncoding::kShuffleDeflate:
      return DecodeShuffleDeflate(bytes, expected_count);
  }
  throw std::invalid_argument("unknown SampleEncoding " +
                              std::to_string(static_cast<int>(encoding)));
}

}  // namespace epsqc::db
