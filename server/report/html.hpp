#pragma once
/// Self-contained HTML reports: a Document is a title and sections; a section holds paragraphs,
/// tables and charts, in order. RenderHtml writes one file with uPlot (JS and CSS) inlined and
/// every chart's data in a `<script type="application/json">` block, so it opens offline.
/// All text is escaped. Generic on purpose: compare, diagnose and the model-history report
/// (error against version) are all documents of this shape.
///
/// The page prints on white with black text, each chart scaled to the page width and kept on one
/// page, table headers repeated on each page.
///
/// The page sets `document.body.dataset.rendered` to the number of charts drawn (and
/// `data-error` to the message if a script fails), which a headless browser test can read.

#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace epsqc::report {

struct Paragraph {
  std::string text;
};

struct Table {
  std::string caption;                         ///< may be empty
  std::vector<std::string> header;             ///< column names (with units)
  std::vector<std::vector<std::string>> rows;  ///< cells, already formatted
  /// One letter per column: 'l' text (left, kept on one line), 'w' long text (left, wraps),
  /// 'r' number (right). Columns beyond it: the first 'l', the others 'r'.
  std::string align = {};
};

struct Axis {
  std::string label;  ///< e.g. "T_tb"
  std::string unit;   ///< e.g. "N*m"; shown as "label [unit]"
};

/// One series: y over the chart's shared x, or over its own x (then the chart is drawn in
/// uPlot's x/y mode, e.g. for a hysteresis loop where x is not monotonic).
struct Series {
  std::string label;
  std::vector<double> y;
  std::vector<double> x;  ///< empty: the chart's x
  std::string color;      ///< CSS colour; empty: from the palette
  bool points = false;    ///< draw markers (scatter) instead of a line
  bool markers = false;   ///< a line with a marker on each point (points = false)
};

struct Chart {
  std::string title;
  Axis x_axis, y_axis;
  std::vector<double> x;  ///< shared x of the series (ascending); empty if each has its own
  /// Category labels: x must then be 0, 1, ..., n - 1 and the axis shows labels[x] (e.g. the
  /// local clock hour "06:00"), thinned out when they would crowd.
  std::vector<std::string> x_labels;
  std::vector<Series> series;
  int height = 260;  ///< [px]
  std::string sync;  ///< charts with the same non-empty key share the cursor
};

/// A key figure shown large, e.g. {"first-pass yield", "93.8 %"}; `key` (may be empty) becomes
/// the element's `data-key`, for scripts and tests.
struct Figure {
  std::string label, value, key;
};

/// A row of key figures: a report's headline.
struct Figures {
  std::vector<Figure> items;
};

using Block = std::variant<Paragraph, Table, Chart, Figures>;

struct Section {
  std::string heading;
  std::vector<Block> blocks;
};

struct Document {
  std::string title;
  std::string subtitle;  ///< e.g. profile and files; may be empty
  std::vector<Section> sections;
};

/// `text` with & < > " ' replaced by entities.
std::string EscapeHtml(std::string_view text);

/// The whole page. Non-finite values are written as null (a gap in the chart).
std::string RenderHtml(const Document& document);

/// Writes RenderHtml(document) to `path`; throws InputError naming the file if it cannot.
void WriteHtmlFile(const Document& document, const std::string& path);

}  // namespace epsqc::report
