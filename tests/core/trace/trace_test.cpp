#include "core/trace/trace.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/common/error.hpp"
#include "core/model/units.hpp"

namespace epsqc {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
const std::string kSrc = "bench/run1.csv";

// Parses `text`, expects an InputError and returns it.
InputError ParseError(const std::string& text) {
  try {
    ParseTraceCsv(text, kSrc);
  } catch (const InputError& e) {
    return e;
  }
  ADD_FAILURE() << "no InputError for:\n" << text;
  return InputError("", "", "");
}

// The message is one line, names the source and contains every fragment.
void ExpectMessage(const InputError& e, const std::vector<std::string>& fragments) {
  const std::string what = e.what();
  EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  EXPECT_EQ(e.source(), kSrc);
  EXPECT_TRUE(what.starts_with(kSrc + ": ")) << what;
  for (const std::string& f : fragments) {
    EXPECT_NE(what.find(f), std::string::npos) << "'" << f << "' not in: " << what;
  }
}

// ---------------------------------------------------------------------------------------------
// Units

TEST(Units, ChannelTableListsAllSpecChannelsInOrder) {
  const std::vector<std::string> expected = {
      "t",        "T_in",     "T_dr", "theta_sw", "theta_pg", "theta_em", "x_r", "omega_sw",
      "omega_pg", "omega_em", "v_r",  "alpha_sw", "T_tb",     "z",        "F_f", "T_f"};
  ASSERT_EQ(Channels().size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(Channels()[i].name, expected[i]);
    EXPECT_FALSE(Channels()[i].meaning.empty()) << expected[i];
    EXPECT_EQ(FindChannel(expected[i]), &Channels()[i]);
  }
  EXPECT_EQ(FindChannel("theta"), nullptr);
  EXPECT_EQ(FindChannel("T_tb")->si_unit, "N*m");
  EXPECT_EQ(FindChannel("alpha_sw")->si_unit, "rad/s^2");
  EXPECT_EQ(FindChannel("z")->quantity, Quantity::kLength);
  EXPECT_EQ(FindChannel("z")->si_unit, "m");
  EXPECT_EQ(FindChannel("F_f")->quantity, Quantity::kForce);
  EXPECT_EQ(FindChannel("F_f")->si_unit, "N");
  EXPECT_EQ(FindChannel("T_f")->quantity, Quantity::kTorque);
  EXPECT_EQ(FindChannel("omega_em")->si_unit, "rad/s");
  EXPECT_EQ(FindChannel("v_r")->si_unit, "m/s");
}

TEST(Units, EveryAcceptedUnitHasTheRightFactor) {
  struct Case {
    std::string channel, unit;
    double factor;
  };
  const std::vector<Case> cases = {
      {"t", "", 1.0},
      {"t", "s", 1.0},
      {"t", "ms", 1e-3},
      {"theta_sw", "rad", 1.0},
      {"theta_pg", "deg", kDeg},
      {"x_r", "m", 1.0},
      {"x_r", "mm", 1e-3},
      {"z", "mm", 1e-3},
      {"T_in", "N*m", 1.0},
      {"T_in", "Nm", 1.0},
      {"T_tb", "N\xC2\xB7m", 1.0},
      {"T_dr", "N.m", 1.0},
      {"T_f", "N*mm", 1e-3},
      {"F_f", "N", 1.0},
      {"F_f", "kN", 1e3},
      {"omega_sw", "rad/s", 1.0},
      {"omega_pg", "deg/s", kDeg},
      {"omega_em", "rpm", 2.0 * std::numbers::pi / 60.0},
      {"v_r", "m/s", 1.0},
      {"v_r", "mm/s", 1e-3},
      {"alpha_sw", "rad/s^2", 1.0},
      {"alpha_sw", "rad/s2", 1.0},
      {"alpha_sw", "rad/s\xC2\xB2", 1.0},
      {"alpha_sw", "deg/s^2", kDeg},
      {"alpha_sw", "deg/s2", kDeg},
      {"alpha_sw", "deg/s\xC2\xB2", kDeg},
  };
  for (const Case& c : cases) {
    EXPECT_DOUBLE_EQ(ToSiFactor(c.channel, c.unit, kSrc, "here"), c.factor)
        << c.channel << "[" << c.unit << "]";
  }
  // Every channel's own SI unit is accepted with factor 1.
  for (const ChannelInfo& c : Channels()) {
    EXPECT_EQ(ToSiFactor(c.name, c.si_unit, kSrc, "here"), 1.0) << c.name;
  }
}

TEST(Units, ParsedValuesAreConvertedToSi) {
  const Trace trace = ParseTraceCsv(
      "t[ms],x_r[mm],omega_em[rpm],T_f[N*mm],F_f[kN],alpha_sw[deg/s^2]\n"
      "0,0,0,0,0,0\n"
      "500,12.5,60,250,1.5,90\n",
      kSrc);
  ASSERT_EQ(trace.num_samples(), 2u);
  EXPECT_DOUBLE_EQ(trace.channel("t")[1], 0.5);
  EXPECT_DOUBLE_EQ(trace.channel("x_r")[1], 0.0125);
  EXPECT_DOUBLE_EQ(trace.channel("omega_em")[1], 2.0 * std::numbers::pi);
  EXPECT_DOUBLE_EQ(trace.channel("T_f")[1], 0.25);
  EXPECT_DOUBLE_EQ(trace.channel("F_f")[1], 1500.0);
  EXPECT_DOUBLE_EQ(trace.channel("alpha_sw")[1], std::numbers::pi / 2.0);
}

TEST(Units, ToSiFactorRejectsUnknownAndWrongDimensionUnits) {
  try {
    ToSiFactor("theta_sw", "mm", kSrc, "line 3, column 2 (theta_sw)");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.location(), "line 3, column 2 (theta_sw)");
    EXPECT_NE(std::string(e.problem()).find("unit 'mm' is a length, but theta_sw is an angle"),
              std::string::npos)
        << e.what();
  }
  try {
    ToSiFactor("T_in", "Nmm", kSrc, "x");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.problem()).find("unknown unit 'Nmm' for channel T_in (accepted: N*m"),
              std::string::npos)
        << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Parsing: good input

TEST(ParseTraceCsv, ParsesInterfaceExample) {
  const Trace trace = ParseTraceCsv(
      "# test: pulse\n"
      "# serial: EPS-2026-000123\n"
      "# station: L1-EOL-03\n"
      "t[s],T_in[N*m],T_tb[N*m],theta_sw[deg]\n"
      "0,0,0,0\n"
      "0.001,0.0001,0.00012,0.0003\n",
      kSrc);
  ASSERT_EQ(trace.metadata.size(), 3u);
  EXPECT_EQ(trace.metadata[0], std::make_pair(std::string("test"), std::string("pulse")));
  EXPECT_EQ(trace.meta("serial"), "EPS-2026-000123");
  EXPECT_EQ(trace.meta("station"), "L1-EOL-03");
  EXPECT_EQ(trace.meta("operator"), std::nullopt);
  EXPECT_EQ(trace.channel_names, (std::vector<std::string>{"t", "T_in", "T_tb", "theta_sw"}));
  ASSERT_EQ(trace.num_samples(), 2u);
  EXPECT_DOUBLE_EQ(trace.channel("t")[1], 0.001);
  EXPECT_DOUBLE_EQ(trace.channel("T_in")[1], 0.0001);
  EXPECT_DOUBLE_EQ(trace.channel("T_tb")[1], 0.00012);
  EXPECT_DOUBLE_EQ(trace.channel("theta_sw")[1], 0.0003 * std::numbers::pi / 180.0);
  EXPECT_NEAR(trace.channel("theta_sw")[1], 5.235987755982989e-06, 1e-20);
}

TEST(ParseTraceCsv, MovesTToColumnZero) {
  const Trace trace = ParseTraceCsv(
      "T_in[N*m], theta_sw[rad] , t[s]\n"
      "1,2,0\n"
      "3,4,0.1\n",
      kSrc);
  EXPECT_EQ(trace.channel_names, (std::vector<std::string>{"t", "T_in", "theta_sw"}));
  EXPECT_EQ(trace.columns[0], (std::vector<double>{0.0, 0.1}));
  EXPECT_EQ(trace.columns[1], (std::vector<double>{1.0, 3.0}));
  EXPECT_EQ(trace.columns[2], (std::vector<double>{2.0, 4.0}));
}

TEST(ParseTraceCsv, AcceptsCrlfBomWhitespaceCommentsAndTrailingBlankLines) {
  const Trace trace = ParseTraceCsv(
      "\xEF\xBB\xBF\r\n"
      "# test: chirp \r\n"
      "# just a comment without a colon\r\n"
      "\r\n"
      " t [ s ] , T_in\r\n"
      " 0 , +1.5 \r\n"
      "1e-3,-2\r\n"
      "\r\n"
      "  \n",
      kSrc);
  EXPECT_EQ(trace.metadata.size(), 1u);
  EXPECT_EQ(trace.meta("test"), "chirp");
  EXPECT_EQ(trace.channel_names, (std::vector<std::string>{"t", "T_in"}));
  EXPECT_EQ(trace.channel("t"), (std::vector<double>{0.0, 1e-3}));
  EXPECT_EQ(trace.channel("T_in"), (std::vector<double>{1.5, -2.0}));
}

TEST(ParseTraceCsv, AcceptsLastLineWithoutNewline) {
  const Trace trace = ParseTraceCsv("t\n0\n1", kSrc);
  EXPECT_EQ(trace.channel("t"), (std::vector<double>{0.0, 1.0}));
}

// ---------------------------------------------------------------------------------------------
// Parsing: bad input

TEST(ParseTraceCsv, RejectsUnknownChannel) {
  const InputError e = ParseError("# test: x\nt[s],T_wheel[N*m]\n0,0\n");
  ExpectMessage(e, {"line 2", "column 2 (T_wheel)", "unknown channel 'T_wheel'", "T_tb"});
}

TEST(ParseTraceCsv, RejectsUnknownUnit) {
  const InputError e = ParseError("t[s],T_in[lbf*ft]\n0,0\n");
  ExpectMessage(e, {"line 1", "column 2 (T_in)", "unknown unit 'lbf*ft'", "accepted: N*m"});
}

TEST(ParseTraceCsv, RejectsUnitOfWrongDimension) {
  const InputError e = ParseError("t[s],T_in[N*m],theta_sw[mm]\n0,0,0\n");
  ExpectMessage(e, {"line 1", "column 3 (theta_sw)", "'mm' is a length", "theta_sw is an angle"});
}

TEST(ParseTraceCsv, RejectsMalformedHeaderField) {
  const InputError e = ParseError("t[s],theta_sw[deg\n0,0\n");
  ExpectMessage(e, {"line 1", "column 2 (theta_sw)", "malformed header field 'theta_sw[deg'"});
}

TEST(ParseTraceCsv, RejectsDuplicateChannel) {
  const InputError e = ParseError("t[s],T_in[N*m],T_in[Nm]\n0,0,0\n");
  ExpectMessage(e, {"line 1", "column 3 (T_in)", "duplicate channel 'T_in'", "also column 2"});
}

TEST(ParseTraceCsv, RejectsMissingT) {
  const InputError e = ParseError("# test: pulse\nT_in[N*m],T_tb[N*m]\n0,0\n");
  ExpectMessage(e, {"line 2", "missing required channel t"});
}

TEST(ParseTraceCsv, RejectsRowWithTooFewValues) {
  const InputError e =
      ParseError("# a: 1\n# b: 2\nt,T_in,T_tb,theta_sw\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0\n");
  EXPECT_EQ(std::string(e.what()),
            kSrc + ": line 7: expected 4 values, found 3: missing column 4 (theta_sw)");
}

TEST(ParseTraceCsv, RejectsRowWithTooManyValues) {
  const InputError e = ParseError("t,T_in\n0,0\n1,0,5\n");
  ExpectMessage(e, {"line 3", "expected 2 values, found 3"});
  // A trailing comma is an extra (empty) field.
  ExpectMessage(ParseError("t,T_in\n0,0,\n"), {"line 2", "expected 2 values, found 3"});
}

TEST(ParseTraceCsv, RejectsNonNumericValues) {
  ExpectMessage(ParseError("t,T_in,T_tb\n0,0,0\n1,abc,0\n"),
                {"line 3", "column 2 (T_in)", "not a number: 'abc'"});
  ExpectMessage(ParseError("t,T_in,T_tb\n0,0,1.0x\n"),
                {"line 2", "column 3 (T_tb)", "not a number: '1.0x'"});
  ExpectMessage(ParseError("t,T_in,T_tb\n0, ,0\n"), {"line 2", "column 2 (T_in)", "empty value"});
  ExpectMessage(ParseError("t,T_in\n0,0x10\n"), {"line 2", "column 2 (T_in)", "not a number"});
  ExpectMessage(ParseError("t,T_in\n0,1e999\n"), {"line 2", "column 2 (T_in)", "out of range"});
}

TEST(ParseTraceCsv, RejectsNan) {
  ExpectMessage(ParseError("t,theta_sw[deg]\n0,0\n1,NaN\n"),
                {"line 3", "column 2 (theta_sw)", "non-finite value 'NaN'"});
  ExpectMessage(ParseError("t,theta_sw\n0,nan\n"),
                {"line 2", "column 2 (theta_sw)", "non-finite value 'nan'"});
}

TEST(ParseTraceCsv, RejectsInf) {
  ExpectMessage(ParseError("t,T_tb\n0,Inf\n"), {"line 2", "column 2 (T_tb)", "non-finite value"});
  ExpectMessage(ParseError("t,T_tb\n0,-inf\n"),
                {"line 2", "column 2 (T_tb)", "non-finite value '-inf'"});
  ExpectMessage(ParseError("t\ninfinity\n"), {"line 2", "column 1 (t)", "non-finite value"});
}

TEST(ParseTraceCsv, RejectsDecreasingT) {
  const InputError e = ParseError("T_in,t[s]\n0,0\n0,0.002\n0,0.001\n");
  ExpectMessage(e, {"line 4", "column 2 (t)", "strictly increasing", "'0.001' on line 4",
                    "'0.002' on line 3"});
}

TEST(ParseTraceCsv, RejectsRepeatedT) {
  const InputError e = ParseError("t[s],T_in\n0,0\n0.001,0\n0.001,0\n");
  ExpectMessage(e, {"line 4", "column 1 (t)", "strictly increasing", "'0.001' on line 4",
                    "'0.001' on line 3"});
}

TEST(ParseTraceCsv, RejectsEmptyFile) {
  ExpectMessage(ParseError(""), {"empty file"});
  ExpectMessage(ParseError("\xEF\xBB\xBF \r\n\n"), {"empty file"});
}

TEST(ParseTraceCsv, RejectsFileWithoutHeader) {
  ExpectMessage(ParseError("# test: pulse\n\n"), {"no header line"});
}

TEST(ParseTraceCsv, RejectsHeaderOnly) {
  ExpectMessage(ParseError("# test: pulse\nt[s],T_in[N*m]\n"), {"line 2", "no data rows"});
  ExpectMessage(ParseError("t[s],T_in[N*m]\n\n\n"), {"line 1", "no data rows"});
}

TEST(ParseTraceCsv, RejectsBlankLineInsideData) {
  const InputError e = ParseError("t,T_in\n0,0\n\n1,0\n");
  ExpectMessage(e, {"line 3", "blank line inside the data", "continues on line 4"});
}

TEST(ParseTraceCsv, RejectsCommentLineInsideData) {
  ExpectMessage(ParseError("t,T_in\n0,0\n# note: x\n1,0\n"), {"line 3", "after the header"});
}

TEST(ParseTraceCsv, RejectsDuplicateMetadataKey) {
  ExpectMessage(ParseError("# test: a\n# test: b\nt\n0\n"),
                {"line 2", "duplicate metadata key 'test'", "first on line 1"});
}

TEST(RequireChannels, NamesFirstMissingChannel) {
  const Trace trace = ParseTraceCsv("t,T_in,T_tb\n0,0,0\n", kSrc);
  EXPECT_NO_THROW(RequireChannels(trace, {"t", "T_in", "T_tb"}, kSrc));
  try {
    RequireChannels(trace, {"t", "T_in", "theta_sw", "x_r"}, kSrc);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), kSrc + ": header: missing required channel theta_sw");
    EXPECT_EQ(e.location(), "header");
  }
}

// ---------------------------------------------------------------------------------------------
// Trace members

TEST(Trace, ChannelAccessAndMetadata) {
  Trace trace;
  trace.set_channel("T_in", {1.0, 2.0});
  trace.set_channel("t", {0.0, 0.5});
  EXPECT_EQ(trace.channel_names, (std::vector<std::string>{"t", "T_in"}));
  EXPECT_THROW(trace.set_channel("T_tb", {1.0}), std::invalid_argument);
  trace.set_channel("T_in", {3.0, 4.0});
  EXPECT_EQ(trace.channel("T_in"), (std::vector<double>{3.0, 4.0}));
  trace.channel("T_in")[0] = 7.0;
  EXPECT_EQ(std::as_const(trace).channel("T_in")[0], 7.0);
  EXPECT_TRUE(trace.has_channel("t"));
  EXPECT_FALSE(trace.has_channel("T_tb"));
  EXPECT_THROW(trace.channel("T_tb"), std::out_of_range);

  trace.set_meta("test", "pulse");
  trace.set_meta("serial", "1");
  trace.set_meta("test", "chirp");
  ASSERT_EQ(trace.metadata.size(), 2u);
  EXPECT_EQ(trace.metadata[0].first, "test");
  EXPECT_EQ(trace.meta("test"), "chirp");
}

// ---------------------------------------------------------------------------------------------
// Writing

TEST(WriteTraceCsv, WritesMetadataSiHeaderAndTenDigits) {
  Trace trace;
  trace.set_meta("test", "pulse");
  trace.set_channel("t", {0.0, 0.001});
  trace.set_channel("theta_sw", {0.0, 1.0 / 3.0});
  trace.set_channel("alpha_sw", {-2.5e-7, 12345678901.0});
  std::ostringstream out;
  WriteTraceCsv(trace, out);
  EXPECT_EQ(out.str(),
            "# test: pulse\n"
            "t[s],theta_sw[rad],alpha_sw[rad/s^2]\n"
            "0,0,-2.5e-07\n"
            "0.001,0.3333333333,1.23456789e+10\n");
}

TEST(WriteTraceCsv, RoundTripReproducesValues) {
  Trace trace;
  trace.set_meta("test", "chirp");
  trace.set_meta("serial", "EPS-2026-000123");
  std::vector<double> t, theta, torque, z;
  for (int i = 0; i < 500; ++i) {
    t.push_back(i * 1e-3 + 1e-7 * std::sin(i));
    theta.push_back(std::sin(0.37 * i) * 1.2345678912345);
    torque.push_back(std::exp(0.05 * i) * 1e-6 * (i % 2 ? -1 : 1));
    z.push_back(1e-9 * std::cos(i) + 1e-12);
  }
  for (const auto& [name, values] : std::vector<std::pair<std::string, std::vector<double>>>{
           {"t", t}, {"theta_sw", theta}, {"T_f", torque}, {"z", z}}) {
    trace.set_channel(name, values);
  }
  std::ostringstream out;
  WriteTraceCsv(trace, out);
  const Trace back = ParseTraceCsv(out.str(), "roundtrip");
  EXPECT_EQ(back.metadata, trace.metadata);
  EXPECT_EQ(back.channel_names, trace.channel_names);
  ASSERT_EQ(back.num_samples(), trace.num_samples());
  for (std::size_t c = 0; c < trace.columns.size(); ++c) {
    for (std::size_t r = 0; r < trace.num_samples(); ++r) {
      const double want = trace.columns[c][r];
      EXPECT_NEAR(back.columns[c][r], want, 1e-9 * std::abs(want))
          << trace.channel_names[c] << " row " << r;
    }
  }
}

TEST(WriteTraceCsv, WritesUnknownChannelsWithoutUnit) {
  Trace trace;
  trace.set_channel("t", {0.0});
  trace.set_channel("residual", {1.5});
  std::ostringstream out;
  WriteTraceCsv(trace, out);
  EXPECT_EQ(out.str(), "t[s],residual\n0,1.5\n");
}

// ---------------------------------------------------------------------------------------------
// Files

TEST(ReadTraceCsv, ReportsUnopenableFile) {
  const std::string path = "/nonexistent-dir/none.csv";
  try {
    ReadTraceCsv(path);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), path);
    EXPECT_NE(std::string(e.what()).find("cannot open file"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadTraceCsv(::testing::TempDir()), InputError);
}

TEST(ReadTraceCsv, WriteFileThenReadNamesPathInErrors) {
  const std::string path =
      (std::filesystem::path(::testing::TempDir()) / "epsqc_trace_test.csv").string();
  Trace trace;
  trace.set_meta("test", "pulse");
  trace.set_channel("t", {0.0, 0.25});
  trace.set_channel("T_tb", {0.5, -0.5});
  WriteTraceCsvFile(trace, path);
  const Trace back = ReadTraceCsv(path);
  EXPECT_EQ(back.channel("T_tb"), trace.channel("T_tb"));
  EXPECT_EQ(back.meta("test"), "pulse");

  { std::ofstream(path, std::ios::binary) << "t,T_tb\n0,1\n0,2\n"; }
  try {
    ReadTraceCsv(path);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), path);
    EXPECT_TRUE(std::string(e.what()).starts_with(path + ": line 3, column 1 (t): ")) << e.what();
  }
  std::filesystem::remove(path);
  EXPECT_THROW(WriteTraceCsvFile(trace, "/nonexistent-dir/out.csv"), InputError);
}

TEST(ReadTraceCsv, ReadsReferenceFile) {
  const Trace trace =
      ReadTraceCsv(std::string(EPSQC_TEST_DATA_DIR) + "/reference/nominal_pulse_friction.csv");
  EXPECT_EQ(trace.meta("test"), "pulse");
  ASSERT_EQ(trace.num_samples(), 2001u);
  EXPECT_EQ(trace.channel_names[0], "t");
  EXPECT_EQ(trace.columns[0].front(), 0.0);
  EXPECT_NEAR(trace.columns[0].back(), 2.0, 1e-12);
  for (const char* name : {"T_in", "theta_sw", "T_tb"}) EXPECT_TRUE(trace.has_channel(name));
}

}  // namespace
}  // namespace epsqc
