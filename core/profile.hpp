#pragma once
/// Benchmark profiles (interface.md "Profile files"): the model of one product variant and its
/// tests (excitation, sample rate), later also tolerance bands.
///
///   {"name": "sp-eps-paper",
///    "model": {"parameters": {...}, "effects": [...]},
///    "tests": {"pulse": {"excitation": {"type": "pulse", ...}, "sample_rate": 1000}, ...}}
///
/// Keys this version does not interpret (bands, history, ...) are kept and written back.

#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "core/excitation.hpp"
#include "core/model.hpp"

namespace epsqc {

struct TestSpec {
  std::string name;
  Excitation excitation;
  double sample_rate = 1000.0;                      ///< [Hz]
  nlohmann::json extra = nlohmann::json::object();  ///< other keys, kept verbatim
};

struct Profile {
  std::string name;
  Model model = Model::Paper();
  std::map<std::string, TestSpec> tests;
  nlohmann::json extra = nlohmann::json::object();  ///< other top-level keys, kept verbatim

  /// The test of that name; throws InputError naming the profile and listing its tests.
  const TestSpec& Test(const std::string& name, const std::string& source = "") const;
};

/// Parses a profile document; `source` names it in errors (file name).
Profile ParseProfile(const nlohmann::json& j, const std::string& source);
/// Reads and parses a profile file; JSON syntax errors name the line and column.
Profile LoadProfile(const std::string& path);
nlohmann::json ProfileToJson(const Profile& profile);
/// Writes the profile as indented JSON; throws InputError if the file cannot be written.
void SaveProfile(const Profile& profile, const std::string& path);

}  // namespace epsqc
