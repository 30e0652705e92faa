#pragma once
// Readers of the shift exports (server/report/shift_export.hpp), written from the formats'
// rules and not from the writer: RFC 4180 CSV and Q-DAS AQDEF (DFQ) as a CAQ import reads it.
// Any departure from the rules is a test failure.

#include <gtest/gtest.h>

#include <map>
#include <string>
#include <vector>

namespace epsqc::testing {

// RFC 4180: records of fields separated by ',', a field in double quotes may hold commas, CR,
// LF and doubled quotes; records end in CRLF. Fails the test on anything else.
inline std::vector<std::vector<std::string>> ReadCsv(const std::string& text) {
  std::vector<std::vector<std::string>> records;
  std::vector<std::string> record;
  std::string field;
  std::size_t i = 0;
  bool at_field_start = true;
  while (i < text.size()) {
    const char c = text[i];
    if (at_field_start && c == '"') {
      ++i;
      while (true) {
        if (i >= text.size()) {
          ADD_FAILURE() << "unterminated quoted field";
          return records;
        }
        if (text[i] == '"') {
          if (i + 1 < text.size() && text[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          ++i;
          break;
        }
        field += text[i++];
      }
      at_field_start = false;
      continue;
    }
    if (c == ',') {
      record.push_back(field);
      field.clear();
      at_field_start = true;
      ++i;
    } else if (c == '\r') {
      EXPECT_TRUE(i + 1 < text.size() && text[i + 1] == '\n') << "a bare CR at " << i;
      record.push_back(field);
      records.push_back(record);
      record.clear();
      field.clear();
      at_field_start = true;
      i += 2;
    } else {
      EXPECT_NE(c, '\n') << "a bare LF outside quotes at " << i;
      EXPECT_NE(c, '"') << "a quote inside an unquoted field at " << i;
      field += c;
      at_field_start = false;
      ++i;
    }
  }
  EXPECT_TRUE(record.empty() && field.empty()) << "the last record has no CRLF";
  return records;
}

// What an AQDEF reader sees: the K-field lines ("K2110/3" -> value) and the value lines, each
// split into characteristic portions (0x0F) and their fields (0x14). A K-field of a value
// (K0xxx) repeats, so those are kept per value line.
struct Dfq {
  std::map<std::string, std::string> fields;  // part and characteristic K-fields, and K0100
  std::vector<std::vector<std::vector<std::string>>> values;     // [line][characteristic][field]
  std::vector<std::map<std::string, std::string>> value_fields;  // K0xxx after each line
};

inline std::vector<std::string> SplitAt(const std::string& s, char sep) {
  std::vector<std::string> out(1);
  for (const char c : s) {
    if (c == sep) {
      out.emplace_back();
    } else {
      out.back() += c;
    }
  }
  return out;
}

inline Dfq ReadDfq(const std::string& text) {
  Dfq d;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find("\r\n", start);
    if (end == std::string::npos) {
      ADD_FAILURE() << "the last line has no CRLF";
      break;
    }
    const std::string line = text.substr(start, end - start);
    start = end + 2;
    EXPECT_EQ(line.find('\n'), std::string::npos) << line;
    EXPECT_EQ(line.find('\r'), std::string::npos) << line;
    for (const char c : line) {
      const auto u = static_cast<unsigned char>(c);
      EXPECT_TRUE((u >= 0x20 && u < 0x7F) || u == 0x0F || u == 0x14)
          << "byte " << static_cast<int>(u) << " in: " << line;
    }
    if (line.size() >= 5 && line[0] == 'K' && line.find('\x14') == std::string::npos &&
        line.find('\x0F') == std::string::npos) {
      const std::size_t space = line.find(' ');
      const std::string key = line.substr(0, space);
      const std::string value = space == std::string::npos ? "" : line.substr(space + 1);
      if (key.rfind("K00", 0) == 0 && key != "K0100") {
        if (d.value_fields.empty()) {
          ADD_FAILURE() << "a value field before any value line: " << line;
          continue;
        }
        d.value_fields.back()[key] = value;
      } else {
        EXPECT_FALSE(d.fields.contains(key)) << "repeated " << key;
        d.fields[key] = value;
      }
      continue;
    }
    std::vector<std::vector<std::string>> portions;
    for (const std::string& portion : SplitAt(line, '\x0F'))
      portions.push_back(SplitAt(portion, '\x14'));
    d.values.push_back(portions);
    d.value_fields.emplace_back();
  }
  return d;
}

// A DFQ of several parts (one block per part, each from its own K0100 line on, as AQDEF files
// of several parts are written): each block read as ReadDfq reads a file.
inline std::vector<Dfq> ReadDfqBlocks(const std::string& text) {
  std::vector<Dfq> blocks;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t next = text.find("\r\nK0100 ", start);
    next = next == std::string::npos ? text.size() : next + 2;
    blocks.push_back(ReadDfq(text.substr(start, next - start)));
    start = next;
  }
  return blocks;
}

}  // namespace epsqc::testing
