#pragma once
/// Texts that name things (serials, stations, token names) or explain them (comments, reasons):
/// what they may hold. They end up in logs, reports, file names and HTTP headers, and
/// PostgreSQL keeps no NUL byte in a text at all, so a control character is refused where the
/// text comes in, with the field it came in.

#include <cstddef>
#include <string>
#include <string_view>

namespace epsqc {

/// The offset of the first control character in `text` (a byte below 0x20, or 0x7f), a tab
/// not counted when `tab_allowed`; std::string_view::npos if there is none. Bytes of 0x80 and
/// above (UTF-8) are not control characters here.
inline std::size_t FindControlCharacter(std::string_view text, bool tab_allowed = false) {
  for (std::size_t i = 0; i < text.size(); ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if ((c < 0x20 && !(tab_allowed && c == '\t')) || c == 0x7f) return i;
  }
  return std::string_view::npos;
}

/// What is wrong with the control character at `at` in `text`, for a message:
/// "contains a control character (byte 0x00 at offset 3)".
inline std::string ControlCharacterProblem(std::string_view text, std::size_t at) {
  static constexpr char kHex[] = "0123456789abcdef";
  const auto c = static_cast<unsigned char>(text[at]);
  return std::string("contains a control character (byte 0x") + kHex[c >> 4] + kHex[c & 15] +
         " at offset " + std::to_string(at) + ")";
}

}  // namespace epsqc
