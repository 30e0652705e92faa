#pragma once
/// Benchmark profiles (interface.md "Profile files"): the model of one product variant and its
/// tests (excitation, sample rate, tolerance bands).
///
///   {"name": "sp-eps-paper",
///    "model": {"parameters": {...}, "effects": [...]},
///    "tests": {"pulse": {"excitation": {"type": "pulse", ...}, "sample_rate": 1000,
///                        "bands": {...}}, ...}}
///
/// Keys this version does not interpret (history, ...) are kept and written back.

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/common/bounded_json.hpp"
#include "core/model/bands.hpp"
#include "core/model/excitation.hpp"
#include "core/model/history.hpp"
#include "core/model/model.hpp"

namespace epsqc {

/// Bounds of every test a profile may define, checked when it is parsed (a stored profile, a
/// draft over HTTP, a file). They bound the work a request can cause through a profile: one
/// simulation of a test has at most kMaxSamplesPerTest outputs over at most kMaxTestDuration,
/// and a station's trace on that grid at most that many samples. An EOL benchmark is a pulse
/// or a chirp of seconds at ~1 kHz (the paper's: 2 s and 10 s), far inside them.
inline constexpr double kMaxTestDuration = 600.0;  ///< [s]
inline constexpr double kMaxSampleRate = 100e3;    ///< [Hz]
/// duration x sample_rate + 1: e.g. 200 s at 1 kHz, or 20 s at 10 kHz.
inline constexpr std::size_t kMaxSamplesPerTest = 200001;
/// Tests in one profile.
inline constexpr std::size_t kMaxTests = 16;

/// The shape a profile document may have: a measured excitation's samples (t and T_in) per
/// test, and room for the model, bands and history.
inline constexpr JsonLimits kProfileJsonLimits{
    .max_depth = 32, .max_values = 2 * kMaxSamplesPerTest + 100000, .max_string = 64 * 1024};

/// Bounds of a profile's `probable_causes.max_evaluations` (Profile::cause_max_evaluations):
/// fewer would screen nothing useful, more would let a profile hold a worker for minutes.
inline constexpr int kMinCauseEvaluations = 10;
inline constexpr int kMaxCauseEvaluations = 10000;

struct TestSpec {
  std::string name;
  Excitation excitation;
  double sample_rate = 1000.0;  ///< [Hz]
  /// `bands` (core/model/bands.hpp), parsed with the profile; absent: none (and none written).
  std::optional<TestBands> bands;
  nlohmann::json extra = nlohmann::json::object();  ///< other keys, kept verbatim
};

struct Profile {
  std::string name;
  Model model = Model::Paper();
  std::map<std::string, TestSpec> tests;
  /// The model history (`history`, core/model/history.hpp), oldest first; empty: none (and
  /// none written).
  std::vector<HistoryEntry> history;
  /// `test_plan`: the tests a unit must pass, in the order a station runs them (a unit's
  /// verdict, core/eol/unit_verdict.hpp); absent in the document: every test, by name.
  std::vector<std::string> test_plan;
  /// `probable_causes: {"max_evaluations": N}`: the work bound of a failed unit's probable-cause
  /// search in model evaluations (FindProbableCauses, core/ident/screening.hpp), an integer in
  /// [kMinCauseEvaluations, kMaxCauseEvaluations]; 0: absent in the document (the search's
  /// default, kDefaultCauseEvaluations), and not written.
  int cause_max_evaluations = 0;
  nlohmann::json extra = nlohmann::json::object();  ///< other top-level keys, kept verbatim

  /// The test of that name; throws InputError naming the profile and listing its tests.
  const TestSpec& Test(const std::string& name, const std::string& source = "") const;
};

/// Parses a profile document; `source` names it in errors (file name).
Profile ParseProfile(const nlohmann::json& j, const std::string& source);
/// The test plan of a profile document (its `test_plan`, or every test by name), checked as
/// ParseProfile checks it, without parsing the model: for a stored version's plan.
std::vector<std::string> TestPlanOfDocument(const nlohmann::json& doc, const std::string& source);
/// Reads and parses a profile file; JSON syntax errors name the line and column.
Profile LoadProfile(const std::string& path);
nlohmann::json ProfileToJson(const Profile& profile);
/// Writes the profile as indented JSON; throws InputError if the file cannot be written.
void SaveProfile(const Profile& profile, const std::string& path);

}  // namespace epsqc
