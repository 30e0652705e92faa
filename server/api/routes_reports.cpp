// Shift reports: wired once server/report/shift_report lands.
#include "server/api/app.hpp"

namespace epsqc::api {
void AddReportRoutes(std::vector<Route>&) {}
}  // namespace epsqc::api
