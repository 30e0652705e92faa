#pragma once
/// `epsqc fit`: fit any named parameters of a profile's model (base, effect, or a user's
/// expression effect) to measurements, with standard errors, correlations and the error before
/// and after.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/ident/fit.hpp"

namespace epsqc {

struct ProfileFit {
  std::vector<std::string> free;  ///< parameter addresses, as requested
  std::map<std::string, double> noise;
  Deviations before, after;
  FitResult fit;
  Model model = Model::Paper();  ///< the profile's model with the fitted values
};

/// Fits `free` (addresses such as "h_pg", "centering.k") to the measurements. A parameter that
/// starts at 0 (a just-written expression effect) first gets a start value from a search over
/// decades within its bounds. Throws InputError for an unknown, repeated or discrete parameter;
/// numerical trouble is reported in fit.status / fit.warnings. Every simulation runs with
/// `simulation` (its deadline and stop flag): past them it throws DeadlineExceeded (Cancelled),
/// as a fit cut short has no result worth keeping.
ProfileFit FitProfile(const Profile& profile, const std::vector<Measurement>& runs,
                      const std::vector<std::string>& free, int threads = 0,
                      const SimulationOptions& simulation = LabSimulationOptions());

nlohmann::json ProfileFitToJson(const ProfileFit& f);
std::string ProfileFitText(const ProfileFit& f);

/// "fitted h_pg = 0.65 N*m*s/rad, ..." for the model history.
std::string FitChange(const ProfileFit& f);

}  // namespace epsqc
