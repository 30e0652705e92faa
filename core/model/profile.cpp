#include "core/model/profile.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/common/bounded_json.hpp"
#include "core/common/error.hpp"
#include "core/common/format.hpp"

namespace epsqc {

const TestSpec& Profile::Test(const std::string& test, const std::string& source) const {
  const auto it = tests.find(test);
  if (it != tests.end()) return it->second;
  std::string known;
  for (const auto& [n, t] : tests) known += (known.empty() ? "" : ", ") + n;
  throw InputError(source, "test '" + test + "'",
                   "profile " + name + " has no such test (it has: " + known + ")");
}

namespace {

// `test_plan`: the tests a unit must pass, each a test of the profile, each once, in the order
// a station runs them; absent: every test, by name.
template <typename Tests>
std::vector<std::string> ParseTestPlan(const nlohmann::json& j, const Tests& tests,
                                       const std::string& source) {
  std::vector<std::string> plan;
  if (!j.contains("test_plan")) {
    for (const auto& [name, test] : tests.items()) plan.push_back(name);
    return plan;
  }
  const nlohmann::json& tp = j["test_plan"];
  if (!tp.is_array() || tp.empty()) {
    throw InputError(source, "field test_plan",
                     "must be a non-empty array of the profile's test names, got " +
                         tp.dump().substr(0, 80));
  }
  for (std::size_t i = 0; i < tp.size(); ++i) {
    const std::string where = "field test_plan[" + std::to_string(i) + "]";
    if (!tp[i].is_string()) throw InputError(source, where, "must be a test name (a string)");
    const std::string name = tp[i].get<std::string>();
    if (!tests.contains(name)) {
      std::string known;
      for (const auto& [n, t] : tests.items()) known += (known.empty() ? "" : ", ") + n;
      throw InputError(source, where,
                       "'" + name.substr(0, 128) + "' is not a test of the profile (its tests: " +
                           known + ")");
    }
    if (std::find(plan.begin(), plan.end(), name) != plan.end()) {
      throw InputError(source, where, "'" + name + "' is listed twice");
    }
    plan.push_back(name);
  }
  return plan;
}

// `probable_causes`: {"max_evaluations": N}, the work bound of the probable-cause search; 0 when
// absent.
int ParseCauseMaxEvaluations(const nlohmann::json& j, const std::string& source) {
  if (!j.contains("probable_causes")) return 0;
  const nlohmann::json& pc = j["probable_causes"];
  if (!pc.is_object()) {
    throw InputError(source, "field probable_causes",
                     "must be an object such as {\"max_evaluations\": 250}, got " +
                         pc.dump().substr(0, 80));
  }
  for (const auto& [key, value] : pc.items()) {
    if (key != "max_evaluations") {
      throw InputError(source, "field probable_causes." + key.substr(0, 64),
                       "is not a setting of the probable-cause search (known: max_evaluations)");
    }
  }
  if (!pc.contains("max_evaluations")) {
    throw InputError(source, "field probable_causes.max_evaluations",
                     "missing (the search's work bound in model evaluations)");
  }
  const nlohmann::json& v = pc["max_evaluations"];
  const std::string range =
      "[" + std::to_string(kMinCauseEvaluations) + ", " + std::to_string(kMaxCauseEvaluations) + "]";
  if (!v.is_number() || !std::isfinite(v.get<double>()) ||
      v.get<double>() != std::floor(v.get<double>())) {
    throw InputError(source, "field probable_causes.max_evaluations",
                     "must be a whole number of model evaluations in " + range + ", got " +
                         v.dump().substr(0, 80));
  }
  const double n = v.get<double>();
  if (n < kMinCauseEvaluations || n > kMaxCauseEvaluations) {
    throw InputError(source, "field probable_causes.max_evaluations",
                     "is " + v.dump().substr(0, 40) + " model evaluations, outside " + range);
  }
  return static_cast<int>(n);
}

}  // namespace

Profile ParseProfile(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) throw InputError(source, "", "a profile must be a JSON object");
  Profile p;
  if (!j.contains("name") || !j["name"].is_string() || j["name"].get<std::string>().empty()) {
    throw InputError(source, "field name", "missing profile name (a non-empty string)");
  }
  p.name = j["name"].get<std::string>();
  if (!j.contains("model")) throw InputError(source, "field model", "missing model");
  p.model = Model::FromJson(j["model"], source, "model");
  if (!j.contains("tests") || !j["tests"].is_object() || j["tests"].empty()) {
    throw InputError(source, "field tests", "missing tests (an object with at least one test)");
  }
  if (j["tests"].size() > kMaxTests) {
    throw InputError(source, "field tests",
                     "has " + std::to_string(j["tests"].size()) + " tests; at most " +
                         std::to_string(kMaxTests) + " are allowed");
  }
  for (const auto& [name, tj] : j["tests"].items()) {
    const std::string where = "tests." + name;
    if (!tj.is_object()) throw InputError(source, "field " + where, "must be an object");
    TestSpec t;
    t.name = name;
    if (!tj.contains("excitation")) {
      throw InputError(source, "field " + where + ".excitation", "missing excitation");
    }
    t.excitation = Excitation::FromJson(tj["excitation"], source, where + ".excitation");
    if (tj.contains("sample_rate")) {
      const auto& sr = tj["sample_rate"];
      if (!sr.is_number() || !std::isfinite(sr.get<double>()) || !(sr.get<double>() > 0)) {
        throw InputError(source, "field " + where + ".sample_rate",
                         "must be a positive number of Hz, got " + sr.dump());
      }
      t.sample_rate = sr.get<double>();
    }
    if (t.sample_rate > kMaxSampleRate) {
      throw InputError(source, "field " + where + ".sample_rate",
                       "must be at most " + FormatNumber(kMaxSampleRate) + " Hz, got " +
                           FormatNumber(t.sample_rate));
    }
    const double duration = t.excitation.duration();
    if (duration > kMaxTestDuration) {
      throw InputError(source, "field " + where + ".excitation.duration",
                       "must be at most " + FormatNumber(kMaxTestDuration) + " s, got " +
                           FormatNumber(duration));
    }
    // The outputs of one simulation, and the samples of a station's trace of this test.
    if (duration * t.sample_rate + 1 > static_cast<double>(kMaxSamplesPerTest)) {
      throw InputError(source, "field " + where,
                       "duration x sample_rate gives " +
                           FormatNumber(duration * t.sample_rate + 1, 7) + " samples; at most " +
                           std::to_string(kMaxSamplesPerTest) + " are allowed a test");
    }
    for (const auto& [key, value] : tj.items()) {
      if (key != "excitation" && key != "sample_rate" && key != "bands") t.extra[key] = value;
    }
    p.tests.emplace(name, std::move(t));
  }
  // The bands after every test's excitation and sample rate (a malformed test is named first);
  // the channels and parameters they name are checked against the model when a check is
  // prepared (CheckBandsAgainstModel, core/eol/check.hpp).
  for (const auto& [name, tj] : j["tests"].items()) {
    if (tj.contains("bands")) {
      p.tests.at(name).bands = ParseBands(tj["bands"], source, "tests." + name + ".bands");
    }
  }
  if (j.contains("history")) p.history = ParseHistory(j["history"], source);
  p.test_plan = ParseTestPlan(j, j["tests"], source);
  p.cause_max_evaluations = ParseCauseMaxEvaluations(j, source);
  for (const auto& [key, value] : j.items()) {
    if (key != "name" && key != "model" && key != "tests" && key != "history" &&
        key != "test_plan" && key != "probable_causes") {
      p.extra[key] = value;
    }
  }
  return p;
}

std::vector<std::string> TestPlanOfDocument(const nlohmann::json& doc, const std::string& source) {
  if (!doc.is_object() || !doc.contains("tests") || !doc["tests"].is_object()) {
    throw InputError(source, "field tests", "missing tests (an object)");
  }
  return ParseTestPlan(doc, doc["tests"], source);
}

Profile LoadProfile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open profile file");
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  nlohmann::json j;
  try {
    j = ParseBoundedJson(text, kProfileJsonLimits);
  } catch (const JsonLimitError& e) {
    std::string location = e.field().empty() ? "" : "field " + e.field();
    // A number no double holds ("parsing '1e999'"): also the line and column of the literal.
    const std::size_t q1 = e.problem().find('\''), q2 = e.problem().rfind('\'');
    if (q1 != std::string::npos && q2 > q1) {
      const std::size_t at = text.find(e.problem().substr(q1 + 1, q2 - q1 - 1));
      if (at != std::string::npos) {
        const std::size_t line = 1 + std::count(text.begin(), text.begin() + at, '\n');
        const std::size_t line_start = text.rfind('\n', at);
        const std::size_t col = at - (line_start == std::string::npos ? 0 : line_start + 1) + 1;
        location += (location.empty() ? "" : ", ") + std::string("line ") + std::to_string(line) +
                    ", column " + std::to_string(col);
      }
    }
    throw InputError(path, location, e.problem());
  } catch (const nlohmann::json::parse_error& e) {
    // Translate the byte offset into a line and column.
    const std::size_t at = std::min<std::size_t>(e.byte == 0 ? 0 : e.byte - 1, text.size());
    std::size_t line = 1, col = 1;
    for (std::size_t k = 0; k < at; ++k) {
      if (text[k] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    // nlohmann: "[json.exception.parse_error.101] parse error at line L, column C: syntax
    // error while parsing value - invalid literal; last read: '...'": keep the part after the
    // position, which says what is wrong.
    std::string what = e.what();
    const std::size_t start = what.find(": ", what.find("parse error"));
    if (start != std::string::npos) what = what.substr(start + 2);
    throw InputError(path, "line " + std::to_string(line) + ", column " + std::to_string(col),
                     "invalid JSON: " + what);
  } catch (const nlohmann::json::exception& e) {
    // E.g. "number overflow parsing '1e999'": locate the quoted literal in the text.
    std::string what = e.what();
    const std::size_t q1 = what.find('\''), q2 = what.rfind('\'');
    std::string location;
    if (q1 != std::string::npos && q2 > q1) {
      const std::size_t at = text.find(what.substr(q1 + 1, q2 - q1 - 1));
      if (at != std::string::npos) {
        const std::size_t line = 1 + std::count(text.begin(), text.begin() + at, '\n');
        const std::size_t line_start = text.rfind('\n', at);
        const std::size_t col = at - (line_start == std::string::npos ? 0 : line_start + 1) + 1;
        location = "line " + std::to_string(line) + ", column " + std::to_string(col);
      }
    }
    const std::size_t bracket = what.find("] ");
    if (bracket != std::string::npos) what = what.substr(bracket + 2);
    throw InputError(path, location, "invalid JSON: " + what + " (numbers must be finite)");
  }
  return ParseProfile(j, path);
}

nlohmann::json ProfileToJson(const Profile& p) {
  nlohmann::json j = p.extra;
  j["name"] = p.name;
  j["model"] = p.model.ToJson();
  nlohmann::json tests = nlohmann::json::object();
  for (const auto& [name, t] : p.tests) {
    nlohmann::json tj = t.extra;
    tj["excitation"] = t.excitation.ToJson();
    tj["sample_rate"] = t.sample_rate;
    if (t.bands) tj["bands"] = *t.bands;
    tests[name] = tj;
  }
  j["tests"] = tests;
  if (!p.history.empty()) j["history"] = HistoryToJson(p.history);
  // Written when it is not the default (every test, by name), so a document round-trips.
  std::vector<std::string> every_test;
  for (const auto& [name, t] : p.tests) every_test.push_back(name);
  if (p.test_plan != every_test) j["test_plan"] = p.test_plan;
  if (p.cause_max_evaluations > 0) {
    j["probable_causes"] = {{"max_evaluations", p.cause_max_evaluations}};
  }
  return j;
}

void SaveProfile(const Profile& profile, const std::string& path) {
  std::ofstream out(path);
  if (!out) throw InputError(path, "", "cannot write profile file");
  out << ProfileToJson(profile).dump(2) << '\n';
  if (!out) throw InputError(path, "", "error while writing profile file");
}

}  // namespace epsqc
