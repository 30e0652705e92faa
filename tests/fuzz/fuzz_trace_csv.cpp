// The trace CSV reader (core/trace/trace.cpp) on arbitrary bytes: a trace or InputError, nothing
// else.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/common/error.hpp"
#include "core/trace/trace.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const epsqc::Trace t =
        epsqc::ParseTraceCsv(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz");
    // What a reader promises: t first, every column as long as t, t strictly increasing.
    const auto& times = t.channel("t");
    for (const auto& c : t.columns) {
      if (c.size() != times.size()) __builtin_trap();
    }
    for (std::size_t k = 1; k < times.size(); ++k) {
      if (!(times[k] > times[k - 1])) __builtin_trap();
    }
  } catch (const epsqc::InputError&) {
  }
  return 0;
}
