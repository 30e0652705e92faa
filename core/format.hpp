#pragma once
/// Numbers in messages and reports: printf's %g with a chosen number of significant digits.

#include <cstdio>
#include <string>

namespace epsqc {

/// `v` with `digits` significant digits, e.g. FormatNumber(0.0123456, 3) == "0.0123".
inline std::string FormatNumber(double v, int digits = 6) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

}  // namespace epsqc
