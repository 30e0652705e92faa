#include "server/report/html.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/common/error.hpp"
#include "server/report/assets.hpp"

namespace epsqc::report {
namespace {

// A compact JSON number: 7 significant digits are plenty for a plot and keep the file small
// (nlohmann would write 17).
void AppendNumber(std::string& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  char buf[32];  // printf's %.7g, by to_chars: a chart's arrays are thousands of numbers
  const auto result = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 7);
  out.append(buf, result.ptr);
}

void AppendArray(std::string& out, const std::vector<double>& values) {
  out += '[';
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (k) out += ',';
    AppendNumber(out, values[k]);
  }
  out += ']';
}

// A JSON string, safe inside <script>: '<' '>' '&' as \u escapes so no "</script>" can appear.
void AppendString(std::string& out, std::string_view s) {
  std::string dumped = nlohmann::json(std::string(s)).dump();
  for (char c : dumped) {
    if (c == '<') {
      out += "\\u003c";
    } else if (c == '>') {
      out += "\\u003e";
    } else if (c == '&') {
      out += "\\u0026";
    } else {
      out += c;
    }
  }
}

std::string AxisLabel(const Axis& a) {
  return a.unit.empty() ? a.label : a.label + " [" + a.unit + "]";
}

void AppendChartJson(std::string& out, const Chart& c) {
  out += "{\"title\":";
  AppendString(out, c.title);
  out += ",\"x_label\":";
  AppendString(out, AxisLabel(c.x_axis));
  out += ",\"y_label\":";
  AppendString(out, AxisLabel(c.y_axis));
  out += ",\"height\":" + std::to_string(c.height) + ",\"sync\":";
  AppendString(out, c.sync);
  out += ",\"x\":";
  AppendArray(out, c.x);
  if (!c.x_labels.empty()) {
    out += ",\"x_labels\":[";
    for (std::size_t k = 0; k < c.x_labels.size(); ++k) {
      if (k) out += ',';
      AppendString(out, c.x_labels[k]);
    }
    out += ']';
  }
  out += ",\"series\":[";
  for (std::size_t s = 0; s < c.series.size(); ++s) {
    const Series& series = c.series[s];
    if (s) out += ',';
    out += "{\"label\":";
    AppendString(out, series.label);
    out += ",\"color\":";
    AppendString(out, series.color);
    out += std::string(",\"points\":") + (series.points ? "true" : "false");
    out += std::string(",\"markers\":") + (series.markers ? "true" : "false");
    if (!series.x.empty()) {
      out += ",\"x\":";
      AppendArray(out, series.x);
    }
    out += ",\"y\":";
    AppendArray(out, series.y);
    out += '}';
  }
  out += "]}";
}

// Builds the uPlot options from each chart's JSON and draws it. Shared x: uPlot's aligned mode
// (one x array, the legend shows values at the cursor); own x per series: mode 2 (x/y pairs).
constexpr std::string_view kScript = R"js(
(function () {
  const palette = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"];
  function draw() {
    const charts = JSON.parse(document.getElementById("chart-data").textContent);
    let drawn = 0;
    charts.forEach(function (c, i) {
      const el = document.getElementById("chart-" + i);
      const ownX = c.series.some(function (s) { return s.x !== undefined; });
      const width = Math.max(320, Math.min(1100, el.clientWidth || 900));
      const series = [{label: c.x_label}];
      c.series.forEach(function (s, k) {
        const color = s.color || palette[k % palette.length];
        const opt = {label: s.label, stroke: color, width: 1};
        if (s.points) {
          opt.paths = function () { return null; };
          opt.points = {show: true, size: 4, stroke: color, fill: color};
        } else {
          opt.points = s.markers ? {show: true, size: 6, stroke: color, fill: color} : {show: false};
        }
        if (ownX) opt.facets = [{scale: "x", auto: true}, {scale: "y", auto: true}];
        series.push(opt);
      });
      const opts = {
        title: c.title, width: width, height: c.height,
        scales: {x: {time: false}, y: {auto: true}},
        axes: [{label: c.x_label}, {label: c.y_label, size: 70}],
        series: series,
        legend: {live: !ownX},
      };
      if (c.x_labels) {
        // Categories at x = 0..n-1: label every step-th so that labels keep ~56 px apart.
        const labels = c.x_labels;
        const step = Math.max(1, Math.ceil(labels.length * 56 / width));
        opts.scales.x.range = [-0.5, labels.length - 0.5];
        opts.axes[0].splits = function () {
          return labels.map(function (l, k) { return k; }).filter(function (k) { return k % step === 0; });
        };
        opts.axes[0].values = function (u, splits) {
          return splits.map(function (v) { return labels[v] === undefined ? "" : labels[v]; });
        };
        series[0].value = function (u, v) { return v == null || labels[v] === undefined ? "" : labels[v]; };
      }
      let data;
      if (ownX) {
        opts.mode = 2;
        opts.cursor = {drag: {x: true, y: true}};
        data = [null].concat(c.series.map(function (s) { return [s.x, s.y]; }));
      } else {
        if (c.sync) opts.cursor = {sync: {key: c.sync}};
        data = [c.x].concat(c.series.map(function (s) { return s.y; }));
      }
      new uPlot(opts, data, el);
      drawn++;
    });
    document.body.dataset.rendered = String(drawn);
  }
  window.addEventListener("error", function (e) { document.body.dataset.error = String(e.message); });
  try { draw(); } catch (e) { document.body.dataset.error = String(e && e.message || e); throw e; }
})();
)js";

constexpr std::string_view kStyle = R"css(
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1140px; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 2em;
  border-bottom: 1px solid #ccc; } .subtitle { color: #555; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 2px 8px; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
caption { text-align: left; font-weight: 600; padding: 4px 0; }
th.l, td.l { text-align: left; white-space: nowrap; } th.w, td.w { text-align: left; }
.chart { margin: 0.8em 0; }
.figures { display: flex; flex-wrap: wrap; gap: 0.8em; margin: 0.8em 0; }
.figure { border: 1px solid #ccc; border-radius: 4px; padding: 0.4em 0.9em; min-width: 6em; }
.figure .value { font-size: 1.7em; font-weight: 600; } .figure .label { color: #555; font-size: 0.85em; }
@media print {
  body { color: #000; background: #fff; margin: 0; max-width: none; font-size: 10pt; }
  .subtitle, .figure .label { color: #000; }
  h2 { border-bottom-color: #000; break-after: avoid; page-break-after: avoid; }
  th { background: #fff; } th, td, .figure { border-color: #000; }
  thead { display: table-header-group; }
  tr, .figure, .figures { break-inside: avoid; page-break-inside: avoid; }
  caption { break-after: avoid; page-break-after: avoid; }
  .chart { break-inside: avoid; page-break-inside: avoid; }
  .chart .uplot, .chart .u-wrap { width: 100% !important; height: auto !important; }
  .chart canvas { width: 100% !important; height: auto !important; }
  .u-over, .u-under, .u-cursor-x, .u-cursor-y, .u-cursor-pt, .u-select { display: none !important; }
  .u-legend .u-value { display: none; }  /* the values at the cursor: screen only */
}
)css";

}  // namespace

std::string EscapeHtml(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string RenderHtml(const Document& document) {
  std::string html;
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>";
  html += EscapeHtml(document.title);
  html += "</title>\n<style>";
  html += UplotCss();
  html += kStyle;
  html += "</style>\n</head>\n<body>\n<h1>" + EscapeHtml(document.title) + "</h1>\n";
  if (!document.subtitle.empty()) {
    html += "<p class=\"subtitle\">" + EscapeHtml(document.subtitle) + "</p>\n";
  }
  std::string charts = "[";
  std::size_t chart_count = 0;
  for (const Section& section : document.sections) {
    html += "<section>\n<h2>" + EscapeHtml(section.heading) + "</h2>\n";
    for (const Block& block : section.blocks) {
      if (const auto* p = std::get_if<Paragraph>(&block)) {
        html += "<p>" + EscapeHtml(p->text) + "</p>\n";
      } else if (const auto* t = std::get_if<Table>(&block)) {
        html += "<table>\n";
        if (!t->caption.empty()) html += "<caption>" + EscapeHtml(t->caption) + "</caption>\n";
        const auto cell_open = [&](const char* tag, std::size_t column) {
          const char a = column < t->align.size() ? t->align[column] : 'd';
          return std::string("<") + tag +
                 (a == 'l'   ? " class=\"l\">"
                  : a == 'w' ? " class=\"w\">"
                             : ">");
        };
        html += "<thead><tr>";
        for (std::size_t c = 0; c < t->header.size(); ++c) {
          html += cell_open("th", c) + EscapeHtml(t->header[c]) + "</th>";
        }
        html += "</tr></thead>\n<tbody>\n";
        for (const auto& row : t->rows) {
          html += "<tr>";
          for (std::size_t c = 0; c < row.size(); ++c) {
            html += cell_open("td", c) + EscapeHtml(row[c]) + "</td>";
          }
          html += "</tr>\n";
        }
        html += "</tbody>\n</table>\n";
      } else if (const auto* f = std::get_if<Figures>(&block)) {
        html += "<div class=\"figures\">\n";
        for (const Figure& figure : f->items) {
          html += "<div class=\"figure\"";
          if (!figure.key.empty()) html += " data-key=\"" + EscapeHtml(figure.key) + "\"";
          html += "><div class=\"value\">" + EscapeHtml(figure.value) +
                  "</div><div class=\"label\">" + EscapeHtml(figure.label) + "</div></div>\n";
        }
        html += "</div>\n";
      } else if (const auto* c = std::get_if<Chart>(&block)) {
        if (chart_count) charts += ",\n";
        AppendChartJson(charts, *c);
        html += "<div class=\"chart\" id=\"chart-" + std::to_string(chart_count++) + "\"></div>\n";
      }
    }
    html += "</section>\n";
  }
  charts += "]";
  html += "<script type=\"application/json\" id=\"chart-data\">" + charts + "</script>\n";
  html += "<script>";
  html += UplotJs();
  html += "</script>\n<script>";
  html += kScript;
  html += "</script>\n</body>\n</html>\n";
  return html;
}

void WriteHtmlFile(const Document& document, const std::string& path) {
  const std::string html = RenderHtml(document);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw InputError(path, "--html", "cannot write the report file");
  out << html;
  out.close();
  if (!out) throw InputError(path, "--html", "writing the report file failed");
}

}  // namespace epsqc::report
