// The recorded-data reader on one small file of each format it knows
// (tests/data/samples, written from the formats' public descriptions; see
// README.md there), on hilstand's own export of a real results file, and on
// the ways a file can be wrong.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "common/error.h"
#include "data/header.h"
#include "data/recording.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "support/input_error.h"
#include "support/shared_data.h"

namespace hilstand::data {
namespace {

using ::testing::HasSubstr;

std::string sample(const std::string& name) { return std::string(HILSTAND_SOURCE_DIR) + "/tests/data/samples/" + name; }

// Every sample holds the same made-up test: rest, a 2 A discharge, rest, a 1 A
// charge, one row a second. In hilstand's convention the current is:
const std::vector<double> kCurrent{0, 0, 2, 2, 2, 2, 2, 0, -1, -1};

struct FormatCase {
  std::string file;
  std::string format;
};

class EachFormat : public ::testing::TestWithParam<FormatCase> {};

TEST_P(EachFormat, ReadsTheSameTestInHilstandsUnitsAndSign) {
  const auto& c = GetParam();
  Recording r = read_recording(sample(c.file));
  EXPECT_EQ(r.format, c.format);
  ASSERT_EQ(r.size(), 10u);
  for (std::size_t k = 0; k < r.size(); ++k) EXPECT_DOUBLE_EQ(r.time_s[k], static_cast<double>(k)) << k;
  const std::vector<double> current = current_or_from_power(r);
  ASSERT_EQ(current.size(), 10u);
  // The NASA layout gives power and voltage to two decimals: the current is power / voltage.
  const double tolerance = c.format == "NASA playback" ? 0.01 : 1e-9;
  for (std::size_t k = 0; k < current.size(); ++k) EXPECT_NEAR(current[k], kCurrent[k], tolerance) << c.file << " row " << k;
  const std::vector<double>& v = r.voltage_v.empty() ? r.pack_voltage_v.at(0) : r.voltage_v;
  ASSERT_EQ(v.size(), 10u);
  EXPECT_NEAR(v[0], 4.1, 0.006);
  EXPECT_LT(v[6], v[0]);  // discharged
  EXPECT_GT(v[9], v[7]);  // charging
  // Line numbers are the file's (after any preamble).
  EXPECT_GT(r.lines.front(), 1);
  EXPECT_EQ(r.lines.back() - r.lines.front(), 9);
  // Every quantity read says where from.
  EXPECT_FALSE(r.notes.empty());
}

INSTANTIATE_TEST_SUITE_P(
    Samples, EachFormat,
    ::testing::Values(FormatCase{"bdf-machine-names.bdf.csv", "Battery Data Format"},
                      FormatCase{"bdf-labels.bdf.csv", "Battery Data Format"},
                      FormatCase{"arbin.csv", "Arbin export"}, FormatCase{"arbin-mits.csv", "Arbin export"},
                      FormatCase{"maccor.txt", "Maccor text export"},
                      FormatCase{"maccor-seconds.txt", "Maccor text export"},
                      FormatCase{"nasa-playback-mixed.txt", "NASA playback"},
                      FormatCase{"hilstand-run.csv", "hilstand"}, FormatCase{"table-milliamps.csv", "hilstand"},
                      FormatCase{"biologic.mpt", "BioLogic EC-Lab text export"},
                      FormatCase{"battery-archive.csv", "Battery Archive"}, FormatCase{"pec.csv", "PEC export"},
                      FormatCase{"neware.csv", "Neware BTS export"}),
    [](const auto& info) {
      std::string n = info.param.file;
      for (char& ch : n) {
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      }
      return n;
    });

TEST(Recording, TheNasaPlaybackFileReadsWithItsUnits) {
  const auto path = testing::shared_data(testing::kNasaPlayback);
  if (!path) GTEST_SKIP() << testing::absent(testing::kNasaPlayback);
  Recording r = read_recording(*path);
  EXPECT_EQ(r.format, "NASA playback");
  ASSERT_GT(r.size(), 2000u);
  EXPECT_DOUBLE_EQ(r.power_w[1], 8.0);
  EXPECT_DOUBLE_EQ(r.voltage_v[1], 4.05);
  EXPECT_NEAR(current_or_from_power(r)[1], 8.0 / 4.05, 1e-12);
}

TEST(Recording, UnitsComeFromTheHeader) {
  const Recording r = parse_recording("Time (min),I_meas_mA,Voltage[mV]\n0,1500,4100\n0.5,-250,4050\n", "u.csv",
                                      {parse_column_choices("current=I_meas_mA:mA"), std::nullopt});
  EXPECT_DOUBLE_EQ(r.time_s[1], 30.0);
  EXPECT_DOUBLE_EQ(r.current_a[0], 1.5);
  EXPECT_DOUBLE_EQ(r.current_a[1], -0.25);
  EXPECT_DOUBLE_EQ(r.voltage_v[1], 4.05);
  EXPECT_EQ(parse_header_name("Test_Time(s)").base, "testtime");
  EXPECT_EQ(parse_header_name("current_ma").unit, "ma");
  EXPECT_EQ(parse_header_name("Test Time / s").unit, "s");
  EXPECT_EQ(parse_header_name("Voltage [V]").unit, "v");
  EXPECT_FALSE(parse_header_name("Amps").unit.has_value());
  EXPECT_EQ(parse_header_name("Step_Index").base, "stepindex");  // "index" is no unit
}

TEST(Recording, MaccorTimesAsDaysAndAClock) {
  const Recording r = parse_recording(
      "Rec#\tTestTime\tAmps\tVolts\tState\n1\t  0d 00:00:5.05\t1\t4\tD\n2\t1d 01:02:03.5\t1\t4\tD\n"
      "3\t2.00:00:00\t0.5\t4\tC\n",
      "m.txt");
  EXPECT_DOUBLE_EQ(r.time_s[0], 5.05);
  EXPECT_DOUBLE_EQ(r.time_s[1], 86400 + 3723.5);
  EXPECT_DOUBLE_EQ(r.time_s[2], 2 * 86400);
  EXPECT_DOUBLE_EQ(r.current_a[2], -0.5);  // C: charging
  // The header's trailing tab, on some rows and not others.
  const Recording t = parse_recording("Rec#\tTestTime\tAmps\tVolts\tState\t\n1\t0\t1\t4\tD\t\n2\t1\t1\t4\tD\n",
                                      "m.txt");
  EXPECT_EQ(t.size(), 2u);
}

TEST(Recording, QuotedFieldsMayHoldTheSeparator) {
  const Recording r = parse_recording(
      "\"time_s\",\"current_a\",\"note\"\n0,1,\"rest, then a \"\"pulse\"\"\"\n1,2,plain\n", "q.csv");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_DOUBLE_EQ(r.current_a[1], 2.0);
}

TEST(Recording, TheSignCanBeGivenByHand) {
  ReadOptions o;
  o.discharge = DischargeSign::kNegative;
  const Recording r = parse_recording("time_s,current_a,voltage_v\n0,-2,4\n1,1,4.1\n", "s.csv", o);
  EXPECT_DOUBLE_EQ(r.current_a[0], 2.0);
  EXPECT_DOUBLE_EQ(r.current_a[1], -1.0);
  EXPECT_THAT(r.notes.back(), HasSubstr("as given"));
  const Recording plain = parse_recording("elapsed_s,current_a,voltage_v\n0,-2,4\n", "p.csv");
  EXPECT_EQ(plain.format, "table");
  EXPECT_THAT(plain.notes.back(), HasSubstr("--discharge-negative"));  // the unknown format's convention is said
}

TEST(Recording, HilstandsOwnExportOfARealResultsFileReadsBack) {
  const std::string db = ::testing::TempDir() + "recording-export.db";
  std::remove(db.c_str());
  std::int64_t run = 0;
  {
    store::ResultsStore s(db);
    RunHeader h;
    h.experiment_name = "export";
    h.hilstand_version = "test";
    h.stand_identity = "test";
    h.started_at = std::chrono::system_clock::time_point(std::chrono::seconds(1'796'000'000));
    run = s.begin_run(h);
    for (int k = 0; k < 5; ++k) {
      SampleRow row;
      row.time_s = 0.1 * k;
      row.set_current_a = 10;
      row.cycler_current_a = 10.0 + 0.01 * k;
      row.battery_current_a = 12.0 + 0.01 * k;
      row.pack_voltage_v[0] = 20.0 - 0.1 * k;
      row.pack_voltage_v[1] = 20.5 - 0.1 * k;
      row.string_voltage_v = row.pack_voltage_v[0] + row.pack_voltage_v[1];
      s.add_sample(run, row);
    }
    s.end_run(run, RunOutcome::kCompleted, "done", h.started_at + std::chrono::seconds(1));
  }
  std::ostringstream csv;
  {
    store::ResultsReader reader(db);
    store::write_csv(reader.export_table(run, store::ExportTable::kSamples, reader.find_analysis(run, "").id), csv);
  }
  const Recording r = parse_recording(csv.str(), "export.csv");
  EXPECT_EQ(r.format, "hilstand");
  ASSERT_EQ(r.size(), 5u);
  EXPECT_DOUBLE_EQ(r.time_s[4], 0.4);
  EXPECT_DOUBLE_EQ(r.current_a[3], 12.03);        // the battery's current
  EXPECT_DOUBLE_EQ(r.motor_current_a[3], 10.03);  // the cycler's
  ASSERT_EQ(r.pack_voltage_v.size(), 2u);
  EXPECT_DOUBLE_EQ(r.pack_voltage_v[1][2], 20.3);
  EXPECT_NEAR(r.voltage_v[0], 40.5, 1e-12);
  std::remove(db.c_str());
}

// A pipe has no size to ask for (`--data <(zcat run.csv.gz)`): it is read to its end.
TEST(Recording, APipeIsReadToItsEnd) {
  const std::string fifo = ::testing::TempDir() + "recording-fifo-" + std::to_string(::getpid());
  std::remove(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::thread writer([&] {
    std::ofstream out(fifo);
    out << "time_s,current_a,voltage_v\n";
    for (int k = 0; k < 20000; ++k) out << k << ",1.5,4\n";  // more than a pipe's buffer
  });
  const Recording r = read_recording(fifo);
  writer.join();
  std::remove(fifo.c_str());
  ASSERT_EQ(r.size(), 20000u);
  EXPECT_DOUBLE_EQ(r.time_s.back(), 19999);
  EXPECT_DOUBLE_EQ(r.current_a.back(), 1.5);
}

// --- bad files: each error names the file, the line and what is wrong ---

TEST(RecordingErrors, BadRowsAreListedWithTheirLines) {
  const std::string text = "time_s,current_a,voltage_v,step\n0,1,4,rest\n1,x,4,cc\n2,1,,cc\n3,1,4\n4,1,inf,cc\n";
  const std::string what = testing::input_error_of([&] { parse_recording(text, "bad.csv"); });
  EXPECT_THAT(what, HasSubstr("4 bad rows"));
  EXPECT_THAT(what, HasSubstr("bad.csv:3: column 'current_a': 'x' is not a finite number"));
  EXPECT_THAT(what, HasSubstr("bad.csv:4: column 'voltage_v' is empty"));
  EXPECT_THAT(what, HasSubstr("bad.csv:5: 3 fields where the header has 4"));
  EXPECT_THAT(what, HasSubstr("bad.csv:6: column 'voltage_v': 'inf'"));
  // A column that is not used may hold anything: "rest", "cc" above were no problem.
}

TEST(RecordingErrors, TimesMustNotGoBack) {
  const std::string what =
      testing::input_error_of([] { parse_recording("time_s,current_a\n0,1\n1,1\n0.5,1\n", "t.csv"); });
  EXPECT_THAT(what, HasSubstr("t.csv:4: time 0.5 s is before the previous row's 1 s"));
}

TEST(Recording, KeepsRowsThatRepeatATimeInFileOrder) {
  // A step change logged at the same test time: both rows kept, the later one last.
  const Recording r = parse_recording("time_s,current_a\n0,1\n1,1\n1,-2\n2,-2\n2,-2\n", "t.csv");
  ASSERT_EQ(r.size(), 5u);
  EXPECT_EQ(r.repeated_times, 2u);
  EXPECT_DOUBLE_EQ(r.current_a[1], 1.0);
  EXPECT_DOUBLE_EQ(r.current_a[2], -2.0);
  EXPECT_EQ(r.lines[2], 4);
  EXPECT_THAT(r.notes, ::testing::Contains(HasSubstr("2 rows at the same time")));
}

TEST(Recording, AUnitIsDefaultedOnlyOnTheFormatsWord) {
  // Arbin's export without units: Test_Time in s, Current in A, Voltage in V, said so.
  const Recording r = parse_recording("Data_Point,Test_Time,Step_Index,Current,Voltage\n0,0,1,-1,4\n1,1,1,-1,3.9\n",
                                      "arbin.csv");
  EXPECT_EQ(r.format, "Arbin export");
  EXPECT_DOUBLE_EQ(r.current_a[0], 1.0);  // discharge negative in Arbin's convention
  EXPECT_THAT(r.notes, ::testing::Contains(HasSubstr("(Arbin's unit for Test_Time)")));
  // The same names in a table of no known format get no unit.
  const std::string what =
      testing::input_error_of([] { parse_recording("Test_Time,Current,Voltage\n0,1,4\n", "plain.csv"); });
  EXPECT_THAT(what, HasSubstr("no header line found"));
  const std::string what2 = testing::input_error_of(
      [] { parse_recording("time_s,Current,Voltage\n0,1,4\n", "plain.csv"); });
  EXPECT_THAT(what2, HasSubstr("column 'Current' (current) gives no unit"));
}

TEST(RecordingErrors, ANewareExportWithoutTestTimeIsRefusedSayingWhatItLacks) {
  const std::string what = testing::input_error_of([] {
    parse_recording("Record ID,Realtime,Time(h:min:s.ms),Step ID,Cycle ID,Current(mA),Voltage(V)\n"
                    "1,2026-12-10 09:00:00,0:00:00.000,1,1,0,4.1\n",
                    "nw.csv");
  });
  EXPECT_THAT(what, HasSubstr("nw.csv:1: a Neware BTS export of this layout"));
  EXPECT_THAT(what, HasSubstr("no test time"));
}

TEST(Recording, AClockUnitWantsAClock) {
  const std::string what = testing::input_error_of([] {
    parse_recording("Cell ID,Total Time (Hours in hh:mm:ss.xxx),Voltage (V),Current (A)\nA,0:00:01,4,1\nA,2,4,1\n",
                    "pec.csv");
  });
  EXPECT_THAT(what, HasSubstr("pec.csv:3: column 'Total Time (Hours in hh:mm:ss.xxx)': '2' is not a clock"));
}

TEST(RecordingErrors, AColumnThatCouldBeTwoThingsIsNotGuessed) {
  const std::string what = testing::input_error_of(
      [] { parse_recording("time_s,Current(A),current_a,voltage_v\n0,1,1,4\n", "two.csv"); });
  EXPECT_THAT(what, HasSubstr("two.csv:1"));
  EXPECT_THAT(what, HasSubstr("2 columns could be the current: 'Current(A)', 'current_a'"));
  EXPECT_THAT(what, HasSubstr("--columns current="));
  // Chosen by hand, it reads.
  const Recording r = parse_recording("time_s,Current(A),current_a,voltage_v\n0,1,2,4\n", "two.csv",
                                      {parse_column_choices("current=current_a"), std::nullopt});
  EXPECT_DOUBLE_EQ(r.current_a[0], 2.0);
}

TEST(RecordingErrors, AColumnWithoutAUnitIsNamed) {
  const std::string what =
      testing::input_error_of([] { parse_recording("time_s,current,voltage_v\n0,1,4\n", "nounit.csv"); });
  EXPECT_THAT(what, HasSubstr("nounit.csv:1"));
  EXPECT_THAT(what, HasSubstr("column 'current' (current) gives no unit"));
  const std::string wrong =
      testing::input_error_of([] { parse_recording("time_s,Voltage(A)\n0,1\n", "wrong.csv"); });
  EXPECT_THAT(wrong, HasSubstr("'a' is not a unit of voltage"));
}

TEST(RecordingErrors, NoHeaderOrNoRowsOrNoFile) {
  EXPECT_THAT(testing::input_error_of([] { parse_recording("1,2,3\n4,5,6\n", "nohead.csv"); }),
              HasSubstr("no header line found in the first 200 lines"));
  EXPECT_THAT(testing::input_error_of([] { parse_recording("# only a comment\n", "empty.csv"); }),
              HasSubstr("empty.csv"));
  EXPECT_THAT(testing::input_error_of([] { parse_recording("time_s,current_a\n", "norows.csv"); }),
              HasSubstr("norows.csv:1: no data rows after the header"));
  EXPECT_THAT(testing::input_error_of([] { read_recording("/nonexistent/x.csv"); }), HasSubstr("cannot open"));
  // A column asked for that the file lacks.
  EXPECT_THAT(testing::input_error_of([] {
                parse_recording("time_s,current_a\n0,1\n", "c.csv", {parse_column_choices("voltage=Volts"), std::nullopt});
              }),
              HasSubstr("--columns: no line of the first 200 names 'Volts'"));
}

TEST(RecordingErrors, BadColumnChoicesNameTheOption) {
  EXPECT_THAT(testing::input_error_of([] { parse_column_choices("current"); }), HasSubstr("--columns 'current'"));
  EXPECT_THAT(testing::input_error_of([] { parse_column_choices("speed=x"); }), HasSubstr("unknown role 'speed'"));
  EXPECT_THAT(testing::input_error_of([] { parse_column_choices("pack9=x"); }), HasSubstr("unknown role 'pack9'"));
  EXPECT_THAT(testing::input_error_of([] { parse_column_choices("current=I:furlong"); }),
              HasSubstr("'furlong' is not a unit of current"));
  EXPECT_THAT(testing::input_error_of([] { parse_column_choices("time=a,time=b"); }), HasSubstr("time is chosen twice"));
  const auto c = parse_column_choices(" time = Elapsed , pack2=V2:mV ");
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0].column, "Elapsed");
  EXPECT_EQ(c[1].role, Role::kPackVoltage);
  EXPECT_EQ(c[1].pack, 2);
  EXPECT_EQ(c[1].unit, "mV");
}

TEST(RecordingErrors, APreambleLineThatSaysTimeIsNotTakenForTheHeader) {
  const Recording r = parse_recording("Comment: time voltage current notes\nTest_Time(s)\tCurrent(mA)\n0\t100\n1\t100\n",
                                      "pre.txt");
  EXPECT_EQ(r.lines.front(), 3);
  EXPECT_DOUBLE_EQ(r.current_a[1], 0.1);
}

}  // namespace
}  // namespace hilstand::data
