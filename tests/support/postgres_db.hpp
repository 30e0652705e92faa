#pragma once
/// A fresh PostgreSQL database for one test, on the server the test run started: created with
/// a unique name, dropped when the object dies. TEMPORARY stand-in until the harness lands.

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <random>
#include <string>

#include "db/database.hpp"

namespace epsqc::test {

class FreshPostgresDatabase {
 public:
  FreshPostgresDatabase() {
    const char* base = std::getenv("EPSQC_TEST_POSTGRES");
    if (base == nullptr) throw std::runtime_error("EPSQC_TEST_POSTGRES is not set");
    base_ = base;
    static std::atomic<int> counter{0};
    std::mt19937_64 rng(static_cast<std::uint64_t>(::getpid()) * 1000003u + counter);
    name_ = "epsqc_t_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + "_" +
            std::to_string(rng() % 1000000);
    db::Database admin(base_ + "/postgres");
    admin.Execute("CREATE DATABASE " + name_);
  }
  ~FreshPostgresDatabase() {
    try {
      db::Database admin(base_ + "/postgres");
      admin.Execute("DROP DATABASE IF EXISTS " + name_ + " WITH (FORCE)");
    } catch (const std::exception& e) {
      ADD_FAILURE() << "could not drop " << name_ << ": " << e.what();
    }
  }
  FreshPostgresDatabase(const FreshPostgresDatabase&) = delete;
  FreshPostgresDatabase& operator=(const FreshPostgresDatabase&) = delete;
  std::string uri() const { return base_ + "/" + name_; }
  const std::string& name() const { return name_; }

 private:
  std::string base_, name_;
};

}  // namespace epsqc::test
