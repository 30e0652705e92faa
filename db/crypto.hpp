#pragma once
/// The two cryptographic primitives of API tokens, from OpenSSL.

#include <string>
#include <string_view>

namespace epsqc::db {

/// SHA-256 of `data` (EVP), as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view data);

/// A new secret token: 32 bytes from OpenSSL's CSPRNG (RAND_bytes), as 64 lower-case hex
/// digits (256 bits, so a stored hash cannot be reversed by guessing). Throws db::Error if the
/// generator is not seeded.
std::string NewTokenSecret();

}  // namespace epsqc::db
