#pragma once
/// Traces: time series of named channels on one time base, in SI units, with the metadata of
/// the CSV format of docs/simulator.md "Trace files" (`# key: value` lines, then
/// `name[unit],...`).

#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace epsqc {

/// A measured or simulated trace. Column 0 is always `t` [s]; every column has the same length;
/// all values are SI (units are converted when reading and chosen when writing).
struct Trace {
  /// `# key: value` lines in file order (keys without the '#', trimmed).
  std::vector<std::pair<std::string, std::string>> metadata;
  /// Channel names in column order; names are those of docs/model.md §6.
  std::vector<std::string> channel_names;
  /// columns[i] holds the samples of channel_names[i], SI.
  std::vector<std::vector<double>> columns;

  std::size_t num_samples() const { return columns.empty() ? 0 : columns.front().size(); }
  bool has_channel(std::string_view name) const;
  /// The samples of a channel; throws std::out_of_range naming the channel if absent.
  const std::vector<double>& channel(std::string_view name) const;
  std::vector<double>& channel(std::string_view name);
  /// Appends a channel (or replaces one of the same name). Size must match num_samples()
  /// unless the trace is empty; throws std::invalid_argument otherwise.
  void set_channel(const std::string& name, std::vector<double> values);
  /// Value of a metadata key, if present.
  std::optional<std::string> meta(std::string_view key) const;
  /// Sets (or replaces) a metadata key, keeping file order for existing keys.
  void set_meta(const std::string& key, const std::string& value);
};

/// Bounds of a trace CSV, checked as it is read (the text may come from the network): the
/// work and memory of a parse are linear in the text and capped by them.
inline constexpr std::size_t kMaxCsvLineLength = 4096;  ///< [bytes] any one line
inline constexpr std::size_t kMaxCsvMetadataLines =
    256;  ///< metadata and comments before the header
inline constexpr std::size_t kMaxCsvMetadataValue = 1024;  ///< [bytes] of one metadata value
inline constexpr std::size_t kMaxCsvRows = 1000000;        ///< data rows

/// Parses trace CSV text. `source` names the file in error messages. Throws InputError with the
/// line and column (1-based, column also by channel name) for: empty input, no header, unknown
/// channel or unit, a unit of the wrong dimension for its channel, duplicate channels, missing
/// `t`, ragged rows, non-numeric or non-finite values, t not strictly increasing, no data rows,
/// a duplicate metadata key, and past the bounds above.
Trace ParseTraceCsv(std::string_view text, const std::string& source);

/// Reads a trace CSV file (see ParseTraceCsv); throws InputError if it cannot be opened.
Trace ReadTraceCsv(const std::string& path);

/// Writes a trace as CSV: metadata lines, then a header with each channel's SI unit in brackets
/// (`t[s],T_in[N*m],theta_sw[rad],...`), then rows with 10 significant digits.
void WriteTraceCsv(const Trace& trace, std::ostream& out);

/// Writes a trace CSV file; throws InputError if the file cannot be written.
void WriteTraceCsvFile(const Trace& trace, const std::string& path);

/// Throws InputError(source, "header", "missing required channel NAME") for the first channel of
/// `required` the trace lacks.
void RequireChannels(const Trace& trace, const std::vector<std::string>& required,
                     const std::string& source);

}  // namespace epsqc
