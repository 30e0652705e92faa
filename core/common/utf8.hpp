#pragma once
/// UTF-8 in and out: the CSV export cleans texts code point by code point, the store's serial
/// prefix range on PostgreSQL ends at the next code point.

#include <string>
#include <string_view>
#include <vector>

namespace epsqc {

/// Appends the code point `cp` (at most U+10FFFF, no surrogate) as UTF-8.
void AppendUtf8(std::string& out, char32_t cp);
/// The code points as UTF-8.
std::string EncodeUtf8(const std::vector<char32_t>& code_points);
/// The code points of `text`, an invalid or overlong UTF-8 sequence (or a surrogate, or a value
/// above U+10FFFF) read as U+FFFD one byte at a time; `valid`, if given, says whether there was
/// none.
std::vector<char32_t> DecodeUtf8(std::string_view text, bool* valid = nullptr);

}  // namespace epsqc
