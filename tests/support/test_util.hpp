#pragma once
// Shared helpers of the epsqc tests: test data paths and trace comparisons.

#include <algorithm>
#include <cmath>
#include <string>

#include "core/model/profile.hpp"
#include "core/trace/trace.hpp"

namespace epsqc::testing {

inline std::string DataPath(const std::string& relative) {
  return std::string(EPSQC_TEST_DATA_DIR) + "/" + relative;
}

inline std::string ProfilePath() {
  return std::string(EPSQC_SOURCE_DIR) + "/profiles/sp-eps-paper.json";
}

inline const Profile& PaperProfile() {
  static const Profile profile = LoadProfile(ProfilePath());
  return profile;
}

struct Deviation {
  double max_abs = 0.0;
  double at_time = 0.0;
};

// Largest |a - b| of one channel over samples with equal time stamps (checked).
inline Deviation MaxDeviation(const Trace& a, const Trace& b, const std::string& channel) {
  const auto& ta = a.channel("t");
  const auto& tb = b.channel("t");
  const auto& xa = a.channel(channel);
  const auto& xb = b.channel(channel);
  Deviation d;
  if (ta.size() != tb.size()) {
    d.max_abs = INFINITY;
    return d;
  }
  for (std::size_t k = 0; k < ta.size(); ++k) {
    if (std::abs(ta[k] - tb[k]) > 1e-12) {
      d.max_abs = INFINITY;
      d.at_time = ta[k];
      return d;
    }
    const double e = std::abs(xa[k] - xb[k]);
    if (!(e <= d.max_abs)) {
      d.max_abs = e;
      d.at_time = ta[k];
    }
  }
  return d;
}

}  // namespace epsqc::testing
