#include "core/trace/trace.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "core/common/error.hpp"
#include "core/model/units.hpp"

namespace epsqc {

// ---------------------------------------------------------------------------------------------
// Trace members

bool Trace::has_channel(std::string_view name) const {
  return std::find(channel_names.begin(), channel_names.end(), name) != channel_names.end();
}

const std::vector<double>& Trace::channel(std::string_view name) const {
  auto it = std::find(channel_names.begin(), channel_names.end(), name);
  if (it == channel_names.end()) {
    throw std::out_of_range("trace has no channel '" + std::string(name) + "'");
  }
  return columns[static_cast<std::size_t>(it - channel_names.begin())];
}

std::vector<double>& Trace::channel(std::string_view name) {
  return const_cast<std::vector<double>&>(std::as_const(*this).channel(name));
}

void Trace::set_channel(const std::string& name, std::vector<double> values) {
  if (!columns.empty() && values.size() != num_samples()) {
    throw std::invalid_argument("channel '" + name + "' has " + std::to_string(values.size()) +
                                " samples, the trace has " + std::to_string(num_samples()));
  }
  auto it = std::find(channel_names.begin(), channel_names.end(), name);
  if (it != channel_names.end()) {
    columns[static_cast<std::size_t>(it - channel_names.begin())] = std::move(values);
  } else if (name == "t") {
    // Keeps the invariant that t is column 0.
    channel_names.insert(channel_names.begin(), name);
    columns.insert(columns.begin(), std::move(values));
  } else {
    channel_names.push_back(name);
    columns.push_back(std::move(values));
  }
}

std::optional<std::string> Trace::meta(std::string_view key) const {
  for (const auto& [k, v] : metadata) {
    if (k == key) return v;
  }
  return std::nullopt;
}

void Trace::set_meta(const std::string& key, const std::string& value) {
  for (auto& [k, v] : metadata) {
    if (k == key) {
      v = value;
      return;
    }
  }
  metadata.emplace_back(key, value);
}

// ---------------------------------------------------------------------------------------------
// Parsing

namespace {

std::string_view Trim(std::string_view s) {
  const auto begin = s.find_first_not_of(" \t");
  if (begin == std::string_view::npos) return {};
  const auto end = s.find_last_not_of(" \t");
  return s.substr(begin, end - begin + 1);
}

// Offending text for a message, quoted and cut short so one bad line cannot flood the log.
std::string Quote(std::string_view s) {
  constexpr std::size_t kMax = 40;
  if (s.size() <= kMax) return "'" + std::string(s) + "'";
  return "'" + std::string(s.substr(0, kMax)) + "...'";
}

std::string LineLoc(std::size_t line) { return "line " + std::to_string(line); }

std::string ColumnLoc(std::size_t line, std::size_t column, std::string_view name) {
  std::string out = LineLoc(line) + ", column " + std::to_string(column);
  if (!name.empty()) out += " (" + std::string(name) + ")";
  return out;
}

// Physical lines of the text; strips a trailing '\r' (CRLF files).
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  bool Next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    std::size_t end = text_.find('\n', pos_);
    if (end == std::string_view::npos) end = text_.size();
    line = text_.substr(pos_, end - pos_);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos_ = end + 1;
    ++number_;
    return true;
  }
  std::size_t number() const { return number_; }
  std::string_view rest() const { return pos_ < text_.size() ? text_.substr(pos_) : ""; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  std::size_t number_ = 0;
};

struct HeaderColumn {
  std::string_view name;
  double factor = 1.0;
  std::size_t target = 0;  // index in Trace::columns
};

std::string KnownChannels() {
  std::string out;
  for (const ChannelInfo& c : Channels()) {
    if (!out.empty()) out += ", ";
    out += c.name;
  }
  return out;
}

std::vector<HeaderColumn> ParseHeader(std::string_view line, std::size_t line_no,
                                      const std::string& source) {
  std::vector<HeaderColumn> header;
  std::size_t pos = 0;
  while (true) {
    std::size_t end = line.find(',', pos);
    if (end == std::string_view::npos) end = line.size();
    const std::string_view field = Trim(line.substr(pos, end - pos));
    const std::size_t col = header.size() + 1;

    std::string_view name = field;
    std::string_view unit;
    if (const auto open = field.find('['); open != std::string_view::npos) {
      name = Trim(field.substr(0, open));
      if (field.back() != ']' || field.find_first_of("[]", open + 1) != field.size() - 1) {
        throw InputError(source, ColumnLoc(line_no, col, name),
                         "malformed header field " + Quote(field) + ", expected name[unit]");
      }
      unit = Trim(field.substr(open + 1, field.size() - open - 2));
    }
    if (name.empty()) {
      throw InputError(source, ColumnLoc(line_no, col, ""),
                       field.empty() ? std::string("empty header field")
                                     : "empty channel name in header field " + Quote(field));
    }
    const std::string location = ColumnLoc(line_no, col, name);
    if (FindChannel(name) == nullptr) {
      throw InputError(source, location,
                       "unknown channel " + Quote(name) + " (known: " + KnownChannels() + ")");
    }
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (header[i].name == name) {
        throw InputError(
            source, location,
            "duplicate channel " + Quote(name) + " (also column " + std::to_string(i + 1) + ")");
      }
    }
    header.push_back({name, ToSiFactor(name, unit, source, location), 0});
    if (end == line.size()) break;
    pos = end + 1;
  }

  // Trace columns: t first, the others in file order.
  const auto t_it = std::find_if(header.begin(), header.end(),
                                 [](const HeaderColumn& c) { return c.name == "t"; });
  if (t_it == header.end()) {
    throw InputError(source, LineLoc(line_no) + " (header)", "missing required channel t");
  }
  std::size_t next = 1;
  for (HeaderColumn& c : header) c.target = (&c == &*t_it) ? 0 : next++;
  return header;
}

// Parses one trimmed field completely; the result is in the file's unit.
double ParseValue(std::string_view field, std::size_t line_no, std::size_t col,
                  std::string_view name, const std::string& source) {
  if (field.empty()) {
    throw InputError(source, ColumnLoc(line_no, col, name), "empty value");
  }
  std::string_view digits = field;
  // from_chars rejects a leading '+', which spreadsheets sometimes write.
  if (digits.size() > 1 && digits[0] == '+' && digits[1] != '-' && digits[1] != '+') {
    digits.remove_prefix(1);
  }
  double value = 0.0;
  const char* const last = digits.data() + digits.size();
  const auto [ptr, ec] = std::from_chars(digits.data(), last, value);
  if (ec == std::errc::result_out_of_range && ptr == last) {
    // Underflow to (sub)normal is fine; overflow is not.
    const std::string copy(digits);
    value = std::strtod(copy.c_str(), nullptr);
    if (std::isinf(value)) {
      throw InputError(source, ColumnLoc(line_no, col, name),
                       "value out of range: " + Quote(field));
    }
  } else if (ec != std::errc() || ptr != last) {
    throw InputError(source, ColumnLoc(line_no, col, name), "not a number: " + Quote(field));
  }
  if (!std::isfinite(value)) {
    throw InputError(source, ColumnLoc(line_no, col, name), "non-finite value " + Quote(field));
  }
  return value;
}

}  // namespace

Trace ParseTraceCsv(std::string_view text, const std::string& source) {
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // UTF-8 BOM
  if (text.find_first_not_of(" \t\r\n") == std::string_view::npos) {
    throw InputError(source, "", "empty file");
  }

  Trace trace;
  LineReader reader(text);
  std::string_view line;
  std::map<std::string_view, std::size_t> meta_lines;  // key -> its line (keys view `text`)
  std::size_t comment_lines = 0;
  bool have_header = false;
  auto check_length = [&](std::string_view l) {
    if (l.size() > kMaxCsvLineLength) {
      throw InputError(source, LineLoc(reader.number()),
                       "line of " + std::to_string(l.size()) + " bytes; at most " +
                           std::to_string(kMaxCsvLineLength) + " are allowed");
    }
  };
  while (reader.Next(line)) {
    check_length(line);
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty()) continue;
    if (trimmed.front() != '#') {
      have_header = true;
      break;
    }
    if (++comment_lines > kMaxCsvMetadataLines) {
      throw InputError(source, LineLoc(reader.number()),
                       "more than " + std::to_string(kMaxCsvMetadataLines) +
                           " metadata and comment lines before the header");
    }
    const std::string_view body = trimmed.substr(1);
    const auto colon = body.find(':');
    if (colon == std::string_view::npos) continue;  // a plain comment
    const std::string_view key = Trim(body.substr(0, colon));
    const std::string_view value = Trim(body.substr(colon + 1));
    if (key.empty()) {
      throw InputError(source, LineLoc(reader.number()),
                       "metadata line without a key: " + Quote(trimmed));
    }
    if (value.size() > kMaxCsvMetadataValue) {
      throw InputError(source, LineLoc(reader.number()),
                       "metadata value of " + Quote(key) + " is " + std::to_string(value.size()) +
                           " bytes; at most " + std::to_string(kMaxCsvMetadataValue) +
                           " are allowed");
    }
    if (const auto [it, added] = meta_lines.emplace(key, reader.number()); !added) {
      throw InputError(source, LineLoc(reader.number()),
                       "duplicate metadata key " + Quote(key) + " (first on line " +
                           std::to_string(it->second) + ")");
    }
    trace.metadata.emplace_back(std::string(key), std::string(value));
  }
  if (!have_header) {
    throw InputError(source, "", "no header line (only metadata, comments and blank lines)");
  }

  const std::size_t header_line = reader.number();
  const std::vector<HeaderColumn> header = ParseHeader(line, header_line, source);
  const std::size_t n = header.size();
  std::size_t t_col = 0;  // file column of t
  trace.channel_names.resize(n);
  trace.columns.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    trace.channel_names[header[i].target] = std::string(header[i].name);
    if (header[i].target == 0) t_col = i;
  }
  const std::string_view rest = reader.rest();
  const auto expected_rows = std::min(
      kMaxCsvRows, static_cast<std::size_t>(std::count(rest.begin(), rest.end(), '\n')) + 1);
  for (auto& c : trace.columns) c.reserve(expected_rows);

  std::size_t blank_line = 0;  // first blank line since the last data row, 0 if none
  std::size_t prev_t_line = 0;
  std::string_view prev_t_text;
  std::vector<double>& t = trace.columns[0];
  while (reader.Next(line)) {
    const std::size_t line_no = reader.number();
    check_length(line);
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty()) {
      if (blank_line == 0) blank_line = line_no;
      continue;
    }
    if (blank_line != 0) {
      throw InputError(
          source, LineLoc(blank_line),
          "blank line inside the data (data continues on line " + std::to_string(line_no) + ")");
    }
    if (trimmed.front() == '#') {
      throw InputError(source, LineLoc(line_no),
                       "metadata or comment line after the header: " + Quote(trimmed));
    }
    const auto found = static_cast<std::size_t>(std::count(line.begin(), line.end(), ',')) + 1;
    if (found != n) {
      // Name the first column without a value, or the first value without a column.
      const std::string which = found < n ? "missing column " + std::to_string(found + 1) + " (" +
                                                std::string(header[found].name) + ")"
                                          : "extra value in column " + std::to_string(n + 1);
      throw InputError(source, LineLoc(line_no),
                       "expected " + std::to_string(n) + " values, found " + std::to_string(found) +
                           ": " + which);
    }
    if (t.size() >= kMaxCsvRows) {
      throw InputError(source, LineLoc(line_no),
                       "more than " + std::to_string(kMaxCsvRows) + " data rows");
    }
    std::size_t pos = 0;
    std::string_view t_text;
    for (std::size_t i = 0; i < n; ++i) {
      std::size_t end = line.find(',', pos);
      if (end == std::string_view::npos) end = line.size();
      const std::string_view field = Trim(line.substr(pos, end - pos));
      const double raw = ParseValue(field, line_no, i + 1, header[i].name, source);
      const double si = raw * header[i].factor;
      if (!std::isfinite(si)) {
        throw InputError(source, ColumnLoc(line_no, i + 1, header[i].name),
                         "value out of range after conversion to SI: " + Quote(field));
      }
      trace.columns[header[i].target].push_back(si);
      if (i == t_col) t_text = field;
      pos = end + 1;
    }
    if (t.size() > 1 && !(t[t.size() - 1] > t[t.size() - 2])) {
      throw InputError(source, ColumnLoc(line_no, t_col + 1, "t"),
                       "t must be strictly increasing, but " + Quote(t_text) + " on line " +
                           std::to_string(line_no) + " follows " + Quote(prev_t_text) +
                           " on line " + std::to_string(prev_t_line));
    }
    prev_t_text = t_text;
    prev_t_line = line_no;
  }
  if (t.empty()) {
    throw InputError(source, LineLoc(header_line) + " (header)", "no data rows");
  }
  return trace;
}

Trace ReadTraceCsv(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw InputError(path, "", "cannot open file: it is a directory");
  }
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    throw InputError(
        path, "",
        err != 0 ? "cannot open file: " + std::string(std::strerror(err)) : "cannot open file");
  }
  std::ostringstream buffer;
  buffer << in.rdbuf();  // sets failbit on buffer for an empty file, which is reported below
  if (in.bad()) throw InputError(path, "", "cannot read file");
  return ParseTraceCsv(buffer.view(), path);
}

// ---------------------------------------------------------------------------------------------
// Writing

void WriteTraceCsv(const Trace& trace, std::ostream& out) {
  if (trace.columns.size() != trace.channel_names.size()) {
    throw std::invalid_argument("trace has " + std::to_string(trace.channel_names.size()) +
                                " channel names but " + std::to_string(trace.columns.size()) +
                                " columns");
  }
  const std::size_t rows = trace.num_samples();
  for (std::size_t i = 0; i < trace.columns.size(); ++i) {
    if (trace.columns[i].size() != rows) {
      throw std::invalid_argument("channel '" + trace.channel_names[i] + "' has " +
                                  std::to_string(trace.columns[i].size()) + " samples, expected " +
                                  std::to_string(rows));
    }
  }
  // What the reader could not read back is a programming error, not a user error.
  for (const auto& [key, value] : trace.metadata) {
    if (key.empty() || key.find_first_of(":\r\n") != std::string::npos ||
        value.find_first_of("\r\n") != std::string::npos) {
      throw std::invalid_argument("metadata key '" + key + "' or its value cannot be written");
    }
    out << "# " << key << ": " << value << '\n';
  }

  std::string row;
  for (std::size_t i = 0; i < trace.channel_names.size(); ++i) {
    const std::string& name = trace.channel_names[i];
    if (name.empty() || name.find_first_of(",[]\r\n") != std::string::npos) {
      throw std::invalid_argument("channel name '" + name + "' cannot be written");
    }
    if (i > 0) row += ',';
    row += name;
    if (const ChannelInfo* info = FindChannel(name); info != nullptr) {
      row += '[';
      row += info->si_unit;
      row += ']';
    }
  }
  row += '\n';
  out << row;

  char buf[32];
  for (std::size_t r = 0; r < rows; ++r) {
    row.clear();
    for (std::size_t c = 0; c < trace.columns.size(); ++c) {
      if (c > 0) row += ',';
      // Same text as printf("%.10g").
      const auto result =
          std::to_chars(buf, buf + sizeof buf, trace.columns[c][r], std::chars_format::general, 10);
      row.append(buf, result.ptr);
    }
    row += '\n';
    out << row;
  }
}

void WriteTraceCsvFile(const Trace& trace, const std::string& path) {
  errno = 0;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    const int err = errno;
    throw InputError(
        path, "",
        err != 0 ? "cannot write file: " + std::string(std::strerror(err)) : "cannot write file");
  }
  WriteTraceCsv(trace, out);
  out.flush();
  if (!out) throw InputError(path, "", "cannot write file (write failed)");
}

void RequireChannels(const Trace& trace, const std::vector<std::string>& required,
                     const std::string& source) {
  for (const std::string& name : required) {
    if (!trace.has_channel(name)) {
      throw InputError(source, "header", "missing required channel " + name);
    }
  }
}

}  // namespace epsqc
