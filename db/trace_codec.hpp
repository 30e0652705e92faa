#pragma once
/// The byte encodings of a stored trace channel (issue 13): the samples of one channel, in SI
/// after unit conversion, as a blob. Every encoding is lossless: DecodeSamples(EncodeSamples(x))
/// has every bit of every double of x (the sign of zero, subnormals, NaN payloads, infinities),
/// so `epsqc migrate` copies a measurement bit-exact between SQLite and PostgreSQL whichever
/// encoding either side stores. The layouts are in db/README.md ("Trace encoding").

#include <cstddef>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "db/database.hpp"  // db::Error

namespace epsqc::db {

/// How a channel's samples are laid out in its blob. The numbers are stable (they may be
/// stored); the names are what a database stores beside the blob (SampleEncodingName).
enum class SampleEncoding {
  /// IEEE-754 binary64 little-endian, 8 bytes a sample, no header: the blobs of schema 1.
  kFloat64Le = 0,
  /// A 9-byte header (version, sample count) and a zlib stream of the steps between the
  /// samples' bit patterns (zigzagged 64-bit differences), byte-shuffled (all lowest bytes
  /// first, as HDF5's shuffle filter).
  kShuffleDeflate = 1,
};

/// A blob that is not what its encoding and sample count say: truncated, corrupt, too long,
/// or of another sample count. what() names the encoding and what is wrong.
class CorruptSamplesError : public Error {
 public:
  using Error::Error;
};

/// The stored name: "f64le" or "f64le-shuffle-deflate".
std::string_view SampleEncodingName(SampleEncoding encoding);

/// The encoding of a stored name; std::nullopt for a name this epsqc does not know.
std::optional<SampleEncoding> FindSampleEncoding(std::string_view name);

/// The encoding of a stored name; throws db::Error naming it and the known names otherwise.
SampleEncoding ParseSampleEncoding(std::string_view name);

/// The samples as a blob of `encoding`. Never fails for a valid enum value (throws
/// std::invalid_argument for another value, std::bad_alloc as any allocation may).
std::vector<unsigned char> EncodeSamples(std::span<const double> samples, SampleEncoding encoding);

/// The samples of a blob of `encoding`, which must hold exactly `expected_count` of them.
/// Throws CorruptSamplesError for anything else (a size not a whole number of samples, another
/// count, a bad header, a corrupt or truncated zlib stream, a failed checksum, bytes after the
/// stream, or a stream that inflates past expected_count samples). Allocates at most
/// expected_count * 8 bytes twice, and only when the blob is long enough to hold that many
/// samples (deflate expands at most 1032:1), so a hostile blob or count costs no huge allocation.
std::vector<double> DecodeSamples(std::span<const unsigned char> bytes, SampleEncoding encoding,
                                  std::size_t expected_count);

}  // namespace epsqc::db
