/// Tests of the trace channel encodings (db/trace_codec.hpp): every bit of every double comes
/// back (random bit patterns, the special values, simulated station traces), and a blob that is
/// not what its encoding and count say (truncated, corrupt, too long, a zip bomb, a hostile
/// count) ends as CorruptSamplesError naming what is wrong, never as a crash or a huge
/// allocation.

#include "db/trace_codec.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <charconv>
#include <cstdint>
#include <limits>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "tests/support/station_util.hpp"

namespace epsqc::db {
namespace {

using Blob = std::vector<unsigned char>;
constexpr SampleEncoding kEncodings[] = {SampleEncoding::kFloat64Le,
                                         SampleEncoding::kShuffleDeflate};
constexpr std::size_t kHeader = 9;  // kShuffleDeflate: version byte + uint64 sample count

std::uint64_t BitsOf(double x) { return std::bit_cast<std::uint64_t>(x); }
double FromBits(std::uint64_t bits) { return std::bit_cast<double>(bits); }

// Equal bit for bit (== would call NaNs unequal and -0 equal to +0).
::testing::AssertionResult SameBits(const std::vector<double>& expected,
                                    const std::vector<double>& actual) {
  if (expected.size() != actual.size()) {
    return ::testing::AssertionFailure()
           << actual.size() << " samples, " << expected.size() << " expected";
  }
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (BitsOf(expected[i]) != BitsOf(actual[i])) {
      return ::testing::AssertionFailure()
             << "sample " << i << ": bits " << std::hex << BitsOf(actual[i]) << ", expected "
             << BitsOf(expected[i]);
    }
  }
  return ::testing::AssertionSuccess();
}

std::vector<double> RoundTrip(const std::vector<double>& samples, SampleEncoding encoding) {
  return DecodeSamples(EncodeSamples(samples, encoding), encoding, samples.size());
}

// The special values of binary64: signed zeros, the smallest and largest subnormals, the
// smallest normal, the largest finite, infinities, quiet and signalling NaNs with payloads and
// either sign.
std::vector<double> SpecialValues() {
  using L = std::numeric_limits<double>;
  return {0.0,
          -0.0,
          L::denorm_min(),
          -L::denorm_min(),
          FromBits(0x000fffffffffffff),  // largest subnormal
          FromBits(0x800fffffffffffff),
          L::min(),
          -L::min(),
          L::max(),
          L::lowest(),
          L::epsilon(),
          L::infinity(),
          -L::infinity(),
          L::quiet_NaN(),
          FromBits(0xfff8000000000000),  // negative quiet NaN
          FromBits(0x7ff8000000000001),  // quiet NaN, payload 1
          FromBits(0x7ff4000000000000),  // signalling NaN
          FromBits(0x7ff0000000000001),  // signalling NaN, smallest payload
          FromBits(0xfff7ffffffffffff),  // negative signalling NaN, largest payload
          1.0,
          -1.0};
}

// Doubles of uniformly random bit patterns (every exponent, NaNs and subnormals included), with
// the special values mixed in and runs of repeats, as a seeded sequence.
std::vector<double> RandomDoubles(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const std::vector<double> special = SpecialValues();
  std::vector<double> out;
  while (out.size() < n) {
    switch (rng() % 4) {
      case 0:
        out.push_back(special[rng() % special.size()]);
        break;
      case 1:
        out.push_back(out.empty() ? 0.0 : out.back());
        break;
      default:
        out.push_back(FromBits(rng()));
    }
  }
  return out;
}

// A value as a station sends it: printed with 7 significant digits, parsed back (what the
// daemon stores after parsing a submission).
double AsStationSends(double x) {
  char text[32];
  const auto printed = std::to_chars(text, text + sizeof text, x, std::chars_format::general, 7);
  double parsed = 0;
  std::from_chars(text, printed.ptr, parsed);
  return parsed;
}

// A unit's trace of the paper profile (pulse or chirp, 1 kHz: t, T_in, T_tb, theta_sw), with
// the station noise on T_tb and theta_sw when `noisy`, every value as a station sends it.
Trace StationTrace(const std::string& test, bool noisy) {
  testing::StationNoise noise;
  if (!noisy) noise = {0.0, 0.0};
  Trace trace =
      testing::SyntheticMeasurement(testing::Paper(), testing::Paper().model, test, 5, noise).trace;
  for (std::vector<double>& column : trace.columns) {
    for (double& x : column) x = AsStationSends(x);
  }
  return trace;
}

const Trace& CachedStationTrace(const std::string& test, bool noisy) {
  static std::map<std::pair<std::string, bool>, Trace> cache;
  const auto key = std::pair{test, noisy};
  if (!cache.contains(key)) cache[key] = StationTrace(test, noisy);
  return cache.at(key);
}

// Decoding `blob` throws CorruptSamplesError whose message has `fragment`.
::testing::AssertionResult RejectedWith(const Blob& blob, SampleEncoding encoding,
                                        std::size_t expected_count, const std::string& fragment) {
  try {
    (void)DecodeSamples(blob, encoding, expected_count);
  } catch (const CorruptSamplesError& e) {
    if (std::string(e.what()).find(fragment) == std::string::npos) {
      return ::testing::AssertionFailure()
             << "message '" << e.what() << "' lacks '" << fragment << "'";
    }
    return ::testing::AssertionSuccess();
  }
  return ::testing::AssertionFailure() << "decoded without an error";
}

void SetHeaderCount(Blob& blob, std::uint64_t count) {
  for (int b = 0; b < 8; ++b) blob[1 + b] = static_cast<unsigned char>(count >> (8 * b));
}

// ---------------------------------------------------------------------------------------------
// Names

TEST(SampleEncodingNames, StoredNamesRoundTripAndNumbersAreStable) {
  EXPECT_EQ(SampleEncodingName(SampleEncoding::kFloat64Le), "f64le");
  EXPECT_EQ(SampleEncodingName(SampleEncoding::kShuffleDeflate), "f64le-shuffle-deflate");
  for (const SampleEncoding e : kEncodings) {
    EXPECT_EQ(ParseSampleEncoding(SampleEncodingName(e)), e);
    EXPECT_EQ(FindSampleEncoding(SampleEncodingName(e)), e);
  }
  EXPECT_EQ(static_cast<int>(SampleEncoding::kFloat64Le), 0);
  EXPECT_EQ(static_cast<int>(SampleEncoding::kShuffleDeflate), 1);
}

TEST(SampleEncodingNames, UnknownNameIsAnErrorThatNamesIt) {
  for (const std::string name : {"", "F64LE", "f64le ", "deflate", "f64le-shuffle"}) {
    EXPECT_FALSE(FindSampleEncoding(name).has_value()) << name;
    try {
      (void)ParseSampleEncoding(name);
      ADD_FAILURE() << "'" << name << "' parsed";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("'" + name + "'"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("f64le-shuffle-deflate"), std::string::npos);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Layouts

TEST(SampleEncodingLayout, Float64LeIsTheSchemaOneBlob) {
  // 1.0 = 0x3ff0000000000000, -2.5 = 0xc004000000000000, little-endian, no header.
  const Blob blob = EncodeSamples(std::vector<double>{1.0, -2.5}, SampleEncoding::kFloat64Le);
  const Blob expected = {0, 0, 0, 0, 0, 0, 0xf0, 0x3f, 0, 0, 0, 0, 0, 0, 0x04, 0xc0};
  EXPECT_EQ(blob, expected);
  EXPECT_TRUE(SameBits({1.0, -2.5}, DecodeSamples(expected, SampleEncoding::kFloat64Le, 2)));
}

TEST(SampleEncodingLayout, ShuffleDeflateHeaderIsVersionAndCountThenAZlibStream) {
  const std::vector<double> samples(300, 0.25);
  const Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  ASSERT_GT(blob.size(), kHeader + 2);
  EXPECT_EQ(blob[0], 1);                                  // version
  const Blob count_300 = {0x2c, 0x01, 0, 0, 0, 0, 0, 0};  // 300 little-endian
  EXPECT_EQ(Blob(blob.begin() + 1, blob.begin() + kHeader), count_300);
  // RFC 1950: CM = 8 (deflate) in the low nibble, CMF * 256 + FLG divisible by 31.
  EXPECT_EQ(blob[kHeader] & 0x0f, 8);
  EXPECT_EQ((blob[kHeader] * 256 + blob[kHeader + 1]) % 31, 0);
}

// ---------------------------------------------------------------------------------------------
// Round trips

TEST(SampleEncodingRoundTrip, SpecialValuesKeepEveryBit) {
  const std::vector<double> special = SpecialValues();
  for (const SampleEncoding e : kEncodings) {
    EXPECT_TRUE(SameBits(special, RoundTrip(special, e))) << SampleEncodingName(e);
    // Each alone and after each other one: the step between any two patterns is undone.
    for (const double a : special) {
      for (const double b : special) {
        const std::vector<double> pair = {a, b};
        EXPECT_TRUE(SameBits(pair, RoundTrip(pair, e))) << SampleEncodingName(e);
      }
    }
  }
}

TEST(SampleEncodingRoundTrip, SeededRandomBitPatternsKeepEveryBit) {
  for (const std::uint64_t seed : {1, 2, 3, 4, 5}) {
    for (const std::size_t n : {2, 7, 64, 1000, 4099}) {
      const std::vector<double> samples = RandomDoubles(n, seed * 7919 + n);
      for (const SampleEncoding e : kEncodings) {
        EXPECT_TRUE(SameBits(samples, RoundTrip(samples, e)))
            << SampleEncodingName(e) << " seed " << seed << " n " << n;
      }
    }
  }
}

TEST(SampleEncodingRoundTrip, EmptyAndSingleSample) {
  for (const SampleEncoding e : kEncodings) {
    const Blob empty = EncodeSamples(std::vector<double>{}, e);
    EXPECT_TRUE(DecodeSamples(empty, e, 0).empty()) << SampleEncodingName(e);
    for (const double x : SpecialValues()) {
      EXPECT_TRUE(SameBits({x}, RoundTrip({x}, e))) << SampleEncodingName(e);
    }
  }
  EXPECT_TRUE(EncodeSamples(std::vector<double>{}, SampleEncoding::kFloat64Le).empty());
}

TEST(SampleEncodingRoundTrip, SimulatedStationTracesKeepEveryBitAndShrink) {
  for (const std::string test : {"pulse", "chirp"}) {
    for (const bool noisy : {false, true}) {
      const Trace& trace = CachedStationTrace(test, noisy);
      ASSERT_EQ(trace.columns.size(), 4u);
      ASSERT_EQ(trace.num_samples(), test == "pulse" ? 2001u : 10001u);  // 2 s, 10 s at 1 kHz
      std::size_t raw = 0, encoded = 0;
      for (std::size_t c = 0; c < trace.columns.size(); ++c) {
        const std::vector<double>& column = trace.columns[c];
        const Blob blob = EncodeSamples(column, SampleEncoding::kShuffleDeflate);
        EXPECT_TRUE(
            SameBits(column, DecodeSamples(blob, SampleEncoding::kShuffleDeflate, column.size())))
            << test << " " << trace.channel_names[c];
        raw += column.size() * 8;
        encoded += blob.size();
      }
      // A physical property, not a tuned ratio: smooth signals on a uniform time grid share
      // their high bytes from one sample to the next, so the trace is smaller than its raw
      // samples with or without sensor noise.
      EXPECT_LT(encoded, raw) << test << (noisy ? " noisy" : " clean");
    }
  }
}

TEST(SampleEncodingRoundTrip, LongConstantChannelWithinTheDeflateBound) {
  // The most compressible channel (all steps 0 after the first) comes near deflate's 1032:1;
  // the size check made before inflating must still let it through.
  for (const double value : {0.0, 0.1}) {
    const std::vector<double> samples(1'000'000, value);
    const Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
    EXPECT_LT(blob.size(), samples.size() * 8 / 100);
    EXPECT_TRUE(
        SameBits(samples, DecodeSamples(blob, SampleEncoding::kShuffleDeflate, samples.size())));
  }
}

// ---------------------------------------------------------------------------------------------
// Rejection: f64le

TEST(SampleEncodingRejects, Float64LeOfAnotherSizeOrCount) {
  const Blob blob = EncodeSamples(std::vector<double>{1.0, 2.0, 3.0}, SampleEncoding::kFloat64Le);
  EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kFloat64Le, 2, "holds 3 samples, 2 expected"));
  EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kFloat64Le, 4, "holds 3 samples, 4 expected"));
  for (std::size_t size = 0; size < blob.size(); ++size) {
    const Blob cut(blob.begin(), blob.begin() + size);
    EXPECT_THROW((void)DecodeSamples(cut, SampleEncoding::kFloat64Le, 3), CorruptSamplesError)
        << size;
    if (size % 8 != 0) {
      EXPECT_TRUE(RejectedWith(cut, SampleEncoding::kFloat64Le, 3, "not a whole number"));
    }
  }
  EXPECT_TRUE(RejectedWith(Blob(8, 0), SampleEncoding::kFloat64Le,
                           std::numeric_limits<std::size_t>::max(), "expected"));
}

// ---------------------------------------------------------------------------------------------
// Rejection: f64le-shuffle-deflate

const std::vector<double>& SmallTrace() {
  static const std::vector<double> samples = [] {
    const std::vector<double>& t_tb = CachedStationTrace("pulse", true).channel("T_tb");
    return std::vector<double>(t_tb.begin() + 90, t_tb.begin() + 150);  // across the step at 0.1 s
  }();
  return samples;
}

TEST(SampleEncodingRejects, EveryTruncationOfAShuffleDeflateBlob) {
  const std::vector<double>& samples = SmallTrace();
  const Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  for (std::size_t size = 0; size < blob.size(); ++size) {
    const Blob cut(blob.begin(), blob.begin() + size);
    const std::string fragment = size < kHeader ? "shorter than its 9-byte header" : "zlib stream";
    EXPECT_TRUE(RejectedWith(cut, SampleEncoding::kShuffleDeflate, samples.size(), fragment))
        << "cut to " << size << " of " << blob.size() << " bytes";
  }
}

TEST(SampleEncodingRejects, TrailingBytesAfterTheStream) {
  const std::vector<double>& samples = SmallTrace();
  for (const Blob& tail : {Blob{0}, Blob{0x78, 0x9c}, Blob(100, 0xff)}) {
    Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
    blob.insert(blob.end(), tail.begin(), tail.end());
    EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, samples.size(),
                             std::to_string(tail.size()) + " bytes after the end"));
  }
}

TEST(SampleEncodingRejects, ACountOtherThanExpected) {
  const std::vector<double>& samples = SmallTrace();
  const Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, samples.size() + 1,
                           "the header says 60 samples, 61 expected"));
  EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, 0,
                           "the header says 60 samples, 0 expected"));
}

TEST(SampleEncodingRejects, AnotherVersion) {
  Blob blob = EncodeSamples(SmallTrace(), SampleEncoding::kShuffleDeflate);
  for (const unsigned char version : {0, 2, 0x78, 0xff}) {
    blob[0] = version;
    EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, SmallTrace().size(),
                             "version " + std::to_string(version) + " in byte 0"));
  }
}

TEST(SampleEncodingRejects, AStreamOfFewerSamplesThanTheHeaderSays) {
  const std::vector<double>& samples = SmallTrace();
  Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  SetHeaderCount(blob, samples.size() + 1);
  EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, samples.size() + 1,
                           "inflates to 480 bytes, 488 expected"));
}

TEST(SampleEncodingRejects, AZipBombStopsAtTheExpectedSize) {
  // 125 000 samples of 0 (1 MB) in ~1 kB, labelled as 1000 samples: inflate stops at 8000 bytes.
  Blob bomb = EncodeSamples(std::vector<double>(125'000, 0.0), SampleEncoding::kShuffleDeflate);
  SetHeaderCount(bomb, 1000);
  EXPECT_TRUE(RejectedWith(bomb, SampleEncoding::kShuffleDeflate, 1000,
                           "inflates to more than 1000 samples (8000 bytes)"));
}

TEST(SampleEncodingRejects, AHugeCountIsRefusedBeforeAllocating) {
  // A header (and a caller) claiming 2^40 samples, 8 TB: refused from the blob's length alone.
  // Were it allocated, ASan or the allocator would end the test, not an exception.
  Blob blob = EncodeSamples(SmallTrace(), SampleEncoding::kShuffleDeflate);
  for (const std::uint64_t count : {std::uint64_t{1} << 40, std::uint64_t{1} << 61,
                                    std::uint64_t{std::numeric_limits<std::size_t>::max()}}) {
    SetHeaderCount(blob, count);
    EXPECT_TRUE(RejectedWith(blob, SampleEncoding::kShuffleDeflate, count, "cannot hold")) << count;
  }
}

TEST(SampleEncodingRejects, ACorruptChecksumOrStream) {
  const std::vector<double>& samples = SmallTrace();
  Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  blob.back() ^= 0x01;  // the Adler-32 of the samples
  EXPECT_TRUE(
      RejectedWith(blob, SampleEncoding::kShuffleDeflate, samples.size(), "incorrect data check"));
  Blob garbage(kHeader, 0);
  garbage[0] = 1;
  SetHeaderCount(garbage, 4);
  garbage.insert(garbage.end(), {0x12, 0x34, 0x56, 0x78, 0x9a});
  EXPECT_TRUE(RejectedWith(garbage, SampleEncoding::kShuffleDeflate, 4, "corrupt zlib stream"));
}

TEST(SampleEncodingRejects, RandomByteFlipsDecodeToTheOriginalOrThrow) {
  const std::vector<double>& samples = SmallTrace();
  const Blob blob = EncodeSamples(samples, SampleEncoding::kShuffleDeflate);
  std::mt19937_64 rng(1313);
  int rejected = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    Blob damaged = blob;
    const int flips = 1 + static_cast<int>(rng() % 3);
    for (int f = 0; f < flips; ++f) {
      damaged[rng() % damaged.size()] ^= static_cast<unsigned char>(1 + rng() % 255);
    }
    try {
      const std::vector<double> decoded =
          DecodeSamples(damaged, SampleEncoding::kShuffleDeflate, samples.size());
      EXPECT_TRUE(SameBits(samples, decoded)) << "trial " << trial;
    } catch (const CorruptSamplesError&) {
      ++rejected;
    }
  }
  EXPECT_GT(rejected, 0);  // the flips did reach the decoder's checks
}

TEST(SampleEncodingRejects, RandomBytesAfterAValidHeaderNeverCrash) {
  std::mt19937_64 rng(2718);
  for (int trial = 0; trial < 2000; ++trial) {
    const std::size_t count = rng() % 64;
    Blob blob(kHeader + rng() % 80);
    for (unsigned char& byte : blob) byte = static_cast<unsigned char>(rng());
    blob[0] = 1;
    SetHeaderCount(blob, count);
    if (trial % 2 == 0 && blob.size() >= kHeader + 2) {  // a valid zlib header: inflate goes on
      blob[kHeader] = 0x78;
      blob[kHeader + 1] = 0x9c;
    }
    try {
      EXPECT_EQ(DecodeSamples(blob, SampleEncoding::kShuffleDeflate, count).size(), count);
    } catch (const CorruptSamplesError&) {
    }
  }
}

}  // namespace
}  // namespace epsqc::db
