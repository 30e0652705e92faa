#pragma once
/// Web assets embedded into the binary at build time (server/report/embed_assets.cmake), so a
/// report opens offline: uPlot (server/web/package.json, pinned in package-lock.json).

#include <string_view>

namespace epsqc::report {

/// uPlot's minified IIFE build (defines the global `uPlot`).
std::string_view UplotJs();
/// uPlot's stylesheet.
std::string_view UplotCss();

}  // namespace epsqc::report
