#pragma once
/// Numbers in messages and reports: printf's %g with a chosen number of significant digits,
/// by std::to_chars (locale-independent, no allocation but the result's).

#include <charconv>
#include <string>

namespace epsqc {

/// `v` with `digits` significant digits, e.g. FormatNumber(0.0123456, 3) == "0.0123": the same
/// text as printf("%.*g", digits, v) (to_chars' general format is defined as printf's).
inline std::string FormatNumber(double v, int digits = 6) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, digits);
  return std::string(buf, result.ptr);
}

}  // namespace epsqc
