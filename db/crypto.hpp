#pragma once
/// The cryptographic primitives of epsqc, from OpenSSL: the SHA-256 and the secrets of API
/// tokens, and the incremental SHA-256 of a migration's check (db/copy.hpp).

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

namespace epsqc::db {

/// SHA-256 of `data` (EVP), as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view data);

/// SHA-256 over data given in pieces (EVP_DigestUpdate): the same digest as Sha256Hex of the
/// pieces concatenated, without holding them all.
class Sha256 {
 public:
  /// Throws db::Error if OpenSSL cannot start the digest.
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  void Update(const void* data, std::size_t size);
  void Update(std::string_view data) { Update(data.data(), data.size()); }
  /// The digest of everything given, as 64 lower-case hex digits; ends the digest (a later
  /// Update or HexDigest throws db::Error).
  std::string HexDigest();

 private:
  struct Context;
  std::unique_ptr<Context> context_;
};

/// A new secret token: 32 bytes from OpenSSL's CSPRNG (RAND_bytes), as 64 lower-case hex
/// digits (256 bits, so a stored hash cannot be reversed by guessing). Throws db::Error if the
/// generator is not seeded.
std::string NewTokenSecret();

}  // namespace epsqc::db
