#pragma once
/// The HTML report of `epsqc compare`: the CompareReport (core/lab/compare.hpp) as a Document.

#include "core/lab/compare.hpp"
#include "server/report/html.hpp"

namespace epsqc::report {

/// Summary tables, then per trace: its tables of numbers, measured-vs-model overlays with the
/// residual under each, and every signature plot (residual vs omega_pg and v_r, motor order
/// spectrum, chirp amplitude ratio and phase, autocorrelation, cross-correlation with T_in,
/// T_tb-theta_sw loop). Time series are kept at full rate (1 kHz: ~1-2 MB for pulse + chirp).
Document BuildCompareDocument(const CompareReport& report);

}  // namespace epsqc::report
