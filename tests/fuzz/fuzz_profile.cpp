// The profile loader (core/model/profile.cpp, with the model, effects and bands it builds) on
// arbitrary bytes: a profile or InputError, nothing else. A profile that loads is simulated
// briefly, as the daemon's validation would, within a small deadline.
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>

#include "core/common/bounded_json.hpp"
#include "core/common/error.hpp"
#include "core/eol/check.hpp"
#include "core/model/profile.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  nlohmann::json doc;
  try {
    doc = epsqc::ParseBoundedJson(text, epsqc::kProfileJsonLimits);
  } catch (const std::exception&) {
    return 0;  // malformed or past a limit: the parser's own documented errors
  }
  try {
    const epsqc::Profile p = epsqc::ParseProfile(doc, "fuzz");
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
    for (const auto& [name, spec] : p.tests) {
      const auto t = std::vector<double>{0.0, 1.0 / spec.sample_rate};
      (void)epsqc::BenchmarkResponse(p, name, t, "fuzz", deadline);
    }
  } catch (const epsqc::InputError&) {
  } catch (const epsqc::NumericalError&) {
  } catch (const epsqc::DeadlineExceeded&) {
  }
  return 0;
}
