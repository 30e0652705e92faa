#pragma once
// What the shift calendar's and the shift report's tests share: instants, the error check and
// a Berlin calendar with its DST nights.

#include <gtest/gtest.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/common/error.hpp"
#include "db/store.hpp"

namespace epsqc::report::shift_testing {

namespace chr = std::chrono;
using nlohmann::json;

inline db::Time At(int y, unsigned mo, unsigned d, int h = 0, int mi = 0, int s = 0, int ms = 0) {
  const chr::sys_days day{chr::year{y} / chr::month{mo} / chr::day{d}};
  return db::Time(chr::duration_cast<chr::milliseconds>(day.time_since_epoch()) + chr::hours(h) +
                  chr::minutes(mi) + chr::seconds(s) + chr::milliseconds(ms));
}

// Expects `f` to throw an InputError at `location` whose message contains every fragment.
template <typename F>
inline void ExpectInputError(F f, const std::string& location,
                             const std::vector<std::string>& fragments) {
  try {
    f();
    ADD_FAILURE() << "no error; expected one at " << location;
  } catch (const InputError& e) {
    EXPECT_EQ(e.location(), location) << e.what();
    for (const std::string& fragment : fragments) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos)
          << "'" << fragment << "' not in: " << e.what();
    }
  }
}

inline json BerlinConfig() {
  return json::parse(R"({"time_zone": "Europe/Berlin", "shifts": [
      {"name": "C", "start": "22:00", "end": "06:00"},
      {"name": "A", "start": "06:00", "end": "14:00"},
      {"name": "B", "start": "14:00", "end": "22:00"}]})");
}

}  // namespace epsqc::report::shift_testing
