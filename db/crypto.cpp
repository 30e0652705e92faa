#include "db/crypto.hpp"

#include <openssl/evp.h>
#include <openssl/rand.h>

#include <array>

#include "db/database.hpp"

namespace epsqc::db {
namespace {

std::string Hex(const unsigned char* data, std::size_t size) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * size);
  for (std::size_t i = 0; i < size; ++i) {
    out += kDigits[data[i] >> 4];
    out += kDigits[data[i] & 0xf];
  }
  return out;
}

}  // namespace

std::string Sha256Hex(std::string_view data) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int size = 0;
  if (EVP_Digest(data.data(), data.size(), digest.data(), &size, EVP_sha256(), nullptr) != 1) {
    throw Error("OpenSSL EVP_Digest(SHA-256) failed");
  }
  return Hex(digest.data(), size);
}

struct Sha256::Context {
  EVP_MD_CTX* md = nullptr;
  bool finished = false;
  ~Context() { EVP_MD_CTX_free(md); }
};

Sha256::Sha256() : context_(std::make_unique<Context>()) {
  context_->md = EVP_MD_CTX_new();
  if (context_->md == nullptr || EVP_DigestInit_ex(context_->md, EVP_sha256(), nullptr) != 1) {
    throw Error("OpenSSL EVP_DigestInit_ex(SHA-256) failed");
  }
}

Sha256::~Sha256() = default;

void Sha256::Update(const void* data, std::size_t size) {
  if (context_->finished) throw Error("Sha256::Update after HexDigest");
  if (size > 0 && EVP_DigestUpdate(context_->md, data, size) != 1) {
    throw Error("OpenSSL EVP_DigestUpdate(SHA-256) failed");
  }
}

std::string Sha256::HexDigest() {
  if (context_->finished) throw Error("Sha256::HexDigest called twice");
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int size = 0;
  context_->finished = true;
  if (EVP_DigestFinal_ex(context_->md, digest.data(), &size) != 1) {
    throw Error("OpenSSL EVP_DigestFinal_ex(SHA-256) failed");
  }
  return Hex(digest.data(), size);
}

std::string NewTokenSecret() {
  std::array<unsigned char, 32> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) {
    throw Error("OpenSSL RAND_bytes failed: no secure random numbers for a token");
  }
  return Hex(bytes.data(), bytes.size());
}

}  // namespace epsqc::db
