// Model structure: parameter addressing, bounds, effects, JSON round trip, profiles.

#include <gtest/gtest.h>

#include <fstream>
#include <functional>

#include "core/common/error.hpp"
#include "core/effects/registry.hpp"
#include "core/model/profile.hpp"
#include "tests/support/test_util.hpp"

namespace epsqc {
namespace {

using nlohmann::json;
using testing::PaperProfile;

json WithBacklash() {
  return {{"parameters", {{"h_pg", 0.6}}},
          {"effects",
           {{{"type", "lugre_worm"}}, {{"type", "rack_backlash"}, {"params", {{"b", 0.01}}}}}}};
}

TEST(Model, NominalModelHasNineStates) {
  const Model m = PaperProfile().model;
  EXPECT_EQ(m.num_states(), 9);
  EXPECT_EQ(m.StateName(8), "lugre_worm.z");
  EXPECT_EQ(m.Without("lugre_worm").num_states(), 8);
}

TEST(Model, ParametersAreAddressedByOneName) {
  Model m = Model::FromJson(WithBacklash(), "p.json");
  const std::size_t h_pg = m.ParameterIndex("h_pg");
  const std::size_t b = m.ParameterIndex("rack_backlash.b");
  const std::size_t F_C = m.ParameterIndex("lugre_worm.F_C");
  EXPECT_DOUBLE_EQ(m.nominal()[h_pg], 0.6);
  EXPECT_DOUBLE_EQ(m.nominal()[b], 0.01);
  EXPECT_DOUBLE_EQ(m.nominal()[F_C], 1.0);
  EXPECT_EQ(m.ParameterName(b), "rack_backlash.b");
  EXPECT_EQ(m.ParameterSpec(b).unit, "rad");
  EXPECT_EQ(m.ParameterSpec(h_pg).unit, "N*m*s/rad");
  m.SetParameter(b, 0.02);
  EXPECT_DOUBLE_EQ(m.nominal()[b], 0.02);
  EXPECT_THROW(m.SetParameter(b, -1.0), InputError);
  EXPECT_EQ(m.FindParameter("rack_backlash.x"), -1);
  EXPECT_EQ(m.FindParameter("J_xx"), -1);
  try {
    m.ParameterIndex("lugre_worm.F_X", "fit", "--free");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown parameter 'lugre_worm.F_X'"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("lugre_worm.F_C"), std::string::npos);  // lists known
  }
}

TEST(Model, EveryParameterHasUnitDocAndBounds) {
  const Model m = Model::FromJson(WithBacklash(), "p.json");
  for (std::size_t k = 0; k < m.num_parameters(); ++k) {
    const ParamSpec& s = m.ParameterSpec(k);
    EXPECT_FALSE(s.unit.empty()) << m.ParameterName(k);
    EXPECT_FALSE(s.doc.empty()) << m.ParameterName(k);
    EXPECT_LE(s.lower, s.upper) << m.ParameterName(k);
    EXPECT_EQ(CheckParamValue(s, m.nominal()[k]), "") << m.ParameterName(k);
  }
}

TEST(Model, RejectsNonPositiveInertiaNamingTheField) {
  for (double bad : {-0.03, 0.0}) {
    try {
      Model::FromJson({{"parameters", {{"J_sw", bad}}}}, "p.json");
      FAIL();
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), "p.json");
      EXPECT_EQ(e.location(), "field model.parameters.J_sw");
      EXPECT_NE(e.problem().find("must be > 0"), std::string::npos);
    }
  }
}

TEST(Model, RejectsDuplicateEffectNames) {
  const json j = {{"effects", {{{"type", "rack_coulomb"}}, {{"type", "rack_coulomb"}}}}};
  EXPECT_THROW(Model::FromJson(j, "p.json"), InputError);
  const json named = {
      {"effects", {{{"type", "rack_coulomb"}}, {{"type", "rack_coulomb"}, {"name", "seal"}}}}};
  const Model m = Model::FromJson(named, "p.json");
  EXPECT_GE(m.FindParameter("seal.F"), 0);
}

TEST(Model, WithoutRemovesAnEffectAndItsParameters) {
  const Model m = Model::FromJson(WithBacklash(), "p.json");
  const Model w = m.Without("lugre_worm");
  EXPECT_EQ(w.FindParameter("lugre_worm.F_C"), -1);
  EXPECT_DOUBLE_EQ(w.nominal()[w.ParameterIndex("rack_backlash.b")], 0.01);
  EXPECT_DOUBLE_EQ(w.nominal()[w.ParameterIndex("h_pg")], 0.6);
  EXPECT_THROW(m.Without("motor_cogging"), InputError);
}

TEST(Model, JsonRoundTripKeepsEverything) {
  const Model m = Model::FromJson(WithBacklash(), "p.json");
  const Model again = Model::FromJson(m.ToJson(), "round-trip");
  ASSERT_EQ(again.num_parameters(), m.num_parameters());
  for (std::size_t k = 0; k < m.num_parameters(); ++k) {
    EXPECT_EQ(again.ParameterName(k), m.ParameterName(k));
    EXPECT_DOUBLE_EQ(again.nominal()[k], m.nominal()[k]);
  }
}

TEST(Profile, ShippedProfileHasBothTestsWithSpecDefaults) {
  const Profile& p = PaperProfile();
  EXPECT_EQ(p.name, "sp-eps-paper");
  const TestSpec& pulse = p.Test("pulse");
  EXPECT_EQ(pulse.excitation.type(), Excitation::Type::kPulse);
  EXPECT_DOUBLE_EQ(pulse.excitation.duration(), 2.0);
  EXPECT_DOUBLE_EQ(pulse.excitation.Torque(0.1), 0.1);
  EXPECT_DOUBLE_EQ(pulse.excitation.Torque(0.6), 0.0);
  EXPECT_DOUBLE_EQ(pulse.sample_rate, 1000.0);
  const TestSpec& chirp = p.Test("chirp");
  EXPECT_DOUBLE_EQ(chirp.excitation.duration(), 10.0);
  EXPECT_NEAR(chirp.excitation.Torque(0.5), 0.1 * std::sin(2 * M_PI * 0.9 * 0.25), 1e-15);
  // The profile's parameters are the paper's, as the built-in table has them.
  const Model paper = Model::Paper();
  for (std::size_t k = 0; k < paper.num_parameters(); ++k) {
    EXPECT_NEAR(p.model.nominal()[k], paper.nominal()[k], 1e-12 * std::abs(paper.nominal()[k]))
        << paper.ParameterName(k);
  }
  EXPECT_THROW(p.Test("step"), InputError);
}

TEST(Profile, InvalidJsonNamesLineAndColumn) {
  const std::string path = ::testing::TempDir() + "/bad_profile.json";
  {
    std::ofstream out(path);
    out << "{\n  \"name\": \"x\",\n  \"model\": {\"parameters\": {\"J_sw\": NaN}}\n}\n";
  }
  try {
    LoadProfile(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), path);
    EXPECT_NE(e.location().find("line 3"), std::string::npos) << e.what();
  }
}

TEST(Profile, OverflowingNumberIsRejected) {
  // In a file, 1e999 is a JSON error with its line and column...
  const std::string path = ::testing::TempDir() + "/inf_profile.json";
  {
    std::ofstream out(path);
    out << "{\"name\": \"x\",\n \"model\": {\"parameters\": {\"k_tb\": 1e999}}}\n";
  }
  try {
    LoadProfile(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(e.location().find("line 2"), std::string::npos) << e.what();
  }
  // ...and an infinite value that reaches the model (from code) is rejected by field.
  json j = ProfileToJson(PaperProfile());
  j["model"]["parameters"]["k_tb"] = std::numeric_limits<double>::infinity();
  try {
    ParseProfile(j, "p.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.location(), "field model.parameters.k_tb");
    EXPECT_NE(e.problem().find("finite"), std::string::npos);
  }
}

TEST(Profile, UnknownKeysAreKeptAndWrittenBack) {
  json j = ProfileToJson(PaperProfile());
  j["bands"] = {{"T_tb", 0.05}};
  j["tests"]["pulse"]["station_note"] = "clamp at 20 N";
  const Profile p = ParseProfile(j, "p.json");
  const json back = ProfileToJson(p);
  EXPECT_EQ(back["bands"], j["bands"]);
  EXPECT_EQ(back["tests"]["pulse"]["station_note"], "clamp at 20 N");
}

// A two-version history as the lab writes it.
json TwoVersions() {
  const json model = ProfileToJson(PaperProfile())["model"];
  return json::array({{{"version", 1},
                       {"change", "initial model"},
                       {"date", "2026-12-14T09:00:00Z"},
                       {"model", model},
                       {"traces", {"pulse.csv"}},
                       {"noise", {{"T_tb", 0.005}}},
                       {"error", {{"pulse", {{"T_tb", 0.021}, {"theta_sw", 0.0006}}}}}},
                      {{"version", 2},
                       {"change", "added rack_backlash"},
                       {"date", "2026-12-14T09:10:00Z"},
                       {"model", model},
                       {"traces", {"pulse.csv"}},
                       {"noise", {{"T_tb", 0.005}}},
                       {"error", {{"pulse", {{"T_tb", 0.006}, {"theta_sw", 0.0005}}}}}}});
}

TEST(Profile, TheHistoryIsTypedProfileDataAndRoundTrips) {
  json j = ProfileToJson(PaperProfile());
  EXPECT_FALSE(j.contains("history"));  // none: none written
  j["history"] = TwoVersions();
  const Profile p = ParseProfile(j, "p.json");
  ASSERT_EQ(p.history.size(), 2u);
  EXPECT_EQ(p.history[1].version, 2);
  EXPECT_EQ(p.history[1].change, "added rack_backlash");
  EXPECT_DOUBLE_EQ(p.history[1].error.at("pulse").at("T_tb"), 0.006);
  EXPECT_DOUBLE_EQ(p.history[0].noise.at("T_tb"), 0.005);
  EXPECT_FALSE(p.extra.contains("history"));
  EXPECT_EQ(ProfileToJson(p)["history"], j["history"]);
}

TEST(Profile, AMalformedHistoryIsRefusedWithItsFieldWhenTheProfileIsRead) {
  struct Case {
    const char* what;
    std::function<void(json&)> spoil;
    std::string location, problem;
  };
  const std::vector<Case> cases = {
      {"not an array",
       [](json& h) {
         h = {{"version", 1}};
       },
       "field history", "array"},
      {"an entry that is not an object", [](json& h) { h[1] = 7; }, "field history[1]",
       "not an object"},
      {"no version", [](json& h) { h[0].erase("version"); }, "field history[0].version",
       "whole number"},
      {"a fractional version", [](json& h) { h[0]["version"] = 1.5; }, "field history[0].version",
       "whole number"},
      {"versions out of order", [](json& h) { h[1]["version"] = 1; }, "field history[1].version",
       "increase"},
      {"no error", [](json& h) { h[1].erase("error"); }, "field history[1].error",
       "needs version and error"},
      {"a negative error", [](json& h) { h[1]["error"]["pulse"]["T_tb"] = -1; },
       "field history[1].error.pulse.T_tb", ">= 0"},
      {"an error that is text", [](json& h) { h[0]["error"]["pulse"]["theta_sw"] = "small"; },
       "field history[0].error.pulse.theta_sw", "finite number"},
      {"a noise level per test", [](json& h) { h[0]["noise"] = 0.005; }, "field history[0].noise",
       "object"},
      {"a trace that is not a name", [](json& h) { h[1]["traces"][0] = 3; },
       "field history[1].traces[0]", "string"},
      {"a model that is not an object", [](json& h) { h[0]["model"] = "paper"; },
       "field history[0].model", "object"},
      {"a change that is not text", [](json& h) { h[0]["change"] = 1; }, "field history[0].change",
       "string"},
  };
  for (const Case& c : cases) {
    json j = ProfileToJson(PaperProfile());
    j["history"] = TwoVersions();
    c.spoil(j["history"]);
    try {
      ParseProfile(j, "p.json");
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), "p.json") << c.what;
      EXPECT_EQ(e.location(), c.location) << c.what << ": " << e.what();
      EXPECT_NE(e.problem().find(c.problem), std::string::npos) << c.what << ": " << e.what();
    }
  }
}

}  // namespace
}  // namespace epsqc
